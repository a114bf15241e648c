"""The extinction volume: mean τ and mean τ·RGB per light-cache cell, from the volume and the TF table.

τ is in optical depth per reference step D0 (the TF table's unit), so a path of world length ℓ
through a cell of mean τ has optical depth τ·ℓ/D0. Each cell is the box average of τ(v(x)) —
the TF applied to the trilinear field, then averaged (averaging the voxels first and
classifying the mean would lose thin opaque features) — estimated from ``s³`` sub-cell
midpoints with at most one voxel between them (:func:`subsamples`). OpenCL is the product
path; :func:`extinction_oracle` is the numpy twin the tests compare it with.
"""

from __future__ import annotations

import math

import numpy as np
import pyopencl as cl

from ..compute.context import cl_context
from ..compute.fields import SLAB_BYTES, VALUE_TYPES, _launch, _voxels
from ..render.transfer import SampledTf

_MF = cl.mem_flags


def subsamples(dims: tuple[int, int, int], cells: tuple[int, int, int]) -> tuple[int, int, int]:
    """Sub-cell samples per axis: enough that neighbours are at most one voxel apart."""
    return tuple(max(1, math.ceil((n - 1) / c)) for n, c in zip(dims, cells))  # type: ignore[return-value]


def extinction_volume(data: np.ndarray, table: SampledTf, cells: tuple[int, int, int],
                      with_rgb: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """(τ (cz, cy, cx) float32, τ·rgb (cz, cy, cx, 3) float32 or None) for a (Z, Y, X) volume.

    ``cells`` is (cx, cy, cz). Big volumes go through in z-slabs of whole cell planes.
    """
    data = _voxels(data)
    nz, ny, nx = data.shape
    cx, cy, cz = cells
    sx, sy, sz = subsamples((nx, ny, nz), cells)
    cs = ((nx - 1) / cx, (ny - 1) / cy, (nz - 1) / cz)
    ctx = cl_context()
    kernel = cl.Kernel(ctx.program("extinction", {"VALUE_T": VALUE_TYPES[data.dtype]}), "extinction")
    entries = np.ascontiguousarray(table.rgba, dtype=np.float32)
    lo, hi = table.domain
    table_buf = cl.Buffer(ctx.context, _MF.READ_ONLY | _MF.COPY_HOST_PTR, hostbuf=entries)
    tau = np.empty((cz, cy, cx), np.float32)
    rgb = np.empty((cz, cy, cx, 3), np.float32) if with_rgb else None
    plane_bytes = nx * ny * data.itemsize
    limit = max(1, min(SLAB_BYTES, int(ctx.device.max_mem_alloc_size)))
    rows = max(1, int((limit // plane_bytes - 2) / max(cs[2], 1e-9)))   # cell planes per slab
    for c0 in range(0, cz, rows):
        c1 = min(cz, c0 + rows)
        z_in0 = int(min(max(0, math.floor(c0 * cs[2])), nz - 2))
        z_in1 = int(min(nz, math.floor(c1 * cs[2]) + 2))
        slab = np.ascontiguousarray(data[z_in0:z_in1])
        buf = cl.Buffer(ctx.context, _MF.READ_ONLY | _MF.COPY_HOST_PTR, hostbuf=slab)
        t_part = tau[c0:c1]
        t_buf = cl.Buffer(ctx.context, _MF.WRITE_ONLY, t_part.nbytes)
        r_buf = cl.Buffer(ctx.context, _MF.WRITE_ONLY, rgb[c0:c1].nbytes if with_rgb else 4)
        _launch(ctx, kernel, (cx, cy, c1 - c0), (8, 8, 1), buf, np.uint32(nx), np.uint32(ny), np.uint32(nz),
                np.uint32(z_in0), table_buf, np.uint32(len(entries)), np.float32(lo),
                np.float32((len(entries) - 1) / (hi - lo)), np.uint32(cx), np.uint32(cy), np.uint32(c0),
                np.uint32(c1 - c0), *(np.float32(c) for c in cs), np.uint32(sx), np.uint32(sy), np.uint32(sz),
                t_buf, r_buf, np.uint32(1 if with_rgb else 0))
        cl.enqueue_copy(ctx.queue, t_part, t_buf)
        if with_rgb:
            part = np.empty_like(rgb[c0:c1])
            cl.enqueue_copy(ctx.queue, part, r_buf)
            rgb[c0:c1] = part
    return tau, rgb


def trilinear(data: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """Trilinear interpolation at voxel coordinates xi[..., (x, y, z)], clamped to the grid (float64)."""
    nz, ny, nx = data.shape
    n = np.array([nx, ny, nz], dtype=np.float64)
    xi = np.clip(xi, 0.0, n - 1.0)
    i0 = np.minimum(np.floor(xi), n - 2).astype(np.intp)
    f = xi - i0
    x0, y0, z0 = i0[..., 0], i0[..., 1], i0[..., 2]
    fx, fy, fz = f[..., 0], f[..., 1], f[..., 2]
    d = data
    c00 = d[z0, y0, x0] * (1 - fx) + d[z0, y0, x0 + 1] * fx
    c10 = d[z0, y0 + 1, x0] * (1 - fx) + d[z0, y0 + 1, x0 + 1] * fx
    c01 = d[z0 + 1, y0, x0] * (1 - fx) + d[z0 + 1, y0, x0 + 1] * fx
    c11 = d[z0 + 1, y0 + 1, x0] * (1 - fx) + d[z0 + 1, y0 + 1, x0 + 1] * fx
    return (c00 * (1 - fy) + c10 * fy) * (1 - fz) + (c01 * (1 - fy) + c11 * fy) * fz


def table_lookup(table: SampledTf, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(straight rgb, τ per D0) by linear interpolation in the table, clamped at its ends, as the kernel does."""
    lo, hi = table.domain
    n = table.rgba.shape[0]
    u = np.clip((values - lo) * ((n - 1) / (hi - lo)), 0.0, n - 1.0)
    i0 = np.minimum(np.floor(u).astype(np.intp), n - 2)
    f = (u - i0)[..., None]
    e = table.rgba[i0] * (1 - f) + table.rgba[i0 + 1] * f
    return e[..., :3], -np.log1p(-e[..., 3])


def extinction_oracle(data: np.ndarray, table: SampledTf, cells: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """numpy float64 twin of :func:`extinction_volume` (small grids: it holds every sub-sample)."""
    nz, ny, nx = data.shape
    cx, cy, cz = cells
    sub = subsamples((nx, ny, nz), cells)
    cs = np.array([(nx - 1) / cx, (ny - 1) / cy, (nz - 1) / cz])
    axes = [((np.arange(c)[:, None] + (np.arange(s)[None, :] + 0.5) / s) * h).ravel()
            for c, s, h in zip(cells, sub, cs)]
    z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    v = trilinear(np.asarray(data, dtype=np.float64), np.stack([x, y, z], axis=-1))
    rgb, tau = table_lookup(table, v)
    sx, sy, sz = sub

    def mean(a: np.ndarray) -> np.ndarray:
        return a.reshape(cz, sz, cy, sy, cx, sx, *a.shape[3:]).mean(axis=(1, 3, 5))
    return mean(tau), mean(tau[..., None] * rgb)
