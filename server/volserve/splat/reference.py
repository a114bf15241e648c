"""A float64 model of layered splatting (thesis ch. 5), to check splat_layered against its own method.

The float64 reference (render/reference.py) integrates the trilinear field: against it a
splatter's error is its method's (kernel, kappa approximation) plus its implementation's.
This model computes the method without the implementation's discretisations, so the two
can be told apart: for every pixel ray and every layer k (the voxel slices along the major
axis A, index space), the layer's footprint sums at the ray's crossing q of the plane x_A = k,

    F_k(q) = sum over voxels v of layer k of  s_v FP_ab(q - v),   W_k(q) = sum FP_ab(q - v),

with the exact oriented footprint FP_ab (kernels.oriented_footprint) at the ray's own shear
(a, b) = (d_U, d_V) / d_A (GL: one of 29^2 tabulated 64^2 images, chosen for the ray through
the voxel), then the kappa-corrected, normalised value
(kc F_k + ka (F_{k-1} + F_{k+1})) / (kc W_k + ka (W_{k-1} + W_{k+1})), classified with the TF
exactly (transfer.exact_classification), over the ray's segment in the slab
|x_A - k| <= 1/2 clipped to the box and clip planes, composited front to back
(extinction or first-order alpha) over the background. Unshaded; every voxel splatted
(removal is exact, tests/test_splat_renderers.py).
"""

from __future__ import annotations

import numpy as np

from ..render.reference import ExactTf, all_pixels, ray_intervals
from ..render.transfer import reference_step
from . import kernels


def layered_model(scene, volume, width: int, height: int, pixels: np.ndarray | None = None) -> np.ndarray:
    """Premultiplied RGBA (float64): (H, W, 4), or (N, 4) for ``pixels`` (N, 2) of (column, row)."""
    whole = pixels is None
    if whole:
        pixels = all_pixels(width, height)
    opts = scene.render
    rot = np.asarray(volume.direction, dtype=np.float64)
    o, d = scene.camera.rays(width, height, pixels)
    o, d = o @ rot, d @ rot
    t0, t1 = ray_intervals(scene, volume, o, d)
    spacing = np.asarray(volume.spacing, dtype=np.float64)
    dims = np.asarray(volume.dims)
    half_n = (dims.astype(np.float64) - 1.0) / 2.0
    _, fwd, _, _ = scene.camera.basis(width / height)
    fi = (rot.T @ np.asarray(fwd, dtype=np.float64)) / spacing
    axis = int(np.argmax(np.abs(fi)))
    ua, va = (axis + 1) % 3, (axis + 2) % 3
    x0 = o / spacing + half_n            # index-space ray: x(t) = x0 + t dx
    dx = d / spacing
    shear_a = np.clip(dx[:, ua] / dx[:, axis], -1.0, 1.0)
    shear_b = np.clip(dx[:, va] / dx[:, axis], -1.0, 1.0)
    ex_a, ex_b = 1.0 + np.abs(shear_a), 1.0 + np.abs(shear_b)
    data = np.moveaxis(volume.data.astype(np.float64), (2, 1, 0), (0, 1, 2))   # [x, y, z]
    n_layers = int(dims[axis])
    n = len(pixels)
    sums = np.zeros((n_layers + 2, n, 2))          # layers -1 .. n (the outer ones stay 0)
    for k in range(n_layers):
        t = (k - x0[:, axis]) / dx[:, axis]
        q = x0 + t[:, None] * dx
        for du in range(-2, 3):
            i = np.floor(q[:, ua]).astype(np.int64) + du
            u = q[:, ua] - i
            for dv in range(-2, 3):
                j = np.floor(q[:, va]).astype(np.int64) + dv
                v = q[:, va] - j
                ok = ((np.abs(u) < ex_a) & (np.abs(v) < ex_b) & (i >= 0) & (i < dims[ua]) & (j >= 0)
                      & (j < dims[va]))
                if not ok.any():
                    continue
                w = kernels.oriented_footprint(shear_a[ok], shear_b[ok], u[ok], v[ok])
                idx = [0, 0, 0]
                idx[axis], idx[ua], idx[va] = np.full(ok.sum(), k), i[ok], j[ok]
                vals = data[idx[0], idx[1], idx[2]]
                sums[k + 1, ok, 0] += w * vals
                sums[k + 1, ok, 1] += w
    kp, kc, kn = kernels.kappa()
    corr = kc * sums[1:-1] + kp * sums[:-2] + kn * sums[2:]
    with np.errstate(invalid="ignore", divide="ignore"):
        value = np.where(corr[..., 1] > 0, corr[..., 0] / np.where(corr[..., 1] > 0, corr[..., 1], 1.0), np.nan)
    rgb, tau = ExactTf(scene.tf, volume.value_range)(np.nan_to_num(value))
    tau = np.where(np.isnan(value), 0.0, tau)
    ks = np.arange(n_layers, dtype=np.float64)
    ta = (ks[:, None] - 0.5 - x0[None, :, axis]) / dx[None, :, axis]
    tb = (ks[:, None] + 0.5 - x0[None, :, axis]) / dx[None, :, axis]
    seg0 = np.maximum(np.minimum(ta, tb), t0[None, :])
    seg1 = np.minimum(np.maximum(ta, tb), t1[None, :])
    length = np.maximum(seg1 - seg0, 0.0)
    tau_len = tau * length / reference_step(volume)
    if opts.compositing == "alpha_first_order":
        a = np.minimum(tau_len, 1.0)
    else:
        a = -np.expm1(-tau_len)
    order = np.argsort(np.where(length > 0, seg0, np.inf), axis=0)      # front to back per ray
    a = np.take_along_axis(a, order, axis=0)
    rgb = np.take_along_axis(rgb, order[..., None], axis=0)
    trans = np.cumprod(1.0 - a, axis=0)
    before = np.concatenate([np.ones((1, n)), trans[:-1]], axis=0)
    out = np.zeros((n, 4))
    out[:, :3] = (before[..., None] * a[..., None] * rgb).sum(axis=0)
    out[:, 3] = 1.0 - trans[-1]
    bg = np.asarray(opts.background, dtype=np.float64)
    out += (1.0 - out[:, 3:4]) * np.array([*(bg[:3] * bg[3]), bg[3]])
    return out.reshape(height, width, 4) if whole else out
