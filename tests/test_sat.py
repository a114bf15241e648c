"""The extinction SAT is exact: random 1-8 cell boxes anywhere in 64³, 256³ and 512³ grids, τ up to its clamp,
against a float64 oracle that sums the boxes straight from the grid — through OpenCL and through GL's texelFetch."""

from __future__ import annotations

import numpy as np
import pytest

from volserve.light import sat as S

#: Relative error the light cache may have in a box sum (issue 8's target).
TARGET = 1e-4


def _grid(shape, rng, dtype=np.float32):
    # Cubed uniforms: most cells small (the cancellation-prone case), some at the clamp.
    v = rng.random(shape, dtype=np.float32)
    v **= 3
    v *= np.float32(S.TAU_MAX)
    v[tuple(rng.integers(0, n, 64) for n in shape)] = np.float32(S.TAU_MAX)
    return v


def _relative(got, ref):
    return np.abs(got - ref) / np.maximum(np.abs(ref), 1e-300)


def test_opencl_sat_is_the_numpy_oracle_bit_for_bit():
    rng = np.random.default_rng(1)
    for shape in ((1, 1, 1), (3, 5, 7), (17, 9, 33), (64, 64, 64)):
        v = _grid(shape, rng)
        got = S.build_sat(v)
        assert got.shape == tuple(n + 1 for n in shape)
        assert not got[0].any() and not got[:, 0].any() and not got[:, :, 0].any(), "zero border"
        assert np.array_equal(got, S.sat_oracle(v)), shape


@pytest.mark.parametrize("n", [64, 256, 512])
def test_random_small_boxes_anywhere_are_exact(n):
    rng = np.random.default_rng(n)
    v = _grid((n, n, n), rng)
    sat = S.build_sat(v)
    lo, hi = S.random_boxes((n, n, n), 4000, rng)
    ref = S.direct_box_sums(v, lo, hi)
    got = S.box_sums(sat, lo, hi)
    cells = np.prod(hi - lo, axis=1)
    # The only error: each cell rounded to a multiple of 2^-32 (<= 2^-33 each), then one float64 rounding.
    assert np.all(np.abs(got - ref) <= cells * 2.0 ** -33 + 4e-16 * ref)
    # So relative to the box: <= 1e-4 wherever the mean τ exceeds 2^-33 / 1e-4 ~ 1.2e-6 per cell
    # (below that a box's transmittance is 1 to 6 digits anyway).
    meaningful = ref >= cells * 2.0 ** -33 / TARGET
    assert meaningful.mean() > 0.9
    assert _relative(got, ref)[meaningful].max() <= TARGET
    del sat
    # The trap this avoids: float32 prefix sums lose such boxes far from the origin.
    if n == 256:
        far = np.all(lo >= n - 8, axis=1)
        f32 = S.float32_box_sums(v, lo[far], hi[far])
        assert _relative(f32, ref[far]).max() > 0.3


def test_the_bound_covers_every_box_of_the_largest_grid():
    # Whole-grid sums at the clamp still fit 2^64, so wrap-around cancels for every box.
    assert S.MAX_CELLS * S.TAU_MAX * S.FIXED_ONE < 2.0 ** 64
    assert S.MAX_CELLS >= 512 ** 3
    with pytest.raises(ValueError):
        S.build_sat(np.zeros((1, 1, S.MAX_CELLS + 1), np.float32))


def _gl_box_sums(gl, sat: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    from volserve.light.gpu import compile_compute
    prog = compile_compute(gl, "light_boxsum.comp")
    tex = S.upload_sat(gl, sat)
    boxes = np.zeros((len(lo), 2, 4), np.int32)
    boxes[:, 0, :3], boxes[:, 1, :3] = lo, hi
    src = gl.buffer(boxes.tobytes())
    out = gl.buffer(reserve=len(lo) * 8)
    try:
        tex.use(location=0)
        prog["u_sat"].value = 0
        prog["u_cells"].value = tuple(int(c) - 1 for c in sat.shape[::-1])
        prog["u_count"].value = len(lo)
        src.bind_to_storage_buffer(0)
        out.bind_to_storage_buffer(1)
        prog.run((len(lo) + 63) // 64)
        gl.memory_barrier()
        return np.frombuffer(out.read(), dtype=np.uint64)
    finally:
        for o in (prog, tex, src, out):
            o.release()


@pytest.mark.parametrize("n", [64, 256])
def test_gl_texel_fetch_lookups_are_the_exact_integer_sums(renderer, n):
    """RG32UI + texelFetch + emulated 64-bit adds: the same integers as the host's wrap-around sums."""
    rng = np.random.default_rng(7 + n)
    v = _grid((n, n + 3, n + 1), rng)
    sat = S.build_sat(v)
    lo, hi = S.random_boxes((n + 1, n + 3, n), 4000, rng)
    lo[:50] = rng.integers(-5, 0, (50, 3))           # boxes reaching outside are clipped: outside is empty
    got = _gl_box_sums(renderer.ctx, sat, lo, hi)
    clo = np.clip(lo, 0, None)
    x0, y0, z0 = clo[:, 0], clo[:, 1], clo[:, 2]
    x1, y1, z1 = hi[:, 0], hi[:, 1], hi[:, 2]
    s = sat
    with np.errstate(over="ignore"):
        exact = (s[z1, y1, x1] - s[z1, y1, x0] - s[z1, y0, x1] - s[z0, y1, x1]
                 + s[z1, y0, x0] + s[z0, y1, x0] + s[z0, y0, x1] - s[z0, y0, x0])
    assert np.array_equal(got, exact)
    ref = S.direct_box_sums(v, clo, hi)
    assert np.all(np.abs(got.astype(np.float64) / S.FIXED_ONE - ref) <= np.prod(hi - clo, axis=1) * 2.0 ** -33 + 4e-16 * ref)
