"""Plan pieces every GL renderer shares: camera rays, classification, shading and clipping.

Each helper returns the defines, sampler resources and uniforms of one feature, so a
renderer composes its passes from them and both renderers feed the shared GLSL includes
(``rays.glsl``, ``shading.glsl``) the same numbers. Pure functions: no GL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..geometry import box_bounds, unit_plane
from ..lighting import world_lights
from ...tf.model import MAX_GRADIENT_POINTS
from ..nodes import BRICK, EmptySpaceMap, GradientField, Node, TfLut, VolumeTexture, gradient_field_scale
from ..plan import GRADIENT_AUTO_MAX_VOXELS, VolumeMeta
from ..transfer import reference_step, table_layout

if TYPE_CHECKING:
    from ..options import RenderOptions
    from ..scene import Scene


@dataclass
class Feature:
    """Defines, sampler resources and uniforms collected for one pass."""

    defines: dict[str, Any] = field(default_factory=dict)
    resources: dict[str, Node] = field(default_factory=dict)
    uniforms: dict[str, Any] = field(default_factory=dict)


def to_volume_frame(volume: VolumeMeta | None) -> np.ndarray:
    """Rᵀ, the map from world space (LPS, centred on the volume) to the volume frame the shaders
    work in (the voxel axes, centred): world = R @ frame with R = ``volume.direction``
    (orthonormal, possibly a reflection). Camera vectors, lights and clip planes go through it;
    the box, crop and textures stay axis-aligned in the volume frame."""
    if volume is None:
        return np.eye(3)
    return np.asarray(volume.direction, dtype=np.float64).T


def view_basis(scene: "Scene", volume: VolumeMeta | None, aspect: float) -> tuple[np.ndarray, ...]:
    """:meth:`Camera.basis` with every vector in the volume frame. Each basis vector is mapped on
    its own (never re-derived by a cross product), so a reflecting direction matrix mirrors
    nothing: the ray through a pixel is the world ray through it, expressed in the frame."""
    rt = to_volume_frame(volume)
    return tuple(rt @ np.asarray(v, dtype=np.float64) for v in scene.camera.basis(aspect))


def camera(scene: "Scene", width: int, height: int, f: Feature,
           volume: VolumeMeta | None = None) -> tuple[np.ndarray, float]:
    """Primary rays of rays.glsl, matching :meth:`Camera.rays` pixel for pixel (in the volume
    frame of ``volume``: see :func:`to_volume_frame`).

    Returns the ray origin the shaders use and the camera's ray parameter on it. An
    orthographic camera's origin moves along the view direction (in float64, here) onto the
    plane through the volume's centre: its rays are the same lines, and a telephoto camera
    1e7 away no longer leaves float32 sample positions with a precision of one unit.
    """
    eye, fwd, rs, us = view_basis(scene, volume, width / height)
    ortho = scene.camera.projection == "orthographic"
    t_eye = 0.0
    if ortho:
        shift = float(np.dot(-np.asarray(eye, dtype=np.float64), fwd))   # the volume is centred on 0
        eye = np.asarray(eye, dtype=np.float64) + shift * np.asarray(fwd)
        t_eye = -shift
    f.uniforms.update({"u_eye": tuple(eye), "u_fwd": tuple(fwd), "u_right": tuple(rs), "u_upv": tuple(us),
                       "u_ortho": int(ortho), "u_size": (width, height), "u_t_eye": t_eye})
    return np.asarray(eye, dtype=np.float64), t_eye


def box(volume: VolumeMeta, opts: "RenderOptions", f: Feature) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = box_bounds(volume.extent, opts.crop)
    f.uniforms.update({"u_box_lo": tuple(lo), "u_box_hi": tuple(hi)})
    return lo, hi


def classification(scene: "Scene", volume: VolumeMeta, f: Feature) -> None:
    """Post-classification: texel → data value → table entry → (r, g, b, tau·D0) (include/lut.glsl).

    The table's size and span come from the TF and the data type (render/transfer.py).
    """
    tf_v = scene.versions["tf"]
    f.resources.update({"u_volume": VolumeTexture(volume.version), "u_lut": TfLut(tf_v, volume.version)})
    a, b = volume.value_mapping
    layout = table_layout(scene.tf, volume.value_range, volume.dtype)
    lo, hi = layout.domain
    dims = np.array(volume.dims, dtype=np.float64)
    # Entry u = (s - s_lo) * scale with s_lo the texel value of entry 0.
    f.uniforms.update({"u_lut_lo": (lo - b) / a, "u_lut_scale": a * (layout.entries - 1) / (hi - lo),
                       "u_lut_last": float(layout.entries - 1),
                       "u_lut_size": (float(layout.width), float(layout.rows)),
                       "u_inv_extent": tuple(1.0 / (dims * np.array(volume.spacing))),
                       "u_inv_ref_step": 1.0 / reference_step(volume)})


def skip_empty(scene: "Scene", volume: VolumeMeta, f: Feature) -> None:
    """The EmptySpaceMap and the brick grid it is indexed by."""
    f.defines["SKIP_EMPTY"] = True
    f.resources["u_empty"] = EmptySpaceMap(scene.versions["tf"], volume.version, BRICK)
    f.uniforms.update({"u_dims": tuple(float(n) for n in volume.dims), "u_spacing": tuple(volume.spacing),
                       "u_brick": float(BRICK),
                       # compute/fields.py: ceil(n / B) bricks per axis, brick b covering [bB, (b+1)B]
                       "u_brick_dims": tuple(int(math.ceil(n / BRICK)) for n in volume.dims)})


def gradient_source(volume: VolumeMeta, opts: "RenderOptions", f: Feature) -> float:
    """The gradient ``gradient_at`` reads (include/gradient.glsl): the GradientField node or central
    differences on the fly, by ``render.gradients``; shading and gradient opacity share it.

    Returns the factor from ``length(gradient_at)`` to data units per world length: the field's
    scale (render/nodes.py: gradient_field_scale), or A of the texel mapping on the fly.
    """
    precompute = opts.gradients == "precomputed" or (
        opts.gradients == "auto" and volume.voxels <= GRADIENT_AUTO_MAX_VOXELS)
    if precompute:
        f.defines["GRADIENT_PRECOMPUTED"] = True
        f.resources["u_grad"] = GradientField(volume.version)
    dims = np.array(volume.dims, dtype=np.float64)
    spacing = np.array(volume.spacing)
    f.uniforms.update({"u_texel": tuple(1.0 / dims), "u_inv_2spacing": tuple(1.0 / (2.0 * spacing))})
    return gradient_field_scale(volume.value_range, volume.spacing) if precompute else volume.value_mapping[0]


def gradient_opacity(scene: "Scene", volume: VolumeMeta, opts: "RenderOptions", f: Feature) -> None:
    """The TF's gradient-opacity curve as uniforms (include/gradient_opacity.glsl): nothing unless it is active.

    The points are uniforms, not a resource: editing them rebuilds no texture and compiles no
    program (the array size is the fixed MAX_GRADIENT_POINTS).
    """
    go = scene.tf.gradient_opacity
    if go is None or not go.active:
        return
    scale = gradient_source(volume, opts, f)
    pts = list(go.points)
    f.defines["GRADIENT_OPACITY"] = MAX_GRADIENT_POINTS
    f.uniforms.update({"u_gop": pts + [pts[-1]] * (MAX_GRADIENT_POINTS - len(pts)), "u_gop_n": len(pts),
                       "u_grad_mag": float(scale)})


def shading(scene: "Scene", volume: VolumeMeta, opts: "RenderOptions", f: Feature) -> None:
    """Blinn–Phong over the scene's lights (shading.glsl); the light count is compile-time."""
    f.defines["SHADING"] = True
    gradient_source(volume, opts, f)
    m = opts.material
    f.uniforms["u_material"] = (m.ambient, m.diffuse, m.specular, m.shininess)
    lights = world_lights(scene.lights, scene.camera)
    f.defines["N_LIGHTS"] = len(lights)
    if lights:
        rt = to_volume_frame(volume)
        f.uniforms["u_light_vec"] = [(*(rt @ np.asarray(lt.vec4[:3])), lt.vec4[3]) for lt in lights]
        f.uniforms["u_light_color"] = [lt.radiance for lt in lights]


def shades(opts: "RenderOptions") -> bool:
    """Whether samples are shaded: shading on with a lighting model other than ``none``, and the frame
    shows colour (``render.output`` shadow/ao replace the colour by one term, which needs no gradients)."""
    return opts.lighting != "none" and opts.output == "color"


def illumination(scene: "Scene", volume: VolumeMeta, opts: "RenderOptions", f: Feature) -> None:
    """The light cache of ``render.illumination`` (AO/bleeding, a shadow cache per light, spot and
    area factors, ``render.output``) for any renderer's pass: call after :func:`shading`.
    The pass's fragment shader includes ``include/shading.glsl`` (which includes ``light.glsl``)
    and, for ``render.output``, ``include/light.glsl`` with ``rgb = vec3(light_output(p))``."""
    from ...light.plan import illumination as light_feature
    light_feature(scene, volume, opts, f)


def clip_planes(opts: "RenderOptions", f: Feature, volume: VolumeMeta | None = None) -> None:
    """World planes ``n·p + d >= 0`` in the volume frame: (Rᵀn)·q + d, the same set of points."""
    if opts.clip_planes:
        rt = to_volume_frame(volume)
        f.defines["N_CLIP_PLANES"] = len(opts.clip_planes)
        # unit normals: the same half-spaces, and none vanishes in float32 (render/geometry.py)
        f.uniforms["u_planes"] = [unit_plane(rt @ np.asarray(p[:3], dtype=np.float64), p[3]) for p in opts.clip_planes]


def background(opts: "RenderOptions") -> tuple[float, float, float, float]:
    """The background as premultiplied RGBA."""
    bg = np.asarray(opts.background, dtype=np.float64)
    return (*(bg[:3] * bg[3]), bg[3])  # type: ignore[return-value]
