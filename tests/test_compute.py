"""OpenCL volume-space kernels against their numpy oracles, plus closed forms where one exists."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

try:
    import volserve  # noqa: F401
except ImportError:  # not installed: run from the checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "server"))

import pyopencl as cl

from volserve.compute import context as cl_ctx
from volserve.compute import fields, oracles
from volserve.compute import (ComputeError, cl_context, empty_space_map, gradient_field, histogram, index_real,
                              minmax_bricks)
from volserve.tf import TransferFunction, as_points


@pytest.fixture(scope="module")
def ctx():
    try:
        return cl_context()
    except ComputeError as e:
        pytest.skip(f"no OpenCL device: {e}")


@pytest.fixture
def small_slabs(monkeypatch):
    """Force the z-slab loops to run many slabs (a few planes each)."""
    monkeypatch.setattr(fields, "SLAB_BYTES", 1500)


DTYPES = ["u1", "u2", "i2", "f4"]
# Non-multiples of the brick size, an exact multiple, a thin one and the smallest legal volume.
SHAPES = [(17, 9, 23), (16, 8, 24), (33, 5, 7), (2, 2, 2)]


def random_volume(dtype: str, shape, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if dtype == "u1":
        return rng.integers(0, 256, shape).astype(np.uint8)
    if dtype == "u2":  # 16-bit data using a narrow part of its range
        return rng.integers(1000, 5000, shape).astype(np.uint16)
    if dtype == "i2":  # CT in Hounsfield units
        return rng.integers(-1024, 3072, shape).astype(np.int16)
    v = rng.normal(50.0, 400.0, shape).astype(np.float32)
    v.flat[:: 7] = np.float32(12.5)  # repeated exact values: ties at bin edges must agree too
    return v


# -- context -----------------------------------------------------------------------------------------------------

def test_context_is_created_once_and_programs_are_cached(ctx):
    assert cl_context() is ctx
    prog = ctx.program("minmax_bricks", {"VALUE_T": "uchar"})
    assert ctx.program("minmax_bricks", {"VALUE_T": "uchar"}) is prog
    assert ctx.program("minmax_bricks", {"VALUE_T": "float"}) is not prog
    info = ctx.device_info()
    assert info["fp64"] == ctx.has_fp64 and info["compute_units"] >= 1 and info["name"]
    with pytest.raises(ComputeError):
        ctx.program("no_such_kernel")


def test_device_choice_from_the_environment(ctx):
    first = cl.get_platforms()[0].get_devices()[0]
    assert cl_ctx._pick_device("0:0") == first
    assert cl_ctx._pick_device("0") == first
    assert cl_ctx._pick_device(first.name.strip()[:6].upper()) is not None
    with pytest.raises(ComputeError, match="matches no device"):
        cl_ctx._pick_device("no-such-device-anywhere")


def test_every_kernel_file_says_what_it_computes():
    for path in cl_ctx.KERNEL_DIR.glob("*.cl"):
        first = path.read_text().splitlines()[0]
        assert first.startswith("// ") and len(first) > 30, path.name


# -- histogram ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("dtype", DTYPES)
def test_histogram_matches_oracle(ctx, dtype, shape):
    data = random_volume(dtype, shape)
    real = index_real(ctx)
    counts = histogram(data)
    assert counts.dtype == np.int64 and counts.sum() == data.size
    np.testing.assert_array_equal(counts, oracles.histogram(data, real=real))
    lo, hi = np.quantile(data.astype(np.float64), [0.2, 0.7])  # a narrower range drops the values outside it
    narrow = histogram(data, bins=100, value_range=(lo, hi))
    np.testing.assert_array_equal(narrow, oracles.histogram(data, 100, (lo, hi), real=real))
    assert narrow.sum() == np.count_nonzero((data >= lo) & (data <= hi))


def test_histogram_of_8_bit_data_has_one_bin_per_value(ctx):
    data = random_volume("u1", (31, 17, 9))
    data.flat[0], data.flat[1] = 0, 255  # the range is exactly [0, 255]; 255 goes to the last bin
    np.testing.assert_array_equal(histogram(data, 256), np.bincount(data.ravel(), minlength=256))


def test_histogram_of_constant_volume_is_one_spike(ctx):
    counts = histogram(np.full((4, 5, 6), 7, np.uint16), bins=16)
    assert counts[0] == 120 and counts[1:].sum() == 0


def test_histogram_in_slabs(ctx, small_slabs):
    data = random_volume("f4", (17, 9, 23), seed=3)
    np.testing.assert_array_equal(histogram(data, 64), oracles.histogram(data, 64, real=index_real(ctx)))


# -- min-max bricks ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("dtype", DTYPES)
def test_minmax_bricks_match_oracle(ctx, dtype, shape):
    data = random_volume(dtype, shape)
    for brick in (8, 5):
        bricks = minmax_bricks(data, brick)
        assert bricks.shape == tuple(-(-n // brick) for n in shape) + (2,) and bricks.dtype == np.float32
        np.testing.assert_array_equal(bricks, oracles.minmax_bricks(data, brick))


def test_minmax_bricks_include_the_high_side_apron(ctx):
    data = np.zeros((9, 16, 16), np.uint8)
    data[8, 0, 8] = 200  # first voxel of brick (1, 0, 1) along z and x: also read by brick (0, 0, 0)
    bricks = minmax_bricks(data, 8)
    assert bricks[0, 0, 0, 1] == 200 and bricks[1, 0, 1, 1] == 200 and bricks[0, 0, 1, 1] == 200
    assert bricks[0, 1, 0, 1] == 0 and bricks[1, 1, 1, 1] == 0


def test_minmax_bricks_in_slabs(ctx, small_slabs):
    data = random_volume("i2", (33, 9, 10), seed=4)
    np.testing.assert_array_equal(minmax_bricks(data, 4), oracles.minmax_bricks(data, 4))


# -- gradient field ----------------------------------------------------------------------------------------------

def assert_gradient_close(got: np.ndarray, want: np.ndarray) -> None:
    assert got.shape == want.shape and got.dtype == np.float32
    # 1e-5 relative, with an absolute floor at 1e-6 of the largest component for differences that cancel to ~0.
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6 * np.abs(want).max())


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("dtype", DTYPES)
def test_gradient_matches_oracle(ctx, dtype, shape):
    data = random_volume(dtype, shape)
    spacing = (0.7, 1.3, 2.5)  # anisotropic: each axis divides by its own spacing
    assert_gradient_close(gradient_field(data, spacing), oracles.gradient_field(data, spacing))


def test_gradient_of_a_linear_field_is_exact_everywhere(ctx):
    z, y, x = np.mgrid[0:6, 0:7, 0:8].astype(np.float32)
    spacing = (0.5, 2.0, 4.0)
    # v = 3·x_phys + 2·y_phys − z_phys with x_phys = x·sx: central and one-sided differences are both exact.
    data = (3 * x * spacing[0] + 2 * y * spacing[1] - z * spacing[2]).astype(np.float32)
    grad = gradient_field(data, spacing)
    np.testing.assert_allclose(grad, np.broadcast_to([3.0, 2.0, -1.0], grad.shape), rtol=1e-6)


def test_gradient_in_slabs(ctx, small_slabs):
    data = random_volume("u2", (13, 6, 5), seed=5)
    assert_gradient_close(gradient_field(data, (1.0, 1.0, 0.5)), oracles.gradient_field(data, (1.0, 1.0, 0.5)))


# -- empty-space map ---------------------------------------------------------------------------------------------

def random_alpha(n: int, seed: int) -> np.ndarray:
    """Opacities with long zero runs, so that some bricks are empty and some are not."""
    rng = np.random.default_rng(seed)
    on = np.repeat(rng.random(n // 16 + 1) < 0.4, 16)[:n]
    return (rng.random(n) * on).astype(np.float32)


@pytest.mark.parametrize("dtype", DTYPES)
def test_empty_space_map_matches_oracle(ctx, dtype):
    data = random_volume(dtype, (40, 24, 17))
    bricks = minmax_bricks(data, 4)
    lo, hi = float(data.min()), float(data.max())
    real = index_real(ctx)
    for seed, domain in enumerate([(lo, hi), (lo + 0.3 * (hi - lo), hi - 0.3 * (hi - lo)), (hi, hi + 10.0)]):
        alpha = random_alpha(256, seed)
        got = empty_space_map(bricks, alpha, domain)
        assert got.shape == bricks.shape[:-1] and got.dtype == np.uint8
        np.testing.assert_array_equal(got, oracles.empty_space_map(bricks, alpha, domain, real=real))
    # Uniform bricks of hand-picked values: each value's own LUT entry decides.
    alpha = np.zeros(11, np.float32)
    alpha[[0, 7]] = 0.5
    values = np.array([0.0, 10.0, 25.0, 45.0, 55.0, 70.0, 75.0, 100.0, -50.0, 500.0], np.float32)
    hand = np.stack([values, values], axis=-1)  # domain [0, 100]: entry i <-> value 10·i
    np.testing.assert_array_equal(empty_space_map(hand, alpha, (0.0, 100.0)), [0, 1, 1, 1, 1, 0, 0, 1, 0, 1])


def test_empty_space_map_of_a_zero_band(ctx):
    # Values ramp with z; the TF is transparent on [60, 200]: bricks whose values lie in the band are empty.
    nz = 64
    data = np.broadcast_to((np.arange(nz, dtype=np.float32) * (255.0 / (nz - 1)))[:, None, None],
                           (nz, 16, 16)).copy()
    tf = TransferFunction(points=as_points([(0, (1, 1, 1, 0.5)), (60, (1, 1, 1, 0)), (200, (1, 1, 1, 0)),
                                            (255, (1, 1, 1, 0.5))]), domain=(0.0, 255.0))
    bricks = minmax_bricks(data, 8)
    empty = empty_space_map(bricks, tf.lut(256)[:, 3], tf.domain)
    # Brick b spans z in [8b, 8b + 8], i.e. values [32.4·b, 32.4·(b + 1)]: bricks 2..5 fall inside [60, 200].
    np.testing.assert_array_equal(empty[:, 0, 0], [0, 0, 1, 1, 1, 1, 0, 0])
    assert np.all(empty == empty[:, :1, :1])
    for b in range(8):
        vmin, vmax = bricks[b, 0, 0]
        alpha = tf.evaluate(np.linspace(vmin, vmax, 1001))[:, 3]
        # Skipping is safe: the exact TF is zero over an empty brick's whole range; a kept brick shows something.
        assert (alpha.max() == 0) == bool(empty[b, 0, 0])


# -- a larger volume ---------------------------------------------------------------------------------------------

def test_all_kernels_on_128_cubed(ctx):
    data = random_volume("u2", (128, 128, 128), seed=9)
    real = index_real(ctx)
    np.testing.assert_array_equal(histogram(data), oracles.histogram(data, real=real))
    bricks = minmax_bricks(data, 8)
    np.testing.assert_array_equal(bricks, oracles.minmax_bricks(data, 8))
    spacing = (1.0, 1.0, 2.0)
    assert_gradient_close(gradient_field(data, spacing), oracles.gradient_field(data, spacing))
    # Random voxels make every brick span nearly the whole range: use a smooth field (distance to a point).
    z, y, x = np.mgrid[0:128, 0:128, 0:128].astype(np.float32)
    smooth = np.sqrt((x - 40) ** 2 + (y - 70) ** 2 + (z - 20) ** 2) + random_volume("f4", x.shape, 10) * 1e-4
    sbricks = minmax_bricks(smooth, 8)
    domain = (float(smooth.min()), float(smooth.max()))
    alpha = random_alpha(256, 11)
    empty = empty_space_map(sbricks, alpha, domain)
    np.testing.assert_array_equal(empty, oracles.empty_space_map(sbricks, alpha, domain, real=real))
    assert 0 < empty.sum() < empty.size


def test_single_precision_index_path_matches_its_oracle(ctx, monkeypatch):
    # Devices without fp64 build the histogram and empty-space kernels with REAL=float; the oracles follow suit.
    monkeypatch.setattr(fields, "index_real", lambda ctx=None: np.float32)
    data = random_volume("f4", (17, 9, 23), seed=12)
    np.testing.assert_array_equal(histogram(data, 200), oracles.histogram(data, 200, real=np.float32))
    bricks = minmax_bricks(data, 4)
    alpha = random_alpha(256, 13)
    domain = (float(data.min()) + 100.0, float(data.max()) - 100.0)
    np.testing.assert_array_equal(empty_space_map(bricks, alpha, domain),
                                  oracles.empty_space_map(bricks, alpha, domain, real=np.float32))


def test_histogram_matches_numpy_on_bin_edges(ctx):
    """Integer data whose values fall exactly on bin edges (0 in [-499, 499] at 256 bins):
    the bins are numpy.histogram's, which volume.info promises."""
    rng = np.random.default_rng(1)
    data = (rng.random((20, 30, 40)) * 1000 - 500).astype(np.int16)
    lo, hi = float(data.min()), float(data.max())
    for bins in (256, 64, 998):
        ref, _ = np.histogram(data, bins=bins, range=(lo, hi))
        np.testing.assert_array_equal(histogram(data, bins, (lo, hi)), ref)
