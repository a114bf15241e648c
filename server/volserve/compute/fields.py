"""Derived volume fields computed with OpenCL: histogram, min-max bricks, gradient field, empty-space map.

Every function takes and returns numpy arrays; device buffers live only for
the call. Volumes are (Z, Y, X) C-order arrays of u1, u2, i2 or f4, uploaded
as they are (kernels are specialised per voxel type) rather than converted
to float32 first, which would quadruple the transfer of 8-bit data.

Large volumes are processed in z-slabs of at most :data:`SLAB_BYTES` per
buffer, so no single allocation exceeds what every OpenCL device must allow.
The index arithmetic of the histogram and the empty-space map runs in double
where the device has fp64 (:func:`index_real`), so the numpy oracles can
reproduce it bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pyopencl as cl

from .context import ComputeContext, cl_context

#: Largest buffer one launch uploads or downloads. 256 MiB because OpenCL guarantees any device allows
#: max(128 MiB, global memory / 4) per allocation and real GPUs allow far more; the device's own
#: limit is applied too. Tests lower it to exercise the slab loops.
SLAB_BYTES = 256 * 2**20

#: Voxel dtype → OpenCL C type for the VALUE_T build define.
VALUE_TYPES = {np.dtype("u1"): "uchar", np.dtype("u2"): "ushort", np.dtype("i2"): "short", np.dtype("f4"): "float"}

_HIST_WORK_GROUP = 256
_MF = cl.mem_flags


def index_real(ctx: ComputeContext | None = None) -> type[np.floating]:
    """The float type of the histogram's and the empty-space map's index arithmetic on this device."""
    return np.float64 if (ctx or cl_context()).has_fp64 else np.float32


def histogram(data: np.ndarray, bins: int = 256, value_range: tuple[float, float] | None = None) -> np.ndarray:
    """Voxel counts per bin, int64 of shape (bins,).

    Voxel v in ``[lo, hi]`` goes to bin ``floor((v − lo)·bins/(hi − lo))``, the top
    value ``hi`` into the last bin; values outside ``[lo, hi]`` are not counted
    (as in ``np.histogram``). ``value_range`` defaults to the data's (min, max).
    A degenerate range (lo == hi) puts every voxel equal to lo in bin 0.

    Raises:
        ValueError: unsupported dtype, bins < 1, hi < lo, or more bins than
            the device's local memory holds.
    """
    data = _voxels(data, ndim=None)
    if bins < 1:
        raise ValueError(f"bins must be >= 1, got {bins}")
    if value_range is None:
        value_range = (float(data.min()), float(data.max())) if data.size else (0.0, 1.0)
    lo, hi = float(value_range[0]), float(value_range[1])
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ValueError(f"value_range must be finite with lo <= hi, got {value_range}")
    counts = np.zeros(bins, dtype=np.int64)
    if data.size == 0:
        return counts

    ctx = cl_context()
    if bins * 4 > ctx.device.local_mem_size:
        raise ValueError(f"{bins} bins do not fit the device's {ctx.device.local_mem_size} bytes of local memory")
    real = index_real(ctx)
    kernel = cl.Kernel(ctx.program("histogram", _real_defines(real, VALUE_T=VALUE_TYPES[data.dtype])), "histogram")
    wg = min(_HIST_WORK_GROUP, _max_work_group(ctx, kernel))
    flat = data.reshape(-1)
    chunk = max(1, _slab_bytes(ctx) // flat.itemsize)
    # A few work-groups per compute unit fill the device; more only grow the partials merged on the host.
    groups = max(1, min(math.ceil(min(flat.size, chunk) / wg), ctx.device.max_compute_units * 8))
    partials = np.empty((groups, bins), dtype=np.uint32)
    partials_buf = cl.Buffer(ctx.context, _MF.WRITE_ONLY, partials.nbytes)
    scale = bins / (hi - lo) if hi > lo else 0.0
    step = (hi - lo) / bins
    for start in range(0, flat.size, chunk):
        piece = flat[start:start + chunk]
        buf = cl.Buffer(ctx.context, _MF.READ_ONLY | _MF.COPY_HOST_PTR, hostbuf=piece)
        kernel(ctx.queue, (groups * wg,), (wg,), buf, np.uint64(piece.size), real(lo), real(hi), real(scale),
               real(step), np.uint32(bins), partials_buf, cl.LocalMemory(bins * 4))
        cl.enqueue_copy(ctx.queue, partials, partials_buf)
        # Each chunk holds < 2**32 voxels, so uint32 partials cannot overflow; the total is summed in int64.
        counts += partials.sum(axis=0, dtype=np.int64)
    return counts


def minmax_bricks(data: np.ndarray, brick: int = 8) -> np.ndarray:
    """Per-brick (min, max), float32 of shape (ceil(Z/B), ceil(Y/B), ceil(X/B), 2).

    Brick b covers voxels ``[b·B, (b+1)·B]`` per axis *inclusive* (clamped to the
    volume): a sample at continuous voxel coordinate p (voxel centres at
    integers) lies in brick ``floor(p/B)`` and trilinear interpolation there
    reads voxels ``floor(p)`` and ``floor(p) + 1``, the second one possibly
    the first voxel of the next brick.
    """
    data = _voxels(data)
    if brick < 1:
        raise ValueError(f"brick must be >= 1, got {brick}")
    nz, ny, nx = data.shape
    nbz, nby, nbx = (math.ceil(n / brick) for n in data.shape)
    out = np.empty((nbz, nby, nbx, 2), dtype=np.float32)
    ctx = cl_context()
    kernel = cl.Kernel(ctx.program("minmax_bricks", {"VALUE_T": VALUE_TYPES[data.dtype]}), "minmax_bricks")
    plane_bytes = ny * nx * data.itemsize
    rows = max(1, (_slab_bytes(ctx) // plane_bytes - 1) // brick)  # brick rows per slab, apron plane included
    for bz0 in range(0, nbz, rows):
        bz1 = min(nbz, bz0 + rows)
        z_in0, z_in1 = bz0 * brick, min(bz1 * brick, nz - 1)
        slab = data[z_in0:z_in1 + 1]
        buf = cl.Buffer(ctx.context, _MF.READ_ONLY | _MF.COPY_HOST_PTR, hostbuf=slab)
        part = out[bz0:bz1]
        out_buf = cl.Buffer(ctx.context, _MF.WRITE_ONLY, part.nbytes)
        _launch(ctx, kernel, (nbx, nby, bz1 - bz0), (4, 4, 4), buf,
                np.uint32(nx), np.uint32(ny), np.uint32(nz), np.uint32(z_in0), np.uint32(brick),
                np.uint32(nbx), np.uint32(nby), np.uint32(bz1 - bz0), np.uint32(bz0), out_buf)
        cl.enqueue_copy(ctx.queue, part, out_buf)
    return out


def gradient_field(data: np.ndarray, spacing: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> np.ndarray:
    """Gradient by central differences (thesis Eq. 2.30), float32 of shape (Z, Y, X, 3).

    Components are (∂/∂x, ∂/∂y, ∂/∂z) in data value units per physical length:
    ``(v[i+1] − v[i−1]) / (2·s)`` inside, one-sided ``(v[1] − v[0]) / s`` (and
    likewise at the high end) on the borders. ``spacing`` is (sx, sy, sz) as in
    :class:`volserve.volume.Volume`.
    """
    data = _voxels(data)
    sp = tuple(float(s) for s in spacing)
    if len(sp) != 3 or not all(math.isfinite(s) and s > 0 for s in sp):
        raise ValueError(f"spacing must be three positive finite numbers, got {spacing}")
    nz, ny, nx = data.shape
    out = np.empty((nz, ny, nx, 3), dtype=np.float32)
    ctx = cl_context()
    kernel = cl.Kernel(ctx.program("gradient", {"VALUE_T": VALUE_TYPES[data.dtype]}), "gradient")
    planes = max(1, _slab_bytes(ctx) // (ny * nx * 12))  # output planes per slab: the output is the bigger buffer
    inv = [np.float32(1.0 / s) for s in sp]
    for z_out0 in range(0, nz, planes):
        z_out1 = min(nz, z_out0 + planes)
        z_in0, z_in1 = max(0, z_out0 - 1), min(nz, z_out1 + 1)  # one plane of halo on each side
        buf = cl.Buffer(ctx.context, _MF.READ_ONLY | _MF.COPY_HOST_PTR, hostbuf=data[z_in0:z_in1])
        part = out[z_out0:z_out1]
        out_buf = cl.Buffer(ctx.context, _MF.WRITE_ONLY, part.nbytes)
        _launch(ctx, kernel, (nx, ny, z_out1 - z_out0), (16, 8, 1), buf,
                np.uint32(nx), np.uint32(ny), np.uint32(nz), np.uint32(z_in0), np.uint32(z_out0),
                np.uint32(z_out1 - z_out0), *inv, out_buf)
        cl.enqueue_copy(ctx.queue, part, out_buf)
    return out


def empty_space_map(bricks: np.ndarray, lut_alpha: np.ndarray, domain: tuple[float, float]) -> np.ndarray:
    """1 where a brick may be skipped (TF opacity zero over its whole [min, max]), else 0; uint8 (bz, by, bx).

    ``lut_alpha`` is the opacity column of ``TransferFunction.lut(n)`` over
    ``domain``: entry i ↔ value ``lo + i·(hi − lo)/(n − 1)``. A brick's range maps
    to entries ``floor(u(min)) .. ceil(u(max))``, ``u(v) = (v − lo)(n − 1)/(hi − lo)``,
    clamped to [0, n − 1]: conservative for a linearly filtered, edge-clamped
    LUT. A prefix sum of (alpha > 0) makes each brick O(1).
    """
    bricks = np.ascontiguousarray(bricks, dtype=np.float32)
    if bricks.ndim < 1 or bricks.shape[-1] != 2:
        raise ValueError(f"bricks must have a last axis of (min, max), got shape {bricks.shape}")
    alpha = np.asarray(lut_alpha).reshape(-1)
    if alpha.size < 2:
        raise ValueError("lut_alpha needs at least 2 entries")
    lo, hi = float(domain[0]), float(domain[1])
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"domain must be finite with lo < hi, got {domain}")
    count = bricks.size // 2
    out = np.zeros(bricks.shape[:-1], dtype=np.uint8)
    if count == 0:
        return out
    prefix = np.zeros(alpha.size + 1, dtype=np.uint32)
    np.cumsum(alpha > 0, out=prefix[1:])
    ctx = cl_context()
    real = index_real(ctx)
    kernel = cl.Kernel(ctx.program("empty_space", _real_defines(real)), "empty_space")
    bricks_buf = cl.Buffer(ctx.context, _MF.READ_ONLY | _MF.COPY_HOST_PTR, hostbuf=bricks)
    prefix_buf = cl.Buffer(ctx.context, _MF.READ_ONLY | _MF.COPY_HOST_PTR, hostbuf=prefix)
    out_buf = cl.Buffer(ctx.context, _MF.WRITE_ONLY, out.nbytes)
    _launch(ctx, kernel, (count,), (64,), bricks_buf, np.uint32(count), real(lo),
            real((alpha.size - 1) / (hi - lo)), np.uint32(alpha.size), prefix_buf, out_buf)
    cl.enqueue_copy(ctx.queue, out, out_buf)
    return out


# -- launching ------------------------------------------------------------------------------------------------

def _voxels(data: np.ndarray, ndim: int | None = 3) -> np.ndarray:
    data = np.asarray(data)
    if ndim is not None and data.ndim != ndim:
        raise ValueError(f"expected a (Z, Y, X) volume, got shape {data.shape}")
    if data.dtype.newbyteorder("=") not in VALUE_TYPES:
        raise ValueError(f"unsupported voxel dtype {data.dtype}; use u1, u2, i2 or f4")
    # Native byte order and C order: the kernels index the raw buffer.
    return np.ascontiguousarray(data, dtype=data.dtype.newbyteorder("="))


def _real_defines(real: type[np.floating], **defines: str) -> dict[str, str]:
    if real is np.float64:
        return {**defines, "REAL": "double", "USE_FP64": "1"}
    return {**defines, "REAL": "float"}


def _slab_bytes(ctx: ComputeContext) -> int:
    return max(1, min(SLAB_BYTES, int(ctx.device.max_mem_alloc_size)))


def _max_work_group(ctx: ComputeContext, kernel: cl.Kernel) -> int:
    return int(kernel.get_work_group_info(cl.kernel_work_group_info.WORK_GROUP_SIZE, ctx.device))


def _launch(ctx: ComputeContext, kernel: cl.Kernel, shape: tuple[int, ...], local: tuple[int, ...],
            *args: object) -> None:
    """Run ``kernel`` over at least ``shape`` work-items in ``local``-sized groups (kernels guard the excess).

    Rounding the grid up (instead of letting the runtime pick a divisor of a
    prime-sized grid, i.e. groups of one) keeps GPU occupancy sane for any volume size.
    """
    if math.prod(local) > _max_work_group(ctx, kernel):
        local = (1,) * len(shape)
    grid = tuple(math.ceil(n / l) * l for n, l in zip(shape, local))
    kernel(ctx.queue, grid, local, *args)
