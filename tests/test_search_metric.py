"""The VDE metric (thesis Eqs. 3.4–3.19): fast path against the plain-loop oracle, hand values, degenerate inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from volserve.search.metric import VdeParams, drop_off, gray8, vde_metric, vde_scores
from volserve.search.metric_oracle import entropy_pair, vde_oracle

PARTS = ("m", "m_h", "m_n", "m_c", "sigma", "o", "theta")


def _blobby(rng: np.random.Generator, v: int, h: int, w: int, noise: float = 6.0) -> tuple[np.ndarray, np.ndarray]:
    """Views with a bright disc each (shifted per view) over empty space, plus gray noise: realistic masks."""
    yy, xx = np.mgrid[:h, :w]
    gray = np.empty((v, h, w), np.uint8)
    ne = np.empty((v, h, w), bool)
    for k in range(v):
        cy, cx = rng.uniform(0.3, 0.7) * h, rng.uniform(0.3, 0.7) * w
        r = rng.uniform(0.2, 0.4) * min(h, w)
        ne[k] = (yy - cy) ** 2 + (xx - cx) ** 2 < r * r
        base = 60 + 120 * np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * r * r))
        gray[k] = np.clip(np.rint(base + rng.normal(0, noise, (h, w))), 0, 255)
    return gray, ne


@pytest.mark.parametrize("params", [VdeParams(), VdeParams.for_resolution(64), VdeParams.for_resolution(256),
                                    VdeParams(std_patch=7, dev_patch=3, nonempty_only=True, o_scale=0.3)],
                         ids=["literal", "search64", "search256", "odd-patches"])
@pytest.mark.parametrize("shape", [(4, 37, 45), (3, 20, 20), (2, 9, 31), (6, 24, 24)])
def test_fast_path_matches_oracle(params, shape):
    rng = np.random.default_rng(hash(shape) % 2**32)
    views = []
    for noise, kind in ((6.0, "blob"), (0.0, "random"), (2.0, "blob")):
        if kind == "blob":
            views.append(_blobby(rng, *shape, noise=noise))
        else:
            views.append((rng.integers(0, 256, shape).astype(np.uint8), rng.random(shape) < 0.6))
    gray = np.stack([g for g, _ in views])
    ne = np.stack([m for _, m in views])
    fast = vde_scores(gray, ne, params)
    for b in range(len(views)):
        ref = vde_oracle(gray[b], ne[b], params)
        for part in PARTS:
            assert getattr(fast, part)[b] == pytest.approx(ref[part], rel=1e-9, abs=1e-12), part
    # The blob candidates must exercise the whole formula, not just M = 0.
    assert fast.m[0] > 0 or params == VdeParams()


def test_entropy_of_a_pair_by_hand():
    ri = np.zeros((4, 4), np.int64)
    rj = ri.copy()
    rj[0, :2] = 10
    rj[1, :2] = 20            # two non-zero differences, 10 and 20, twice each: exactly 1 bit
    assert entropy_pair(ri, rj) == pytest.approx(1.0)
    rj[2, 0] = 30             # counts 2, 2, 1 of five
    p = np.array([2, 2, 1]) / 5
    assert entropy_pair(ri, rj) == pytest.approx(float(-(p * np.log2(p)).sum()))
    gray = np.stack([ri, rj]).astype(np.uint8)
    assert vde_scores(gray[None], np.ones_like(gray, bool)[None]).m_h[0] == pytest.approx(entropy_pair(ri, rj))


def test_gray_and_empty_pixels_come_from_premultiplied_alpha():
    f = np.zeros((1, 3, 4), np.float32)
    f[0, 0] = (0.5, 0.5, 0.5, 0.5)             # half-covered white: gray 127.5 → 128
    f[0, 1] = (0.0, 0.0, 0.0, 1.0)             # an opaque black material: gray 0 but not empty
    f[0, 2] = (0.001, 0.001, 0.001, 0.001)     # alpha < 0.5/255: empty, its gray forced to 0
    gray, ne = gray8(f)
    assert gray[0].tolist() == [128, 0, 0]
    assert ne[0].tolist() == [True, True, False]
    f2 = np.zeros((1, 1, 4), np.float32)
    f2[0, 0] = (1.0, 0.0, 0.0, 1.0)
    assert gray8(f2)[0][0, 0] == round(0.3 * 255)


def test_drop_off_is_clamped_so_noise_never_flips_the_sign():
    # As printed, Eq. 3.14 gives 1 − 2^7 < 0 at σ = 2a, and two such windows multiply to a positive number.
    assert drop_off(28.0, 14.0, 7.0) == 0.0
    assert drop_off(np.array([0.0, 7.0, 14.0, 100.0]), 14.0, 7.0).tolist() == [1.0, 1 - 0.5 ** 7, 0.0, 0.0]
    rng = np.random.default_rng(3)
    gray = rng.integers(0, 256, (1, 3, 40, 40)).astype(np.uint8)    # σ ≈ 74, o ≈ 85: both windows past a
    s = vde_scores(gray, np.ones_like(gray, bool))
    assert s.sigma[0] > 28 and s.o[0] > 28
    assert s.m_n[0] == 0.0 and s.m[0] == 0.0


def _frames(v: int, h: int, w: int) -> np.ndarray:
    return np.zeros((v, h, w, 4), np.float32)


def _all_parts(frames: np.ndarray, params: VdeParams = VdeParams()):
    gray, ne = gray8(frames)
    with np.errstate(all="raise"):             # any division by zero or invalid operation raises
        s = vde_scores(gray[None], ne[None], params)
    vals = {p: float(getattr(s, p)[0]) for p in PARTS}
    assert all(math.isfinite(v) for v in vals.values()), vals
    return vals


@pytest.mark.parametrize("params", [VdeParams(), VdeParams.for_resolution(32)], ids=["literal", "search"])
def test_degenerate_inputs_have_the_documented_values(params):
    empty = _all_parts(_frames(6, 32, 32), params)
    assert (empty["m"], empty["m_h"], empty["m_n"], empty["m_c"], empty["theta"]) == (0.0, 0.0, 1.0, 0.0, 0.0)

    const = _frames(6, 32, 32)
    const[...] = (0.5, 0.5, 0.5, 1.0)          # the same gray everywhere, fully covered
    c = _all_parts(const, params)
    assert (c["m"], c["m_h"], c["m_n"], c["m_c"], c["sigma"], c["o"]) == (0.0, 0.0, 1.0, 1.0, 0.0, 0.0)

    one = _frames(6, 32, 32)
    one[:, 5, 7] = (1, 1, 1, 1)                # one non-empty pixel, the same in every view
    o1 = _all_parts(one, params)
    assert o1["m_h"] == 0.0 and o1["m"] == 0.0 and o1["theta"] == pytest.approx(1 / 1024)
    moving = _frames(6, 32, 32)
    for k in range(6):
        moving[k, 5, 2 + k] = (1, 1, 1, 1)     # ... or at a different place in each view
    om = _all_parts(moving, params)
    assert om["m_h"] == 0.0                    # every pair differs by 255 at two pixels: one symbol
    assert 0.0 <= om["m"] < 1e-3

    rng = np.random.default_rng(0)
    same = np.repeat(rng.random((1, 32, 32, 4)).astype(np.float32), 6, axis=0)
    assert _all_parts(same, params)["m_h"] == 0.0 and _all_parts(same, params)["m"] == 0.0

    single = _all_parts(rng.random((1, 32, 32, 4)).astype(np.float32), params)
    assert single["m_h"] == 0.0 and single["m"] == 0.0


def test_no_pixels_is_an_error_not_a_nan():
    with pytest.raises(ValueError):
        vde_scores(np.zeros((1, 2, 0, 5), np.uint8), np.zeros((1, 2, 0, 5), bool))
    with pytest.raises(ValueError):
        vde_scores(np.zeros((1, 2, 4, 5), np.uint8), np.zeros((1, 2, 4, 4), bool))


def test_search_noise_term_ignores_silhouettes_but_catches_speckle():
    """The for_resolution noise term: a clean disc passes; speckle (what a narrow Gaussian on a noisy band of
    the data renders: bright and dark pixels at random) is cut off; σ no longer decides (edges look like noise
    to it at 64², see VdeParams.for_resolution)."""
    rng = np.random.default_rng(5)
    clean, ne = _blobby(rng, 6, 64, 64, noise=0.0)
    speckle = np.where(rng.random(clean.shape) < 0.5, rng.integers(0, 40, clean.shape),
                       rng.integers(200, 256, clean.shape)).astype(np.uint8)
    params = VdeParams.for_resolution(64)
    assert params.sigma_window is False and params.o_scale == pytest.approx(2 * 64 / 800)
    lit = vde_scores(clean[None], ne[None])
    c = vde_scores(clean[None], ne[None], params)
    n = vde_scores(speckle[None], ne[None], params)
    assert lit.m_n[0] == 0.0                   # literal Table 3.1 at 64²: the silhouettes alone zero M_N
    assert c.m_n[0] > 0.9 and c.m[0] > 0
    assert n.m_n[0] < 0.1
    assert n.m_h[0] > c.m_h[0]                 # the entropy alone would have preferred the speckle
    with_sigma = vde_scores(clean[None], ne[None], VdeParams(**{**params.__dict__, "sigma_window": True}))
    assert with_sigma.m_n[0] <= c.m_n[0]       # σ's window can only lower it


def test_vde_metric_of_rgba_frames_is_the_product_of_its_parts():
    rng = np.random.default_rng(9)
    gray, ne = _blobby(rng, 6, 40, 40, noise=1.0)
    frames = np.zeros((6, 40, 40, 4), np.float32)
    frames[..., :3] = (gray / 255.0)[..., None]
    frames[..., 3] = ne
    params = VdeParams.for_resolution(40)
    s = vde_scores(*[a[None] for a in gray8(frames)], params)
    assert vde_metric(frames, params) == pytest.approx(s.m_h[0] * s.m_n[0] * s.m_c[0])
    assert vde_metric(frames, params) > 0
