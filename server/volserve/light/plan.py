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
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..render.lighting import world_lights
from ..render.scene import MAX_SHADOWED_LIGHTS
from .geometry import cache_grid, light_geometry
from .nodes import AmbientCache, ShadowCache

if TYPE_CHECKING:
    from ..render.options import RenderOptions
    from ..render.plan import VolumeMeta
    from ..render.renderers.common import Feature
    from ..render.scene import Scene

#: MAX_SHADOWED_LIGHTS (the scene model refuses more): each binds its own cache texture, 13 of the
#: 16 units every GL 4.3 fragment stage has with volume, LUT, empty-space map, gradients and AO.


def illumination(scene: "Scene", volume: "VolumeMeta", opts: "RenderOptions", f: "Feature") -> None:
    from ..render.renderers import common
    model, output, ill = opts.lighting, opts.output, opts.illumination
    if model == "none" and output == "color":
        return
    rt = common.to_volume_frame(volume)
    lights = world_lights(scene.lights, scene.camera)
    grid = cache_grid(volume.dims, volume.spacing, ill.cache_scale)
    tf, vol, cells = scene.versions["tf"], volume.version, grid.cells
    shadowing = model in ("phong_shadows", "extinction")

    def shadow(light) -> ShadowCache:
        if model == "extinction":
            s = ill.soft_shadows
            return ShadowCache(tf, vol, cells, light_geometry(light, rt, cone=True), "cone", s.samples_per_unit,
                               s.growth)
        scratch = common.Feature()
        common.classification(scene, volume, scratch)
        lut = tuple(sorted((k, v) for k, v in scratch.uniforms.items()
                           if k.startswith("u_lut") or k in ("u_inv_extent", "u_inv_ref_step")))
        return ShadowCache(tf, vol, cells, light_geometry(light, rt, cone=False), "ray",
                           ill.shadow_rays.samples_per_unit, 0.0, lut)

    def ambient(bleeding: bool) -> AmbientCache:
        return AmbientCache(tf, vol, cells, ill.ao.shells, ill.ao.radius, bleeding)

    cached = False
    if output == "shadow":
        f.defines["LIGHT_OUTPUT"] = 1
        if shadowing and lights and lights[0].shadows:
            f.resources["u_shadow0"] = shadow(lights[0])
            f.defines["N_SHADOWS"] = 1
            cached = True
    elif output == "ao":
        f.defines["LIGHT_OUTPUT"] = 2
        if model == "extinction" and ill.ao.enabled:
            f.resources["u_ao"] = ambient(False)
            f.defines["LIGHT_AO"] = True
            cached = True
    else:
        slot_of = []
        n = 0
        for light in lights:
            if shadowing and light.shadows and n < MAX_SHADOWED_LIGHTS:
                f.resources[f"u_shadow{n}"] = shadow(light)
                slot_of.append(n)
                n += 1
            else:
                slot_of.append(-1)
        if n:
            f.defines["N_SHADOWS"] = n
            cached = True
        if n or any(lt.kind in ("spot", "area") for lt in lights):
            f.defines["LIGHT_FACTOR"] = True
            f.uniforms.update(light_factors(lights, rt, slot_of))
        if model == "extinction":
            f.defines["LIGHT_MEDIUM"] = True
            if ill.ao.enabled:
                f.resources["u_ao"] = ambient(ill.bleeding)
                f.defines["LIGHT_AO"] = True
                if ill.bleeding:
                    f.defines["LIGHT_BLEEDING"] = True
                cached = True
    if cached:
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
