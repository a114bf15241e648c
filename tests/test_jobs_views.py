"""All views of a candidate in one plan (Pass.viewport, search/views.py) equal separate renders, pixel for pixel."""

from __future__ import annotations

import numpy as np
import pytest

from volserve.render.plan import VolumeMeta, make_plan
from volserve.search.evaluate import CandidateEvaluator, render_candidates, view_cameras
from volserve.search.space import space
from volserve.search.views import split_views, views_plan
from volserve.volume.phantoms import make_phantom

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def volume():
    return make_phantom(4, size=32).volume


TF = {"basis": {"kind": "gaussian", "mu": 0.45, "sigma": 0.2, "a": 0.8, "b": 0.0}, "colormap": "viridis"}


@pytest.mark.parametrize("renderer", ["raycast", "slicing"])
def test_views_in_viewports_equal_separate_frames(volume, renderer):
    from volserve.search.evaluate import RenderCore
    core = RenderCore()
    cams = view_cameras(volume, 3)
    render = {"renderer": renderer, "jitter": False, "shading": renderer == "raycast"}
    one = render_candidates(core, volume, [TF], cams, 40, render, one_pass=True)[0]
    sep = render_candidates(core, volume, [TF], cams, 40, render, one_pass=False)[0]
    assert one.shape == (3, 40, 40, 4)
    assert np.count_nonzero(sep[..., 3] > 0.05) > 300          # the views show something
    assert not np.allclose(sep[0], sep[1])                     # and differ
    np.testing.assert_array_equal(one, sep)
    # A whole-frame render of the same program after the viewport passes: u_origin is back at 0.
    again = render_candidates(core, volume, [TF], cams, 40, render, one_pass=False)[0]
    np.testing.assert_array_equal(again, sep)


def test_candidates_as_rows_of_one_target(volume):
    from volserve.search.evaluate import RenderCore
    core = RenderCore()
    cams = view_cameras(volume, 4)
    tfs = [TF, {"basis": {"kind": "gaussian", "mu": 0.8, "sigma": 0.05, "a": 1.0, "b": 0.0}}]
    render = {"jitter": False, "shading": False}
    both = render_candidates(core, volume, tfs, cams, 24, render, one_pass=True)
    assert both.shape == (2, 4, 24, 24, 4)
    for b, tf in enumerate(tfs):
        np.testing.assert_array_equal(both[b], render_candidates(core, volume, [tf], cams, 24, render, False)[0])


def test_plan_layout_and_limits(volume):
    from volserve.render.scene import Scene
    cams = view_cameras(volume, 6)
    scene = Scene.from_json({"tf": TF, "camera": cams[0]})
    plan = views_plan(scene, VolumeMeta.of(volume), cams, 32, row=1, rows=2)
    assert (plan.width, plan.height) == (6 * 32, 2 * 32)
    assert [p.viewport for p in plan.passes] == [(32 * k, 0, 32, 32) for k in range(6)]   # row 1 = bottom
    single = make_plan(scene, VolumeMeta.of(volume), 32, 32)
    assert single.passes[0].viewport is None
    with pytest.raises(ValueError, match="exceed"):
        views_plan(scene, VolumeMeta.of(volume), cams * 100, 32)
    frame = np.arange(2 * 32 * 6 * 32 * 4, dtype=np.float32).reshape(64, 192, 4)
    views = split_views(frame, 6, 32, rows=2)
    np.testing.assert_array_equal(views[1, 2], frame[32:64, 64:96])


def test_evaluator_scores_do_not_depend_on_the_render_path(volume):
    ev = CandidateEvaluator(volume, space("gaussian"), size=32)
    pts = np.random.default_rng(1).random((5, 4))
    fast = ev(pts)
    ev.batch = 3
    batched = ev(pts)
    ev.one_pass, ev.batch = False, 1
    slow = ev(pts)
    np.testing.assert_array_equal(fast, slow)
    np.testing.assert_array_equal(batched, slow)
