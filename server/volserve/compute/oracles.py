"""numpy oracles of the OpenCL kernels in :mod:`.fields`, written for obviousness rather than speed.

Used only by the tests: the product path is OpenCL. ``real`` is the float
type of the index arithmetic (``fields.index_real()``), so that histogram
bins and LUT indices computed here agree bit for bit with the device.
"""

from __future__ import annotations

import math

import numpy as np


def histogram(data: np.ndarray, bins: int = 256, value_range: tuple[float, float] | None = None,
              real: type[np.floating] = np.float64) -> np.ndarray:
    """Counts per bin as numpy.histogram: floor((v − lo)·bins/(hi − lo)) corrected against the edges
    lo + i·step, top value in the last bin, values outside [lo, hi] dropped."""
    if value_range is None:
        value_range = (float(data.min()), float(data.max()))
    lo, hi = float(value_range[0]), float(value_range[1])
    scale = real(bins / (hi - lo) if hi > lo else 0.0)
    v = data.reshape(-1).astype(real)
    v = v[(v >= real(lo)) & (v <= real(hi))]
    b = np.minimum(np.floor((v - real(lo)) * scale).astype(np.int64), bins - 1)
    step = real((hi - lo) / bins)
    low = (step > 0) & (b > 0) & (v < real(lo) + b.astype(real) * step)
    high = (step > 0) & ~low & (b + 1 < bins) & (v >= real(lo) + (b + 1).astype(real) * step)
    b = b - low + high
    return np.bincount(b, minlength=bins).astype(np.int64)


def minmax_bricks(data: np.ndarray, brick: int = 8) -> np.ndarray:
    """(min, max) over voxels [b·B, (b+1)·B] inclusive per axis, clamped to the volume."""
    shape = tuple(math.ceil(n / brick) for n in data.shape)
    out = np.empty(shape + (2,), dtype=np.float32)
    for bz, by, bx in np.ndindex(*shape):
        # Slicing to (b+1)·B + 1 includes the apron voxel; numpy clamps the end to the array.
        block = data[bz * brick:(bz + 1) * brick + 1, by * brick:(by + 1) * brick + 1,
                     bx * brick:(bx + 1) * brick + 1]
        out[bz, by, bx] = (block.min(), block.max())
    return out


def gradient_field(data: np.ndarray, spacing: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> np.ndarray:
    """Central differences / (2·spacing), one-sided at borders, in float64; components (d/dx, d/dy, d/dz)."""
    sx, sy, sz = spacing
    # np.gradient with edge_order=1 is exactly Eq. 2.30 inside and first-order one-sided differences at the ends.
    gz, gy, gx = np.gradient(data.astype(np.float64), sz, sy, sx, edge_order=1)
    return np.stack([gx, gy, gz], axis=-1)


def empty_space_map(bricks: np.ndarray, lut_alpha: np.ndarray, domain: tuple[float, float],
                    real: type[np.floating] = np.float64) -> np.ndarray:
    """1 where every LUT entry floor(u(min)) .. ceil(u(max)) (clamped) has zero opacity; checked entry by entry."""
    alpha = np.asarray(lut_alpha).reshape(-1)
    n = alpha.size
    lo, hi = float(domain[0]), float(domain[1])
    scale = real((n - 1) / (hi - lo))
    out = np.zeros(bricks.shape[:-1], dtype=np.uint8)
    for idx in np.ndindex(*out.shape):
        vmin, vmax = (real(v) for v in bricks[idx])
        i0 = int(np.clip(np.floor((vmin - real(lo)) * scale), 0, n - 1))
        i1 = int(np.clip(np.ceil((vmax - real(lo)) * scale), 0, n - 1))
        out[idx] = 0 if np.any(alpha[i0:i1 + 1] > 0) else 1
    return out
