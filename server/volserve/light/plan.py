"""``render.illumination`` → the light-cache nodes, defines and uniforms of a pass (include/light.glsl).

Called by every renderer through ``renderers/common.py: illumination`` after ``shading``, so the
ray caster, slicing and the splatters read one light cache (thesis 4.4: it applies to any
renderer). What a scene gets:

* model ``none`` (or ``shading`` off) and ``output`` colour: nothing — no node, no define;
* ``phong``: only spot/area factors (LIGHT_FACTOR) if such lights exist;
* ``phong_shadows``: a shadow-ray cache per light with ``shadows`` (``ShadowCache`` method ray);
* ``extinction``: a cone cache per light with ``shadows``, the AO (+ bleeding) cache if
  ``ao.enabled``, and isotropic lighting of gradient-free media (LIGHT_MEDIUM);
* ``output`` shadow / ao: only the one term's cache, as the sample colour (no shading code).

The AO and shadow terms are packed four to an RGBA texture (``LightCache``): AO and three shadowed
lights cost the ray caster one lookup per sample, eight lights and AO three (thesis 4.4 packs
them all into one light cache texture; a pack per four terms keeps each light's own cache, so
moving one light rebuilds its cache and one copy, not the others).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..render.lighting import world_lights
from ..render.scene import MAX_SHADOWED_LIGHTS
from .geometry import cache_grid, light_geometry, scene_cut
from .nodes import AmbientCache, LightCache, ShadowCache

if TYPE_CHECKING:
    from ..render.options import RenderOptions
    from ..render.plan import VolumeMeta
    from ..render.renderers.common import Feature
    from ..render.scene import Scene

#: MAX_SHADOWED_LIGHTS (the scene model refuses more): with AO nine terms, three packs, so a pass
#: binds at most 8 textures (volume, LUT, empty-space map, gradients, bleeding AO, three packs).


def illumination(scene: "Scene", volume: "VolumeMeta", opts: "RenderOptions", f: "Feature") -> None:
    from ..render.renderers import common
    model, output, ill = opts.lighting, opts.output, opts.illumination
    if model == "none" and output == "color":
        return
    rt = common.to_volume_frame(volume)
    lights = world_lights(scene.lights, scene.camera)
    grid = cache_grid(volume.dims, volume.spacing, ill.cache_scale)
    tf, vol, cells = scene.versions["tf"], volume.version, grid.cells
    cut = scene_cut(opts, volume, rt)      # what crop and clip planes remove casts no shadow
    shadowing = model in ("phong_shadows", "extinction")

    def shadow(light) -> ShadowCache:
        if model == "extinction":
            s = ill.soft_shadows
            return ShadowCache(tf, vol, cells, light_geometry(light, rt, cone=True), "cone", s.samples_per_unit,
                               s.growth, cut=cut)
        scratch = common.Feature()
        common.classification(scene, volume, scratch)
        lut = tuple(sorted((k, v) for k, v in scratch.uniforms.items()
                           if k.startswith("u_lut") or k in ("u_inv_extent", "u_inv_ref_step")))
        return ShadowCache(tf, vol, cells, light_geometry(light, rt, cone=False), "ray",
                           ill.shadow_rays.samples_per_unit, 0.0, lut, cut)

    def ambient(bleeding: bool) -> AmbientCache:
        return AmbientCache(tf, vol, cells, ill.ao.shells, ill.ao.radius, bleeding, cut)

    packed: list = []              # terms in the packs: index k is g_terms[k] in light.glsl
    cache_grid_used = False
    if output == "shadow":
        f.defines["LIGHT_OUTPUT"] = 1
        if shadowing and lights and lights[0].shadows:
            packed.append(shadow(lights[0]))
    elif output == "ao":
        f.defines["LIGHT_OUTPUT"] = 2
        if model == "extinction" and ill.ao.enabled:
            packed.append(ambient(False))
            f.defines["LIGHT_AO_SLOT"] = 0
    else:
        if model == "extinction" and ill.ao.enabled:
            if ill.bleeding:       # its own RGBA cache: the depth and three absorbed channels
                f.resources["u_ao"] = ambient(True)
                f.defines["LIGHT_BLEEDING"] = True
                cache_grid_used = True
            else:
                f.defines["LIGHT_AO_SLOT"] = len(packed)
                packed.append(ambient(False))
        slot_of = []
        for light in lights:
            if shadowing and light.shadows and len(slot_of) - slot_of.count(-1) < MAX_SHADOWED_LIGHTS:
                slot_of.append(len(packed))
                packed.append(shadow(light))
            else:
                slot_of.append(-1)
        if any(s >= 0 for s in slot_of) or any(lt.kind in ("spot", "area") for lt in lights):
            f.defines["LIGHT_FACTOR"] = True
            f.uniforms.update(light_factors(lights, rt, slot_of))
        if model == "extinction":
            f.defines["LIGHT_MEDIUM"] = True
    if packed:
        for k in range(0, len(packed), 4):
            f.resources[f"u_light{k // 4}"] = LightCache(tuple(packed[k:k + 4]))
        f.defines["N_PACKS"] = (len(packed) + 3) // 4
    if packed or cache_grid_used:
        scale, offset = grid.texture_mapping()
        f.uniforms.update({"u_cache_scale": scale, "u_cache_offset": offset})


def light_factors(lights, rt: np.ndarray, slot_of: list[int]) -> dict:
    """Uniforms of light_factor() (include/light.glsl), in the volume frame."""
    beams, inner, areas = [], [], []
    for lt in lights:
        if lt.kind == "spot":
            b = rt @ np.asarray(lt.beam, dtype=np.float64)
            # smoothstep needs inner > outer: a spot without falloff gets a hard edge 1e-6 wide in cos.
            beams.append((*map(float, b), float(lt.cos_outer)))
            inner.append(float(max(lt.cos_inner, lt.cos_outer + 1e-6)))
        else:
            beams.append((0.0, 0.0, 0.0, -2.0))
            inner.append(0.0)
        if lt.kind == "area":
            nrm = np.cross(rt @ np.asarray(lt.edge_u), rt @ np.asarray(lt.edge_v))
            areas.append((*map(float, nrm / np.linalg.norm(nrm)), 1.0))
        else:
            areas.append((0.0, 0.0, 0.0, 0.0))
    return {"u_light_slot": slot_of, "u_light_beam": beams, "u_light_inner": inner, "u_light_area": areas}
