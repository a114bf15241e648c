"""Plan pieces of the three splatters (thesis 2.5 and ch. 5): sheet geometry and the passes.

A splatter's frame is, per sheet (or layer) front to back: a *splat pass* that draws the
sheet's bucket of voxels as instanced quads into a float sheet target, blended "add" (each
fragment adds (w s, w) and w g: post-classification, thesis 2.5.3), and a *composite pass*
that reads the sheet back per pixel, takes the normalised value sum(w s) / sum(w), classifies
it with the scene's TF table, shades it and blends it "under" into an accumulator over the
ray's segment in the sheet's slab (as slicing.frag does for its slices). The accumulator
then goes over the background into the frame. Opacity culling (``render.ert`` > 0): splat
fragments on pixels whose transmittance is below ``ert`` are dropped (thesis 5.4).

Geometry is in *index space* (voxel (i, j, k) at x = (i, j, k)), where the kernels are
defined: a sheet is the plane ``n . x = c`` with slab ``|n . x - c| <= slab``. World space
(the volume frame) is ``p = (x - (dims - 1)/2) * spacing``. Pure functions: no GL.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from ...splat import kernels
from ...splat.buckets import REACH_GAUSSIAN, REACH_LAYERED
from ...splat.nodes import (CubicFootprints, EffectiveSplats, GaussianFootprint, GaussianSlabTable, SheetTarget,
                            TargetTexture)
from ..nodes import GradientField, Node, ProgramVariant, VolumeTexture
from ..plan import (UNDER, BlendState, FrameRequest, FullScreenTriangle, InstancedSplats, Pass, Plan, ProxySlices,
                    VolumeMeta, frame_size, sorted_defines)
from ..shaders import expand
from ..transfer import reference_step
from . import common

if TYPE_CHECKING:
    from ..options import RenderOptions
    from ..scene import Scene

#: Footprints add up in the sheet: dst += src on every channel.
ADD = BlendState("one", "one", "one", "one")
#: kappa of L_{i-1}, L_i, L_{i+1} (thesis 5.2), derived from the cubic's integral.
KAPPA = kernels.kappa()

_SPLAT = ("splat.vert", "splat.frag")
_COMPOSITE = ("splat_sheet.vert", "splat_composite.frag")
_UNIFORM = re.compile(r"^\s*uniform\s+\w+\s+(\w+)", re.M)


@lru_cache(maxsize=None)
def _declared(*names: str) -> frozenset[str]:
    return frozenset(u for n in names for u in _UNIFORM.findall(expand(n)))


@dataclass
class Setup:
    """What every pass of one splatted frame shares."""

    opts: "RenderOptions"
    width: int
    height: int
    composite: common.Feature        # camera, box, classification, shading, clip planes
    eye: np.ndarray
    fwd: np.ndarray
    corners: np.ndarray              # unit ray directions at the image corners (and the centre)
    spacing: np.ndarray
    half_n: np.ndarray
    dims: tuple[int, int, int]
    box: tuple[np.ndarray, np.ndarray]
    volume: VolumeMeta
    precompute: bool                 # gradients from the GradientField node (else central differences)

    @property
    def shading(self) -> bool:
        """Samples are lit (common.shades): the sheets carry gradients."""
        return bool(self.composite.defines.get("SHADING"))

    @property
    def formats(self) -> tuple[int, ...]:
        """Sheet attachments: (sum w s, sum w), and sum w g when shading."""
        return (2, 4) if self.shading else (2,)

    @property
    def accum(self) -> SheetTarget:
        return SheetTarget(self.width, self.height, "accum", (4,))

    @property
    def cull(self) -> bool:
        return self.opts.ert > 0.0


def setup(scene: "Scene", volume: VolumeMeta, request: FrameRequest) -> Setup:
    opts = scene.render.for_quality(request.interactive)
    width, height = frame_size(scene, request)
    f = common.Feature()
    eye, _ = common.camera(scene, width, height, f, volume)
    lo, hi = common.box(volume, opts, f)
    common.classification(scene, volume, f)
    f.defines[f"COMPOSITING_{opts.compositing.upper()}"] = True
    precompute = False
    if common.shades(opts):
        common.shading(scene, volume, opts, f)
        # The splat passes read the gradients (per voxel); the composite gets them from the sheets.
        precompute = bool(f.defines.pop("GRADIENT_PRECOMPUTED", False))
        f.resources.pop("u_grad", None)
    common.illumination(scene, volume, opts, f)   # the light cache (light/plan.py), in the composite
    common.clip_planes(opts, f, volume)
    u = f.uniforms
    fwd, rs, us = (np.asarray(u[k], dtype=np.float64) for k in ("u_fwd", "u_right", "u_upv"))
    if u["u_ortho"]:
        corners = fwd[None, :]
    else:
        c = np.array([fwd + sx * rs + sy * us for sx in (-1, 1) for sy in (-1, 1)] + [fwd])
        corners = c / np.linalg.norm(c, axis=1, keepdims=True)
    dims = tuple(int(n) for n in volume.dims)
    return Setup(opts, width, height, f, np.asarray(eye, dtype=np.float64), fwd, corners,
                 np.asarray(volume.spacing, dtype=np.float64), (np.array(dims, dtype=np.float64) - 1.0) / 2.0,
                 dims, (lo, hi), volume, precompute)


def major_axis(fwd: np.ndarray, spacing: np.ndarray) -> tuple[int, int]:
    """(axis, sign) of the view direction's largest component in index space (45-degree sectors)."""
    d = np.asarray(fwd, dtype=np.float64) / spacing
    a = int(np.argmax(np.abs(d)))
    return a, (1 if d[a] >= 0 else -1)


def in_plane_axes(axis: int) -> tuple[int, int]:
    return (axis + 1) % 3, (axis + 2) % 3


def unit(axis: int) -> tuple[float, float, float]:
    e = [0.0, 0.0, 0.0]
    e[axis] = 1.0
    return tuple(e)  # type: ignore[return-value]


def effective_splats(scene: "Scene", volume: VolumeMeta, opts: "RenderOptions", reach: int) -> EffectiveSplats:
    """``render.skip_empty`` on: the voxels the TF can make visible; off: every voxel (TF-independent)."""
    if opts.skip_empty:
        return EffectiveSplats(scene.versions["tf"], volume.version, reach)
    return EffectiveSplats(0, volume.version, -1)


@dataclass(frozen=True)
class Sheet:
    """Plane ``n . x = c`` (index space) with in-plane axes u, v and slab half thickness ``slab``."""

    n: tuple[float, float, float]
    u: tuple[float, float, float]
    v: tuple[float, float, float]
    c: float
    slab: float


def splat_pass(s: Setup, name: str, sheet: Sheet, source: Node, lo: int, hi: int, target: SheetTarget,
               kernel: str) -> Pass:
    """Draw buckets lo..hi of ``source`` into ``target`` (cleared first), added."""
    defines: dict[str, Any] = {f"KERNEL_{kernel.upper()}": True}
    resources: dict[str, Node] = {"u_splats": source, "u_volume": VolumeTexture(s.volume.version)}
    u = s.composite.uniforms
    uniforms: dict[str, Any] = {k: u[k] for k in ("u_eye", "u_fwd", "u_right", "u_upv", "u_ortho")}
    uniforms.update({"u_spacing": tuple(s.spacing), "u_half_n": tuple(s.half_n), "u_sheet_n": sheet.n,
                     "u_sheet_u": sheet.u, "u_sheet_v": sheet.v, "u_sheet_c": float(sheet.c)})
    if kernel == "gaussian":
        resources["u_footprint"] = GaussianFootprint()
        resources["u_slab_cdf"] = GaussianSlabTable()
        uniforms["u_slab"] = float(sheet.slab)
    else:
        resources["u_footprints"] = CubicFootprints()
        uniforms["u_shear_steps"] = kernels.SHEAR_STEPS
    if s.shading:
        defines["SHADING"] = True
        if s.precompute:
            defines["GRADIENT_PRECOMPUTED"] = True
            resources["u_grad"] = GradientField(s.volume.version)
        else:
            uniforms["u_inv_spacing"] = tuple(1.0 / s.spacing)
    if s.cull:
        defines["CULL"] = True
        resources["u_accum"] = s.accum
        uniforms["u_ert"] = float(s.opts.ert)
    return Pass(name, ProgramVariant(*_SPLAT, sorted_defines(defines)), resources, uniforms,
                InstancedSplats(source, lo, hi), blend=ADD, clear=(0.0, 0.0, 0.0, 0.0), target=target)


def composite_pass(s: Setup, name: str, sheet: Sheet, cur: SheetTarget,
                   neighbours: tuple[SheetTarget, SheetTarget] | None = None) -> Pass:
    """Composite the sheet in ``cur`` (kappa-corrected from ``neighbours`` = (prev, next) when layered)."""
    f = s.composite
    declared = _declared(*_COMPOSITE)
    defines = {k: v for k, v in f.defines.items() if k not in ("SKIP_EMPTY", "GRADIENT_PRECOMPUTED")}
    resources: dict[str, Node] = {k: n for k, n in f.resources.items() if k in declared}
    uniforms: dict[str, Any] = {k: v for k, v in f.uniforms.items() if k in declared}
    resources["u_sheet"] = cur
    if s.shading:
        resources["u_sheet_grad"] = TargetTexture(cur, 1)
    if neighbours is not None:
        prev, nxt = neighbours
        defines["LAYERED"] = True
        resources["u_prev"], resources["u_next"] = prev, nxt
        if s.shading:
            resources["u_prev_grad"], resources["u_next_grad"] = TargetTexture(prev, 1), TargetTexture(nxt, 1)
        uniforms["u_kappa"] = KAPPA
    n = np.asarray(sheet.n, dtype=np.float64)
    nw = n / s.spacing                       # the plane in world: (n / spacing) . p = c - n . half_n
    length = float(np.linalg.norm(nw))
    nwu = nw / length
    half_world = sheet.slab / length
    c_min = max(float(np.abs(s.corners @ nwu).min()), 0.05)
    lo, hi = s.box
    margin = half_world / c_min * 1.01 + 1e-6 * float(np.linalg.norm(hi - lo))
    uniforms.update({"u_inv_spacing": tuple(1.0 / s.spacing), "u_half_n": tuple(s.half_n), "u_sheet_n": sheet.n,
                     "u_sheet_c": float(sheet.c), "u_slab": float(sheet.slab),
                     "u_plane": (*nwu, float((sheet.c - n @ s.half_n) / length)),
                     "u_proxy_lo": tuple(lo - margin), "u_proxy_hi": tuple(hi + margin)})
    return Pass(name, ProgramVariant(*_COMPOSITE, sorted_defines(defines)), resources, uniforms,
                ProxySlices(1), blend=UNDER, target=s.accum)


def framed(s: Setup, passes: list[Pass], interactive: bool) -> Plan:
    """Clear the accumulator, run ``passes``, put the result over the background into the frame."""
    clear = Pass("clear accumulator", ProgramVariant("fullscreen.vert", "splat_resolve.frag"),
                 geometry=ProxySlices(0), clear=(0.0, 0.0, 0.0, 0.0), target=s.accum)
    resolve = Pass("resolve", ProgramVariant("fullscreen.vert", "splat_resolve.frag"), {"u_accum": s.accum},
                   {"u_background": common.background(s.opts)}, FullScreenTriangle())
    return Plan(passes=(clear, *passes, resolve), width=s.width, height=s.height, step=s.opts.step,
                interactive=interactive)


def world_step(s: Setup) -> float:
    """``render.step`` in world units (voxels of the smallest spacing, as every renderer reads it)."""
    return s.opts.step * reference_step(s.volume)


__all__ = ["ADD", "KAPPA", "REACH_GAUSSIAN", "REACH_LAYERED", "Setup", "Sheet", "composite_pass", "effective_splats",
           "framed", "in_plane_axes", "major_axis", "setup", "splat_pass", "unit", "world_step"]
