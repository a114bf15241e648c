"""Effective splats and the O(n) bucket sorts of sheet and layered splatting (thesis 2.5.2, 5.1.1, 5.4). Pure numpy.

**Effective splats.** A voxel whose removal could change no visible pixel is not splatted.
With post-classification and normalised sheets that is not "its own value is transparent":
the normalised value near a removed voxel is its neighbours' (an opaque surface would grow
into the removed air), so the rule is: voxel j is kept iff the TF is non-transparent
somewhere in [min, max] of the voxel values within ``reach`` of j (a cube). If j is removed
and every contributor of a point q lies within the reach of j, q's normalised value, with or
without j, lies in that transparent range: no visible change. The worst-case contributor
spread gives large reaches (sheared layered footprints of adjacent layers, Gaussian slabs
of thick sheets), but measured on neghip, engine and aneurism at 128^2 (BENCH_TF, step 1),
against every voxel splatted: reach 0 (own value, the thesis's count) changes pixels by up
to 0.97; reach 1 by 0.006 (layered) and 0.013 (sheets); :data:`REACH_LAYERED` = 2 and
:data:`REACH_GAUSSIAN` = 3 change none (bit-identical), and tests/test_splat_renderers.py
holds them to 1e-5. "Transparent" is the renderers' own table, conservatively: every entry a
value range can interpolate between has opacity 0 (as the empty-space map).

**Buckets.** Within a sheet the splatting order does not matter (the footprints only sum),
so voxels need a partial sort by sheet, not a depth sort: a counting sort keyed by the
bucket, O(n + buckets). Axis-aligned sheets and layers key on the voxel's slice along the
major axis (valid until that axis changes: thesis 5.1.1's 45-degree boundary); view-aligned
sheets key on the sheet holding the voxel's centre, so the voxels one sheet needs (all within
the kernel radius of it) are one contiguous run of buckets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Reach (voxels) of the effective-splat rule for each kernel; see the module docstring.
REACH_GAUSSIAN = 3
REACH_LAYERED = 2


def bucket_sort(keys: np.ndarray, buckets: int) -> tuple[np.ndarray, np.ndarray]:
    """Counting sort: (order, offsets) with ``keys[order]`` non-decreasing, bucket b at
    ``order[offsets[b]:offsets[b + 1]]``, stable within a bucket. O(n + buckets).

    NumPy's stable sort of 16-bit integers is a radix sort (linear time); the offsets are the
    prefix sum of the bucket counts.
    """
    keys = np.asarray(keys)
    if buckets > 1 << 16:
        raise ValueError(f"at most 65536 buckets, got {buckets}")
    if keys.size and (int(keys.min()) < 0 or int(keys.max()) >= buckets):
        raise ValueError("bucket keys must lie in [0, buckets)")
    k16 = keys.astype(np.uint16)
    order = np.argsort(k16, kind="stable")
    offsets = np.zeros(buckets + 1, dtype=np.int64)
    np.cumsum(np.bincount(k16, minlength=buckets), out=offsets[1:])
    return order, offsets


def _running(data: np.ndarray, reach: int, op) -> np.ndarray:
    """op (np.minimum or np.maximum) over the cube of half width ``reach`` (clipped at the borders)."""
    out = data.copy()
    for axis in range(3):
        src = out.copy()
        n = src.shape[axis]
        for s in range(1, min(reach, n - 1) + 1):
            lo = [slice(None)] * 3
            hi = [slice(None)] * 3
            lo[axis], hi[axis] = slice(0, n - s), slice(s, n)
            op(out[tuple(lo)], src[tuple(hi)], out=out[tuple(lo)])
            op(out[tuple(hi)], src[tuple(lo)], out=out[tuple(hi)])
    return out


def neighbourhood_range(data: np.ndarray, reach: int) -> tuple[np.ndarray, np.ndarray]:
    """Per voxel, (min, max) of the voxel values within ``reach`` (a cube), in the data's dtype."""
    data = np.ascontiguousarray(data)
    return _running(data, reach, np.minimum), _running(data, reach, np.maximum)


def visible_ranges(lo: np.ndarray, hi: np.ndarray, alpha: np.ndarray, domain: tuple[float, float]) -> np.ndarray:
    """True where the table's opacity is non-zero somewhere in [lo, hi] (data values).

    ``alpha`` holds the table's opacity at ``domain[0] + i (domain[1] - domain[0]) / (n - 1)``;
    a linearly filtered, edge-clamped lookup of a value in [lo, hi] reads entries
    ``floor(u(lo)) .. ceil(u(hi))``, so those decide (a prefix sum makes each range O(1)).
    """
    alpha = np.asarray(alpha).reshape(-1)
    n = alpha.size
    d0, d1 = float(domain[0]), float(domain[1])
    scale = (n - 1) / (d1 - d0)
    u0 = np.clip(np.floor((lo.astype(np.float64) - d0) * scale), 0, n - 1).astype(np.int64)
    u1 = np.clip(np.ceil((hi.astype(np.float64) - d0) * scale), 0, n - 1).astype(np.int64)
    prefix = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(alpha > 0, out=prefix[1:])
    return prefix[u1 + 1] - prefix[u0] > 0


def effective_indices(lo: np.ndarray, hi: np.ndarray, alpha: np.ndarray, domain: tuple[float, float],
                      chunk: int = 1 << 22) -> np.ndarray:
    """Flat (C-order) indices of the voxels the rule keeps, ascending, int64."""
    lo, hi = lo.reshape(-1), hi.reshape(-1)
    parts = [np.flatnonzero(visible_ranges(lo[i:i + chunk], hi[i:i + chunk], alpha, domain)) + i
             for i in range(0, lo.size, chunk)]
    return np.concatenate(parts) if parts else np.zeros(0, np.int64)


def voxel_coordinates(indices: np.ndarray, dims: tuple[int, int, int]) -> np.ndarray:
    """(n, 3) int64 (x, y, z) of flat C-order indices of a (Z, Y, X) array with dims (X, Y, Z)."""
    nx, ny, _ = dims
    idx = np.asarray(indices, dtype=np.int64)
    return np.stack([idx % nx, (idx // nx) % ny, idx // (nx * ny)], axis=1)


@dataclass(frozen=True)
class Buckets:
    """Voxels (x, y, z) in bucket order and the bucket offsets (``offsets[b]:offsets[b+1]``)."""

    coords: np.ndarray      # (n, 3) uint16
    offsets: np.ndarray     # (buckets + 1,) int64

    def range(self, lo: int, hi: int) -> tuple[int, int]:
        """(first, count) of the records of buckets lo..hi inclusive (clamped; empty if lo > hi)."""
        nb = self.offsets.size - 1
        lo, hi = max(lo, 0), min(hi, nb - 1)
        if lo > hi:
            return 0, 0
        first = int(self.offsets[lo])
        return first, int(self.offsets[hi + 1]) - first


def axis_buckets(coords: np.ndarray, dims: tuple[int, int, int], axis: int) -> Buckets:
    """One bucket per slice along ``axis`` (0 = x, 1 = y, 2 = z)."""
    order, offsets = bucket_sort(coords[:, axis], int(dims[axis]))
    return Buckets(coords[order].astype(np.uint16), offsets)


@dataclass(frozen=True)
class SheetStack:
    """Planes ``n . x = c0 + (k + 1/2) spacing`` (index space x, unit n), k = 0 .. count - 1."""

    normal: tuple[float, float, float]
    c0: float
    spacing: float
    count: int

    def centre(self, k: int) -> float:
        return self.c0 + (k + 0.5) * self.spacing


def view_stack(normal: np.ndarray, dims: tuple[int, int, int], spacing: float) -> SheetStack:
    """View-aligned sheets (index-space unit normal) covering the voxel box, ``spacing`` apart."""
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    corners = np.array([[x, y, z] for x in (0, dims[0] - 1) for y in (0, dims[1] - 1) for z in (0, dims[2] - 1)],
                       dtype=np.float64)
    depth = corners @ n
    c0, c1 = float(depth.min()), float(depth.max())
    count = max(1, int(math.ceil((c1 - c0) / spacing - 1e-9)))
    # Round the key so equal views give equal cache keys however the float noise falls.
    return SheetStack(tuple(round(float(c), 12) for c in n), round(c0, 9), float(spacing), count)


def view_buckets(coords: np.ndarray, stack: SheetStack) -> Buckets:
    """One bucket per sheet: the sheet whose slab holds the voxel's centre."""
    depth = coords.astype(np.float64) @ np.asarray(stack.normal)
    key = np.clip(np.floor((depth - stack.c0) / stack.spacing), 0, stack.count - 1).astype(np.int64)
    order, offsets = bucket_sort(key, stack.count)
    return Buckets(coords[order].astype(np.uint16), offsets)


def view_bucket_span(stack_spacing: float, radius: float) -> int:
    """Buckets on each side of sheet k whose voxels may reach it: voxels within ``radius`` of the
    sheet plane lie in buckets k - m .. k + m."""
    return int(math.ceil(radius / stack_spacing)) + 1
