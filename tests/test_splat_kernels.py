"""Splatting's science without GL: kernel integrals, kappa, partition of unity, footprints, buckets, effective splats."""

from __future__ import annotations

import math

import numpy as np
import pytest

from volserve.splat import buckets as bk
from volserve.splat import kernels as k


# -- kernels ---------------------------------------------------------------------------------------

def test_kappa_is_derived_from_the_cubic_kernel():
    """Thesis 5.2's 0.09375 / 0.8125 / 0.09375 follow from Eq. 5.2; here from a quadrature, not typed."""
    x = np.linspace(-1.0, 1.0, 2_000_001)
    s = k.cubic(x)
    whole = np.trapezoid(s, x)
    part = {name: np.trapezoid(np.where(m, s, 0.0), x) / whole
            for name, m in (("prev", x <= -0.5), ("cur", np.abs(x) <= 0.5), ("next", x >= 0.5))}
    kp, kc, kn = k.kappa()
    assert kp == pytest.approx(part["prev"], abs=1e-6) and kc == pytest.approx(part["cur"], abs=1e-6)
    assert kn == pytest.approx(part["next"], abs=1e-6)
    assert kp + kc + kn == pytest.approx(1.0, abs=1e-15)
    # the thesis's numbers, as a consequence
    assert (kp, kc, kn) == pytest.approx((0.09375, 0.8125, 0.09375), abs=1e-15)


def test_cubic_integral_and_antiderivative():
    x = np.linspace(-1.5, 1.5, 300_001)
    assert np.trapezoid(k.cubic(x), x) == pytest.approx(1.0, abs=1e-9)
    for a, b in ((-0.3, 0.7), (0.5, 1.0), (-2.0, -0.25)):
        xs = np.linspace(a, b, 200_001)
        assert float(k.cubic_integral(a, b)) == pytest.approx(np.trapezoid(k.cubic(xs), xs), abs=1e-9)
    assert float(k.cubic(0.0)) == 1.0 and float(k.cubic(1.0)) == 0.0 and float(k.cubic(1.3)) == 0.0


def test_gaussian_integrals_against_quadrature():
    """Eq. 5.1 truncated: 1D slab integrals (erf) and the disk/cylinder integrals the splatters use."""
    for a, b in ((-2.0, 2.0), (-0.5, 0.5), (0.5, 1.5), (1.5, 3.0), (-3.0, -1.9)):
        z = np.linspace(max(a, -2), min(b, 2), 400_001)
        assert float(k.gaussian_integral_1d(a, b)) == pytest.approx(np.trapezoid(np.exp(-2 * z * z), z), abs=1e-10)
    assert float(k.gaussian_slab_cdf(-2.0)) == 0.0 and float(k.gaussian_slab_cdf(2.0)) == pytest.approx(1.0)
    assert float(k.gaussian_slab_cdf(0.0)) == pytest.approx(0.5, abs=1e-15)
    # disk: midpoint rule on a fine grid
    n = 2000
    c = -2 + (np.arange(n) + 0.5) * 4 / n
    r = np.hypot(c[:, None], c[None, :])
    disk = float(k.gaussian(r).sum() * (4 / n) ** 2)
    assert disk == pytest.approx(k.gaussian_disk_integral(), rel=2e-4)
    # the cylinder truncation against Eq. 5.1's sphere: below 1e-3 of the integral
    assert k.gaussian_truncation_difference() < 1e-3


def test_partition_of_unity_of_shifted_kernels():
    """The cubic's integer shifts sum to exactly 1 (1D and separable 3D); the Gaussian's do not
    (ripple about +-1.4 %, 2 e^(-pi^2/2) by Poisson summation), hence normalised splatting."""
    x = np.linspace(-0.5, 0.5, 1001)
    shifts = np.arange(-3, 4)
    s1 = k.cubic(x[:, None] - shifts[None, :]).sum(axis=1)
    np.testing.assert_allclose(s1, 1.0, atol=1e-14)
    rng = np.random.default_rng(3)
    p = rng.uniform(-0.5, 0.5, size=(50, 3))
    g = np.stack(np.meshgrid(shifts, shifts, shifts, indexing="ij"), -1).reshape(-1, 3)
    s3 = np.prod(k.cubic(p[:, None, :] - g[None, :, :]), axis=2).sum(axis=1)
    np.testing.assert_allclose(s3, 1.0, atol=1e-13)
    ripple = k.gaussian_ripple()
    assert 2 * 0.0140 < ripple < 2 * 0.0148, ripple
    assert ripple / 2 == pytest.approx(2 * math.exp(-math.pi ** 2 / 2), rel=0.02)


def test_oriented_footprints_integrate_to_one_and_partition_unity():
    """FP_ab is the cubic integrated along the sheared ray: integral 1, in-plane shifts sum to 1,
    FP_00 = s(u) s(v), symmetric, and the tabulated images are the function at texel centres."""
    rng = np.random.default_rng(7)
    for a, b in ((0.0, 0.0), (0.37, -0.81), (1.0, 1.0), (-0.6, 0.2)):
        ex, ey = float(k.footprint_extent(a)), float(k.footprint_extent(b))
        n = 400
        uu = ex * (-1 + (2 * np.arange(n) + 1) / n)
        vv = ey * (-1 + (2 * np.arange(n) + 1) / n)
        fp = k.oriented_footprint(a, b, uu[None, :], vv[:, None])
        assert fp.min() >= -1e-15
        assert fp.sum() * (2 * ex / n) * (2 * ey / n) == pytest.approx(1.0, abs=2e-5)
        q = rng.uniform(-0.5, 0.5, size=(6, 2))
        i = np.arange(-4, 5)
        tot = sum(k.oriented_footprint(a, b, q[:, 0] - di, q[:, 1] - dj) for di in i for dj in i)
        np.testing.assert_allclose(tot, 1.0, atol=1e-12)
    u = np.linspace(-1.2, 1.2, 25)
    np.testing.assert_allclose(k.oriented_footprint(0.0, 0.0, u[:, None], u[None, :]),
                               k.cubic(u)[:, None] * k.cubic(u)[None, :], atol=1e-15)
    table = k.oriented_footprints()
    grid = k.shear_grid()
    assert table.shape == (k.SHEAR_STEPS ** 2, k.FOOTPRINT_SIZE, k.FOOTPRINT_SIZE)
    for ia, ib in ((3, 20), (20, 3), (0, 28), (14, 14), (27, 1)):
        a, b = grid[ia], grid[ib]
        direct = k.oriented_footprint(a, b, k.footprint_texel_centres(a)[None, :], k.footprint_texel_centres(b)[:, None])
        np.testing.assert_allclose(table[ia * k.SHEAR_STEPS + ib], direct, atol=1e-6)
    assert int(k.footprint_index(grid[5], grid[9])) == 5 * k.SHEAR_STEPS + 9
    assert int(k.footprint_index(-7.0, 3.0)) == k.SHEAR_STEPS - 1   # clamped to the grid's ends


def test_gaussian_footprint_image():
    img = k.gaussian_footprint_image(64)
    c = 2 * (-1 + (2 * np.arange(64) + 1) / 64)
    assert img[31, 31] == pytest.approx(math.exp(-2 * (c[31] ** 2 * 2)), rel=1e-6)
    assert img[0, 0] == 0.0   # outside the radius-2 disk
    np.testing.assert_array_equal(img, img.T)


# -- buckets and effective splats -----------------------------------------------------------------

def test_bucket_sort_is_a_stable_counting_sort():
    rng = np.random.default_rng(1)
    keys = rng.integers(0, 37, size=10_000)
    order, offsets = bk.bucket_sort(keys, 37)
    np.testing.assert_array_equal(order, np.argsort(keys, kind="mergesort"))
    np.testing.assert_array_equal(np.diff(offsets), np.bincount(keys, minlength=37))
    for b in (0, 5, 36):
        seg = order[offsets[b]:offsets[b + 1]]
        assert np.all(keys[seg] == b) and np.all(np.diff(seg) > 0)
    with pytest.raises(ValueError):
        bk.bucket_sort(np.array([0, 40]), 37)


def test_axis_and_view_buckets():
    dims = (5, 6, 7)
    coords = bk.voxel_coordinates(np.arange(5 * 6 * 7), dims)
    b = bk.axis_buckets(coords, dims, 1)
    for s in range(6):
        first, count = b.range(s, s)
        assert count == 5 * 7 and np.all(b.coords[first:first + count, 1] == s)
    assert b.range(2, 3) == (b.range(2, 2)[0], 2 * 35) and b.range(-5, 100) == (0, 210) and b.range(4, 3) == (0, 0)
    n = np.array([0.3, -0.5, 0.8])
    stack = bk.view_stack(n, dims, 0.7)
    vb = bk.view_buckets(coords, stack)
    depth = vb.coords.astype(float) @ np.asarray(stack.normal)
    for j in range(stack.count):
        first, count = vb.range(j, j)
        d = depth[first:first + count]
        assert np.all(d >= stack.c0 + j * stack.spacing - 1e-9) and np.all(d <= stack.c0 + (j + 1) * stack.spacing + 1e-9)
    assert sum(vb.range(j, j)[1] for j in range(stack.count)) == coords.shape[0]
    # every voxel within the Gaussian radius of sheet k lies in buckets k - m .. k + m
    m = bk.view_bucket_span(stack.spacing, 2.0)
    for kk in range(stack.count):
        near = np.abs(depth - stack.centre(kk)) < 2.0 + stack.spacing / 2
        first, count = vb.range(kk - m, kk + m)
        inside = np.zeros(len(depth), bool)
        inside[first:first + count] = True
        assert np.all(inside[near])


def test_neighbourhood_range_against_brute_force():
    rng = np.random.default_rng(4)
    data = rng.integers(0, 255, size=(9, 8, 11)).astype(np.uint8)
    lo, hi = bk.neighbourhood_range(data, 2)
    for z, y, x in ((0, 0, 0), (4, 3, 5), (8, 7, 10), (2, 7, 1)):
        box = data[max(z - 2, 0):z + 3, max(y - 2, 0):y + 3, max(x - 2, 0):x + 3]
        assert lo[z, y, x] == box.min() and hi[z, y, x] == box.max()


def test_visible_ranges_are_conservative_for_a_linearly_filtered_table():
    alpha = np.zeros(11)
    alpha[6] = 0.5   # the TF is non-zero only strictly between values 5 and 7
    dom = (0.0, 10.0)
    lo = np.array([0.0, 4.0, 5.0, 6.9, 7.0, 7.5, 0.0])
    hi = np.array([3.0, 5.0, 5.1, 8.0, 9.0, 9.0, 10.0])
    vis = bk.visible_ranges(lo, hi, alpha, dom)
    # [4, 5] is transparent exactly (entry 5 and below are 0) but the rule reads entries 4..5: still
    # transparent; [5, 5.1] reads entries 5..6: visible; [7, 9] reads 7..9: transparent.
    np.testing.assert_array_equal(vis, [False, False, True, True, False, False, True])
