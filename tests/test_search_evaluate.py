"""The candidate evaluator on real data: views, the single-colour TF, determinism, and that the LUT-aware
central-difference step lets gradient ascent move where a sub-entry step sees only quantisation noise."""

from __future__ import annotations

import numpy as np
import pytest

from volserve.search.algorithms import GradientAscent, probes
from volserve.search.evaluate import CandidateEvaluator, opacity_tf_json, sphere_directions, spearman, view_cameras
from volserve.search.space import TF_ENTRIES, space
from volserve.tf import TransferFunction
from volserve.volume.synthetic import make_synthetic


def test_views_spread_on_a_sphere():
    d = sphere_directions(6)
    assert np.linalg.norm(d, axis=1) == pytest.approx(np.ones(6))
    cos = d @ d.T
    assert np.max(cos[~np.eye(6, dtype=bool)]) < 0.75          # no two views within ~41°
    assert np.max(np.abs(d[:, 1])) < 0.9                        # none along the camera's up axis
    vol = make_synthetic({"kind": "sphere", "size": 16})
    cams = view_cameras(vol, 6)
    assert len(cams) == 6 and all(np.linalg.norm(c["position"]) > np.linalg.norm(vol.extent) for c in cams)


def test_single_colour_opacity_tf_samples_the_basis():
    sp = space("gaussian")
    u = np.array([0.4, 0.2, 0.6, 0.5])
    tf = TransferFunction.from_json(opacity_tf_json(sp, u, (10.0, 200.0)))
    x = np.linspace(0, 1, TF_ENTRIES)
    rgba = tf.evaluate(10.0 + 190.0 * x)
    assert rgba[:, :3] == pytest.approx(np.ones((TF_ENTRIES, 3)))
    assert rgba[:, 3] == pytest.approx(sp.opacity(u, x), abs=1e-12)


@pytest.fixture(scope="module")
def neghip_evaluator(datasets_dir):
    from volserve.volume.readers import open_volume
    return CandidateEvaluator(open_volume(datasets_dir / "neghip.nrrd"), space("gaussian"), size=64)


#: A wide Gaussian over neghip's upper values (a top result of a Table 3.1 search there), in the unit cube.
GOOD = [1.0, 0.49, 0.85, 0.5]


def test_scores_are_deterministic_and_rank_candidates(neghip_evaluator):
    ev = neghip_evaluator
    pts = np.array([GOOD, GOOD, [0.5, 0.02, 0.9, 0.0], [0.99, 0.0, 0.0, 0.0]])
    s = ev(pts)
    assert s[0] == s[1]                                         # jitter off: the same TF, the same score
    assert np.all(np.isfinite(s)) and np.all(s >= 0) and s[0] > 3
    assert s[3] < s[0]                                          # the top 1% of values only: little to see
    thumb = ev.thumbnail(pts[0], size=32)
    assert thumb.shape == (32, 32) and thumb.dtype == np.uint8 and thumb.max() > 0


def test_evaluated_candidates_leave_nothing_in_the_cache(neghip_evaluator):
    """A search rates thousands of TFs once each: their resources are released after each evaluation,
    so the job worker's cache (and RSS) does not grow with the number of candidates."""
    ev = neghip_evaluator
    rng = np.random.default_rng(3)
    ev(rng.random((2, 4)))
    cache = ev.core.renderer.cache
    entries, gpu = len(cache), cache.used("gpu")
    for _ in range(10):
        ev(rng.random((3, 4)))
    assert len(cache) == entries and cache.used("gpu") == gpu
    assert not any(getattr(n, "tf", None) is not None for n in cache._entries)


def test_the_data_footprint_decides_what_is_empty(neghip_evaluator):
    """Fog over the background (a TF on neghip's empty value 0) fills the box and earns (almost) nothing."""
    ev = neghip_evaluator
    foot = ev.footprint
    assert foot.shape == (6, 64, 64) and 0.05 < foot.mean() < 0.5
    best = float(ev(np.array([GOOD]))[0])
    for fog in ([0.0, 0.0, 1.0, 0.0], [0.0, 0.3, 1.0, 0.0]):
        views = ev.images(np.array(fog))
        assert (views[..., 3] > 0.5).mean() > 1.5 * foot.mean()   # visible far beyond the data ...
        assert float(ev(np.array([fog]))[0]) < 0.25 * best        # ... and rated far below structure


def test_offsets_are_hazes_across_the_volume(neghip_evaluator):
    """b at the top of its axis accumulates to 1/3 across the volume's diagonal (space.py, for_depth)."""
    from volserve.search.evaluate import volume_depth
    from volserve.search.space import haze_step
    ev = neghip_evaluator
    depth = volume_depth(ev.volume)
    b = ev.space.axes[3]
    assert b.name == "b" and b.hi == pytest.approx(haze_step(1 / 3, depth)) and b.span == pytest.approx(1 / 3)
    assert 1 - (1 - b.hi) ** depth == pytest.approx(1 / 3)
    assert ev.space.basis_json(np.array([0.5, 0.5, 1.0, 1.0]))["b"] == pytest.approx(b.hi)


def test_lut_aware_step_lets_gradient_ascent_move(neghip_evaluator):
    ev = neghip_evaluator
    u = np.array([0.5, 0.3, 0.5, 0.5])
    h = ev.space.gradient_step()
    # One 8-bit TF entry: the probes see real differences ...
    big = ev(probes(u, h))
    # ... a step of 1/256 of that sees only the flicker of a few pixels crossing an 8-bit gray level.
    tiny = ev(probes(u, h / 256))
    spread = lambda v: np.abs(v[0::2] - v[1::2]).max()        # noqa: E731
    assert spread(big) > 0.01 and spread(tiny) < 0.25 * spread(big)
    ga = GradientAscent(x=u.copy(), fx=float(ev(u[None])[0]), h=h)
    rng = np.random.default_rng(0)
    for _ in range(8):
        if ga.done:
            break
        ga.observe(ev(ga.propose(rng)), rng)
    assert np.linalg.norm(ga.x - u) > 0.01 and ga.fx > float(ev(u[None])[0]) + 0.5


def test_spearman():
    assert spearman(np.array([1, 2, 3, 4.0]), np.array([10, 20, 30, 40.0])) == pytest.approx(1.0)
    assert spearman(np.array([1, 2, 3, 4.0]), np.array([4, 3, 2, 1.0])) == pytest.approx(-1.0)
    assert spearman(np.array([1, 1, 2.0]), np.array([1, 2, 3.0])) == pytest.approx(np.sqrt(3) / 2)
