"""Adaptive sampling: a step per brick from the TF's variation over the brick's min-max range.

Inside a brick whose values span [min, max], the classified field can vary at most by
V = the largest spread over that range of any premultiplied channel of one reference step
(r a, g a, b a, a), by the exact TF tabulated (render/transfer.py). Where V = 0 the
segment integral is exact for any step (constant tau and colour); elsewhere the midpoint
rule's error over a brick of B voxels falls with (h/B)^2 V, so the step a brick allows is

    h_b = B sqrt(budget / V)   voxels of the reference step, at most MAX_STEP_VOXELS,

with ``render.adaptive_error`` the budget (premultiplied RGBA per reference step). The
shader takes the scene's step times the largest power of two (at most
``ADAPTIVE_MAX_FACTOR``) that fits h_b, so coarse grids nest in fine ones; a coarse
segment stops at its brick's far face. The budget is a knob, not a guarantee: the bench
(bench/pareto.py) measures the error each budget gives against the float64 reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .nodes import BRICK, MinMaxBricks, TfTable
from .resources import BuildContext, Node

#: Steps grow to at most this many times the scene's step.
ADAPTIVE_MAX_FACTOR = 8
#: The cap on a brick's allowed step, voxels (a homogeneous brick).
MAX_STEP_VOXELS = 64.0
#: Bins of the range queries over the table (each bin keeps its entries' min and max: conservative).
_BINS = 4096


def premultiplied(rgba: np.ndarray) -> np.ndarray:
    return np.concatenate([rgba[:, :3] * rgba[:, 3:4], rgba[:, 3:4]], axis=1)


def range_spread(table_rgba: np.ndarray, domain: tuple[float, float], lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Max over channels of (max - min) of the premultiplied table over each value range [lo, hi]."""
    pm = premultiplied(table_rgba)
    n = pm.shape[0]
    bins = min(_BINS, n)
    edges = np.linspace(0, n, bins + 1).astype(np.intp)
    edges[-1] = n
    bmax = np.maximum.reduceat(pm, edges[:-1], axis=0)
    bmin = np.minimum.reduceat(pm, edges[:-1], axis=0)
    # Sparse tables over the bins: level k holds max/min over 2^k consecutive bins.
    mx, mn = [bmax], [bmin]
    k = 1
    while (1 << k) <= bins:
        w = 1 << (k - 1)
        mx.append(np.maximum(mx[-1][:-w], mx[-1][w:]))
        mn.append(np.minimum(mn[-1][:-w], mn[-1][w:]))
        k += 1
    a, b = domain

    def entry(v):
        u = np.clip((np.asarray(v, dtype=np.float64) - a) / (b - a) * (n - 1), 0, n - 1)
        return u
    # The entries a linear filter between them can read: floor(u(lo)) .. ceil(u(hi)).
    i0 = np.floor(entry(lo)).astype(np.intp)
    i1 = np.ceil(entry(hi)).astype(np.intp)
    b0 = np.searchsorted(edges, i0, side="right") - 1
    b1 = np.searchsorted(edges, i1, side="right") - 1
    b0, b1 = np.clip(b0, 0, bins - 1), np.clip(b1, 0, bins - 1)
    length = b1 - b0 + 1
    lvl = np.floor(np.log2(length)).astype(np.intp)
    out = np.zeros(np.shape(lo))
    for k in np.unique(lvl):
        sel = lvl == k
        l0, l1 = b0[sel], b1[sel] - (1 << k) + 1
        top = np.maximum(mx[k][l0], mx[k][l1])
        bot = np.minimum(mn[k][l0], mn[k][l1])
        out[sel] = (top - bot).max(axis=-1)
    return out


def brick_steps(bricks: np.ndarray, table_rgba: np.ndarray, domain: tuple[float, float], budget: float,
                brick: int = BRICK) -> np.ndarray:
    """(bz, by, bx) float32 allowed step per brick in voxels of the reference step."""
    spread = range_spread(table_rgba, domain, bricks[..., 0].ravel(), bricks[..., 1].ravel())
    with np.errstate(divide="ignore"):
        h = np.where(spread > 0, brick * np.sqrt(budget / np.maximum(spread, 1e-300)), MAX_STEP_VOXELS)
    return np.minimum(h, MAX_STEP_VOXELS).reshape(bricks.shape[:-1]).astype(np.float32)


@dataclass(frozen=True)
class BrickSteps(Node):
    """The step each brick allows (voxels of D0), an R16F 3D texture fetched per segment."""

    tf: int
    volume: int
    budget: float
    brick: int = BRICK
    kind: ClassVar[str] = "brick_steps"

    def inputs(self) -> tuple[Node, ...]:
        return (TfTable(self.tf, self.volume), MinMaxBricks(self.volume, self.brick))

    def build(self, ctx: BuildContext, table: Any, bricks: np.ndarray) -> Any:
        import moderngl
        steps = brick_steps(bricks, table.rgba, table.domain, self.budget, self.brick)
        bz, by, bx = steps.shape
        tex = ctx.gl.texture3d((bx, by, bz), 1, np.ascontiguousarray(steps, dtype=np.float16).tobytes(), dtype="f2")
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        return tex


def max_segments(chord: float, step: float, spacing: tuple[float, float, float], brick: int = BRICK) -> int:
    """A bound on the loop count of an adaptive ray: fixed-step segments plus brick crossings."""
    cell = brick * min(spacing)
    return int(math.ceil(chord / step)) + 3 * int(math.ceil(chord / cell)) + 6


def sampling(scene, volume, opts, f, chord: float) -> None:
    """The plan pieces of ``render.preintegrated`` and ``render.adaptive_error`` (ray caster).

    ``f`` is the pass's feature collection (renderers/common.py); ``chord`` the box diagonal.
    """
    from .preintegration import PreintegratedTf, preint_grid
    from .transfer import reference_step
    tf_v = scene.versions["tf"]
    step = opts.step * reference_step(volume)
    if opts.preintegrated:
        a, b = volume.value_mapping
        lo, hi, n = preint_grid(scene.tf, volume.value_range, volume.dtype)
        f.defines["PREINTEGRATED"] = True
        f.resources["u_preint"] = PreintegratedTf(tf_v, volume.version)
        f.uniforms.update({"u_pre_lo": (lo - b) / a, "u_pre_scale": a * (n - 1) / (hi - lo),
                           "u_pre_n": float(n)})
    if opts.adaptive_error > 0:
        f.defines["ADAPTIVE"] = True
        f.resources["u_brick_step"] = BrickSteps(tf_v, volume.version, float(opts.adaptive_error), BRICK)
        f.uniforms.update({"u_dims": tuple(float(n) for n in volume.dims), "u_spacing": tuple(volume.spacing),
                           "u_brick": float(BRICK),
                           "u_brick_dims": tuple(int(math.ceil(n / BRICK)) for n in volume.dims),
                           "u_adaptive_max": float(ADAPTIVE_MAX_FACTOR),
                           "u_ref_step": reference_step(volume)})
        f.uniforms["u_max_steps"] = max_segments(chord, step, volume.spacing)
    elif opts.preintegrated:
        f.uniforms["u_max_steps"] = int(math.ceil(chord / step)) + 3
