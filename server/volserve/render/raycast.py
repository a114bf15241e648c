"""RaycastPass: one full-screen draw of ``raycast.frag`` into a float RGBA target."""

from __future__ import annotations

import math

import moderngl
import numpy as np

from ..volume import Volume
from .plan import EMPTY_SPACE_MAP, GRADIENT_FIELD, PassPlan, Plan
from .scene import Scene
from .transfer import reference_step
from .volume_texture import value_mapping

#: Voxels per brick edge of the min-max bricks: 8 keeps the empty-space map small (32^3 for
#: 256^3) while still skipping most of the air around CT data.
BRICK = 8


def box_bounds(volume: Volume, crop) -> tuple[np.ndarray, np.ndarray]:
    """World-space box spanned by the voxel centres, intersected with the normalised crop box."""
    half = 0.5 * volume.extent
    lo, hi = -half, half.copy()
    if crop is not None:
        cmin, cmax = (np.asarray(c, dtype=np.float64) for c in crop)
        lo, hi = -half + cmin * 2 * half, -half + cmax * 2 * half
    return lo, hi


def set_uniforms(prog: moderngl.Program, values: dict) -> None:
    """Set only the uniforms the compiled variant kept (the compiler drops unused ones)."""
    for name, value in values.items():
        if name in prog:
            u = prog[name]
            # moderngl takes a 1-element uniform array (vec4 u_planes[1]) as a plain vec4.
            if u.array_length == 1 and isinstance(value, list) and len(value) == 1:
                value = value[0]
            u.value = value


def frame_uniforms(scene: Scene, volume: Volume, plan: Plan, lut_domain: tuple[float, float],
                   lut_size: int) -> dict:
    opts = scene.render.for_quality(plan.interactive)
    eye, fwd, rs, us = scene.camera.basis(plan.width / plan.height)
    d0 = reference_step(volume)
    a, b = value_mapping(volume)
    lo, hi = lut_domain
    k = (lut_size - 1) / (lut_size * (hi - lo))
    box_lo, box_hi = box_bounds(volume, opts.crop)
    dims = np.array(volume.dims, dtype=np.float64)
    spacing = np.array(volume.spacing)
    step = plan.step * d0
    diag = float(np.linalg.norm(box_hi - box_lo))
    bg = np.asarray(opts.background, dtype=np.float64)
    m = opts.material
    u = {
        "u_eye": tuple(eye), "u_fwd": tuple(fwd), "u_right": tuple(rs), "u_upv": tuple(us),
        "u_ortho": int(scene.camera.projection == "orthographic"),
        "u_size": (plan.width, plan.height),
        "u_lut_scale": a * k, "u_lut_offset": (b - lo) * k + 0.5 / lut_size,
        "u_inv_extent": tuple(1.0 / (dims * spacing)),
        "u_box_lo": tuple(box_lo), "u_box_hi": tuple(box_hi),
        "u_step": step, "u_inv_ref_step": 1.0 / d0, "u_ert": opts.ert,
        "u_seed": opts.seed & 0xFFFFFFFF, "u_jitter": 1.0 if opts.jitter else 0.0,
        "u_background": (*(bg[:3] * bg[3]), bg[3]),
        "u_max_steps": int(math.ceil(diag / step)) + 2,
        "u_dims": tuple(dims), "u_spacing": tuple(spacing), "u_brick": float(BRICK),
        "u_brick_dims": tuple(int(math.ceil((n - 1) / BRICK)) if n > 1 else 1 for n in volume.dims),
        "u_light_dir": tuple(-fwd), "u_material": (m.ambient, m.diffuse, m.specular, m.shininess),
        "u_texel": tuple(1.0 / dims), "u_inv_2spacing": tuple(1.0 / (2.0 * spacing)),
    }
    if opts.clip_planes:
        u["u_planes"] = [tuple(p) for p in opts.clip_planes]
    return u


class RaycastPass:
    """Binds the plan's resources to texture units and draws one full-screen triangle."""

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self.vao_cache: dict[int, moderngl.VertexArray] = {}

    def run(self, prog: moderngl.Program, pplan: PassPlan, uniforms: dict, textures: dict,
            fbo: moderngl.Framebuffer) -> None:
        units = {"u_volume": textures["volume_texture"]}
        if "tf_lut" in textures:
            units["u_lut"] = textures["tf_lut"]
        if EMPTY_SPACE_MAP in pplan.requires:
            units["u_empty"] = textures[EMPTY_SPACE_MAP]
        if GRADIENT_FIELD in pplan.requires:
            units["u_grad"] = textures[GRADIENT_FIELD]
        for unit, (name, tex) in enumerate(units.items()):
            tex.use(location=unit)
            if name in prog:
                prog[name].value = unit
        set_uniforms(prog, uniforms)
        vao = self.vao_cache.get(prog.glo)
        if vao is None:
            vao = self.vao_cache[prog.glo] = self.ctx.vertex_array(prog, [])
        fbo.use()
        fbo.viewport = (0, 0, fbo.width, fbo.height)
        vao.render(moderngl.TRIANGLES, vertices=3)
