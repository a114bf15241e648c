"""The 3D summed-area table of the extinction volume (thesis 4.3.1), exact by construction.

**The trap.** A float32 SAT of a 256³ grid holds prefix sums up to ~10⁷ times a cell's value;
a one-cell box far from the origin is then the difference of numbers whose float32 rounding
(~1 part in 10⁷ of the prefix) is as large as the box itself: published float32
implementations read 0.5–1.0 of such a box's value (``float32_box_error`` shows it).

**The remedy chosen: fixed point with wrap-around arithmetic.** Each cell's τ (optical depth per
reference step, ≤ ``TAU_MAX`` = −ln(1 − ALPHA_MAX) ≈ 13.8) is rounded to a multiple of 2⁻³²
(``FIXED_BITS``) and summed in uint64. Unsigned addition is exact modulo 2⁶⁴, so the eight-term
inclusion–exclusion of a box is its exact fixed-point sum whenever that sum is below 2⁶⁴ —
guaranteed for every box when cells · TAU_MAX · 2³² < 2⁶⁴ (``MAX_CELLS``: 3.1·10⁸ cells,
678³; the light cache stops at 256³). The only error left is the rounding of each cell,
≤ 2⁻³³ per cell: a box of k cells is off by at most k · 2⁻³³ in absolute terms, whatever
its position. Why not the alternatives: float64 prefix sums (where the device has fp64)
still cancel — a one-cell box at the far corner of 512³ keeps ~8 significant digits, and GL
texture fetches of doubles need packing anyway; tiling or mean-offsetting shrink the
cancellation without removing it. Integers need no fp64 on the device and make the GL
lookup exact too (two 32-bit words per entry, RG32UI, read with ``texelFetch``; the 64-bit
adds are emulated with ``uaddCarry``/``usubBorrow``, include/light_sat.glsl).

Cost: 8 bytes per entry (a float32 SAT needs 4), three O(n) passes; measured in
``volserve bench light``.
"""

from __future__ import annotations

import math

import numpy as np
import pyopencl as cl

from ..compute.context import cl_context
from ..compute.fields import _launch
from ..render.transfer import ALPHA_MAX

FIXED_BITS = 32
FIXED_ONE = float(2 ** FIXED_BITS)
#: Largest optical depth per reference step a cell can hold (the TF's opacity clamp).
TAU_MAX = float(-math.log1p(-ALPHA_MAX))
#: Most cells for which every box sum stays below 2^64 (so wrap-around cancels exactly).
MAX_CELLS = int(2.0 ** (64 - FIXED_BITS) / TAU_MAX)

_MF = cl.mem_flags


def sat_shape(cells_zyx: tuple[int, int, int]) -> tuple[int, int, int]:
    return tuple(n + 1 for n in cells_zyx)  # type: ignore[return-value]


def build_sat(values: np.ndarray) -> np.ndarray:
    """The fixed-point SAT of a (Z, Y, X) grid of values in [0, TAU_MAX]: uint64 of shape (Z+1, Y+1, X+1),
    zero on index 0 of every axis, by OpenCL (the numpy oracle :func:`sat_oracle` gives the same bits)."""
    v = np.ascontiguousarray(values, dtype=np.float32)
    if v.ndim != 3:
        raise ValueError(f"expected a (Z, Y, X) grid, got shape {v.shape}")
    cz, cy, cx = v.shape
    if v.size > MAX_CELLS:
        raise ValueError(f"{v.size} cells exceed the exact fixed-point bound of {MAX_CELLS}")
    ctx = cl_context()
    prog = ctx.program("sat")
    out = np.empty(sat_shape(v.shape), dtype=np.uint64)
    v_buf = cl.Buffer(ctx.context, _MF.READ_ONLY | _MF.COPY_HOST_PTR, hostbuf=v)
    s_buf = cl.Buffer(ctx.context, _MF.READ_WRITE, out.nbytes)
    cl.enqueue_fill_buffer(ctx.queue, s_buf, np.uint64(0), 0, out.nbytes)
    _launch(ctx, cl.Kernel(prog, "sat_rows"), (cy, cz), (16, 4), v_buf, np.uint32(cx), np.uint32(cy),
            np.uint32(cz), s_buf)
    dims1 = (np.uint32(cx + 1), np.uint32(cy + 1), np.uint32(cz + 1))
    _launch(ctx, cl.Kernel(prog, "sat_columns"), (cx + 1, cz + 1), (16, 4), s_buf, *dims1)
    _launch(ctx, cl.Kernel(prog, "sat_planes"), (cx + 1, cy + 1), (16, 4), s_buf, *dims1)
    cl.enqueue_copy(ctx.queue, out, s_buf)
    return out


def quantise(values: np.ndarray) -> np.ndarray:
    """Each value as its nearest multiple of 2^-32 (ties to even), in units of 2^-32: what the kernel sums."""
    return np.rint(np.asarray(values, dtype=np.float32).astype(np.float64) * FIXED_ONE).astype(np.uint64)


def sat_oracle(values: np.ndarray) -> np.ndarray:
    """numpy oracle of :func:`build_sat`: the same fixed point, cumulative sums in wrapping uint64."""
    q = quantise(values)
    out = np.zeros(sat_shape(q.shape), dtype=np.uint64)
    out[1:, 1:, 1:] = np.cumsum(np.cumsum(np.cumsum(q, axis=0, dtype=np.uint64), axis=1, dtype=np.uint64),
                                axis=2, dtype=np.uint64)
    return out


def box_sums(sat: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Sums over the cell boxes [lo, hi) (int arrays (..., (x, y, z)), clipped to the grid), float64.

    Inclusion–exclusion of eight entries in wrapping uint64, then one conversion: exact up to
    the conversion's rounding (and the cells' quantisation).
    """
    shape = np.array(sat.shape[::-1]) - 1          # cells (x, y, z)
    lo = np.clip(np.asarray(lo, dtype=np.int64), 0, shape)
    hi = np.clip(np.asarray(hi, dtype=np.int64), 0, shape)
    hi = np.maximum(hi, lo)
    x0, y0, z0 = lo[..., 0], lo[..., 1], lo[..., 2]
    x1, y1, z1 = hi[..., 0], hi[..., 1], hi[..., 2]
    s = sat
    with np.errstate(over="ignore"):
        total = (s[z1, y1, x1] - s[z1, y1, x0] - s[z1, y0, x1] - s[z0, y1, x1]
                 + s[z1, y0, x0] + s[z0, y1, x0] + s[z0, y0, x1] - s[z0, y0, x0])
    return total.astype(np.float64) / FIXED_ONE


def direct_box_sums(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The float64 oracle: each box summed straight from the grid (no table at all)."""
    v = np.asarray(values)
    out = np.empty(len(lo))
    for n, ((x0, y0, z0), (x1, y1, z1)) in enumerate(zip(np.asarray(lo), np.asarray(hi))):
        out[n] = v[z0:z1, y0:y1, x0:x1].astype(np.float64).sum()
    return out


def float32_box_sums(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """What a float32 SAT (sequential float32 prefix sums, as on GPUs) returns for the same boxes: the trap."""
    v = np.asarray(values, dtype=np.float32)
    s = np.zeros(sat_shape(v.shape), dtype=np.float32)
    s[1:, 1:, 1:] = np.cumsum(np.cumsum(np.cumsum(v, axis=0, dtype=np.float32), axis=1, dtype=np.float32),
                              axis=2, dtype=np.float32)
    x0, y0, z0 = (np.asarray(lo)[:, i] for i in range(3))
    x1, y1, z1 = (np.asarray(hi)[:, i] for i in range(3))
    total = (s[z1, y1, x1] - s[z1, y1, x0] - s[z1, y0, x1] - s[z0, y1, x1]
             + s[z1, y0, x0] + s[z0, y1, x0] + s[z0, y0, x1] - s[z0, y0, x0])
    return total.astype(np.float64)


def random_boxes(cells_xyz: tuple[int, int, int], count: int, rng: np.random.Generator,
                 max_side: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """``count`` boxes of 1..max_side cells per axis anywhere in the grid (half of them against its far corner)."""
    n = np.asarray(cells_xyz)
    side = rng.integers(1, max_side + 1, size=(count, 3))
    side = np.minimum(side, n)
    lo = (rng.random((count, 3)) * (n - side + 1)).astype(np.int64)
    far = rng.random(count) < 0.5
    lo[far] = (n - side)[far]
    return lo, lo + side


def upload_sat(gl, sat: np.ndarray):
    """The SAT as an RG32UI 3D texture (low word, high word), nearest filtering: read with texelFetch only."""
    import moderngl
    cz1, cy1, cx1 = sat.shape
    tex = gl.texture3d((cx1, cy1, cz1), 2, np.ascontiguousarray(sat).view(np.uint32).tobytes(), dtype="u4")
    tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
    tex.repeat_x = tex.repeat_y = tex.repeat_z = False
    return tex
