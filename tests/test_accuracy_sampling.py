"""Fewer samples for the same error (issue 9, part 2): pre-integrated classification and adaptive
per-brick steps, each against the float64 reference (exact TF) and closed forms, and what they rebuild."""

from __future__ import annotations

import math

import numpy as np
import pytest

from volserve.render.adaptive import MAX_STEP_VOXELS, brick_steps, range_spread
from volserve.render.camera import Camera, framing_camera
from volserve.render.preintegration import build_preint_table, preint_grid
from volserve.render.reference import error_metrics, render_reference
from volserve.render.renderer import Renderer
from volserve.render.scene import Scene, SceneError
from volserve.render.transfer import exact_classification, tf_table
from volserve.tf import TransferFunction
from volserve.volume import Volume
from volserve.volume.synthetic import make_synthetic

W = H = 40


def _ball(n=33) -> Volume:
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
    c = (n - 1) / 2
    return Volume(np.clip(1 - np.sqrt((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2) / c, 0, 1).astype(np.float32))


def _spikes_tf() -> dict:
    pts = [{"x": 0.0, "rgba": [0, 0, 0, 0]}]
    for i, c in enumerate((0.3, 0.5, 0.7)):
        col = [1.0, 0.3 * i, 0.2]
        pts += [{"x": c - 0.004, "rgba": col + [0]}, {"x": c, "rgba": col + [0.9]}, {"x": c + 0.004, "rgba": col + [0]}]
    return {"points": pts + [{"x": 1.0, "rgba": [0, 0, 0, 0]}], "domain": [0, 1]}


def _scene(vol, tf, **render) -> Scene:
    render = {"jitter": False, "ert": 0.0, **render}
    return Scene.from_json({"tf": tf, "render": render}, default_camera=framing_camera(vol.extent))


def test_preintegrated_table_holds_the_segment_integrals():
    tf = TransferFunction.from_json(_spikes_tf())
    t = build_preint_table(tf, (0.0, 1.0), "f4")
    a, b, n = preint_grid(tf, (0.0, 1.0), "f4")
    xs = np.linspace(a, b, n)
    for i, j in ((10, 400), (150, 160), (300, 301), (255, 255), (400, 10)):
        lo, hi = sorted((xs[i], xs[j]))
        u = np.linspace(lo, hi, 200_001)
        rgb, tau = exact_classification(tf, (0.0, 1.0), u)
        mean_tau = np.trapezoid(tau, u) / (hi - lo) if hi > lo else tau[0]
        got = t.rgba[j, i]          # rows: back value, columns: front value
        assert got[3] == pytest.approx(mean_tau, rel=2e-3, abs=1e-6), (i, j)
        if mean_tau > 1e-3 and hi > lo:
            mean_rgb = np.trapezoid(rgb * tau[:, None], u, axis=0) / np.trapezoid(tau, u)
            np.testing.assert_allclose(got[:3], mean_rgb, atol=2e-3)


def test_preintegration_keeps_narrow_tf_peaks(renderer):
    """Three TF spikes 0.008 wide on a smooth ball: at step 1 point samples miss or hit them
    (speckle); the segment integrals keep their mass. Both measured against the float64 truth."""
    vol = _ball()
    tf = _spikes_tf()
    truth = render_reference(_scene(vol, tf), vol, W, H, step=1 / 32, jitter="midpoint")
    assert truth[..., 3].max() > 0.2
    errs = {pre: error_metrics(renderer.render(_scene(vol, tf, step=1.0, preintegrated=pre), vol, W, H), truth)
            for pre in (False, True)}
    assert errs[True]["rmse_covered"] < 0.3 * errs[False]["rmse_covered"], errs


@pytest.mark.parametrize("comp", ["extinction", "alpha_corrected"])
def test_preintegrated_slab_closed_form(renderer, comp):
    n = 33
    vol = Volume(np.full((n, n, n), 0.5, np.float32))
    tf = {"points": [{"x": 0.0, "rgba": [1, 0.5, 0.25, 0.08]}, {"x": 1.0, "rgba": [1, 0.5, 0.25, 0.08]}], "domain": [0, 1]}
    cam = Camera(position=(18.0, 24.0, 60.0), target=(0, 0, 0), projection="orthographic", height=40)
    for adaptive in (0.0, 0.01):
        sc = Scene.from_json({"tf": tf, "render": {"compositing": comp, "preintegrated": True, "step": 3.0, "ert": 0.0,
                                                    "adaptive_error": adaptive}}, default_camera=cam)
        img = renderer.render(sc, vol, W, H)
        ref = render_reference(sc, vol, W, H, step=1 / 8, jitter="midpoint")
        np.testing.assert_allclose(img[..., 3], ref[..., 3], atol=3e-5)
        assert ref[..., 3].max() > 0.8


def test_preintegrated_shading_matches_the_shaded_reference(renderer):
    vol = _ball()
    tf = {"points": [{"x": 0.0, "rgba": [0.1, 0.2, 0.9, 0.0]}, {"x": 0.5, "rgba": [1, 0.6, 0.2, 0.1]},
                     {"x": 1.0, "rgba": [1, 1, 1, 0.4]}], "domain": [0, 1]}
    truth = render_reference(_scene(vol, tf, shading=True), vol, W, H, step=1 / 16, jitter="midpoint")
    img = renderer.render(_scene(vol, tf, shading=True, preintegrated=True, step=0.5), vol, W, H)
    unshaded = renderer.render(_scene(vol, tf, preintegrated=True, step=0.5), vol, W, H)
    m = error_metrics(img, truth)
    assert m["rmse_covered"] < 0.1 * error_metrics(unshaded, truth)["rmse_covered"], m


def test_brick_steps_follow_the_tf_variation_over_the_brick_range():
    tf = TransferFunction.from_json({"points": [{"x": 0.0, "rgba": [1, 1, 1, 0.0]}, {"x": 0.5, "rgba": [1, 1, 1, 0.0]},
                                                {"x": 0.6, "rgba": [1, 1, 1, 0.5]}, {"x": 1.0, "rgba": [1, 1, 1, 0.5]}]})
    vol = Volume(np.zeros((2, 2, 2), np.float32) + np.array([0.0, 1.0], np.float32))
    table = tf_table(tf, vol)
    bricks = np.array([[[[0.1, 0.4], [0.7, 0.9], [0.45, 0.65], [0.55, 0.58]]]], np.float32)
    spread = range_spread(table.rgba, table.domain, bricks[..., 0].ravel(), bricks[..., 1].ravel())
    np.testing.assert_allclose(spread, [0.0, 0.0, 0.5, 0.15], atol=2e-3)
    h = brick_steps(bricks, table.rgba, table.domain, budget=0.005).ravel()
    assert h[0] == h[1] == MAX_STEP_VOXELS
    assert h[2] == pytest.approx(8 * math.sqrt(0.005 / 0.5), rel=0.01) and h[3] > h[2]


def test_adaptive_steps_trade_error_for_samples_as_budgeted(renderer):
    """Phantom (homogeneous materials): a small budget keeps the fixed step's error; larger
    budgets coarsen homogeneous bricks and the error grows with the budget."""
    vol = make_synthetic({"kind": "phantom", "size": 64})
    lo, hi = vol.value_range
    tf = {"points": [{"x": lo, "rgba": [0, 0, 0, 0]}, {"x": lo + 0.3 * (hi - lo), "rgba": [0, 0, 0, 0]},
                     {"x": lo + 0.35 * (hi - lo), "rgba": [1, 0.6, 0.2, 0.1]}, {"x": hi, "rgba": [1, 1, 1, 0.3]}]}
    truth = render_reference(_scene(vol, tf), vol, W, H, step=1 / 16, jitter="midpoint")
    fixed = error_metrics(renderer.render(_scene(vol, tf, step=0.5), vol, W, H), truth)["rmse_covered"]
    errs = [error_metrics(renderer.render(_scene(vol, tf, step=0.5, adaptive_error=b), vol, W, H), truth)["rmse_covered"]
            for b in (1e-5, 1e-3, 3e-2)]
    assert errs[0] < 1.2 * fixed + 1e-5, (fixed, errs)
    assert max(errs[0], errs[1]) < errs[2], errs      # measured 3.08e-3, 3.08e-3, 1.57e-2 (fixed 3.08e-3)
    assert errs[2] < 0.05


def test_sampling_options_are_refused_where_not_implemented():
    for render, path in (({"preintegrated": True, "compositing": "mip"}, "/render/preintegrated"),
                         ({"preintegrated": True, "compositing": "alpha_first_order"}, "/render/preintegrated"),
                         ({"adaptive_error": 0.01, "compositing": "average"}, "/render/adaptive_error"),
                         ({"adaptive_error": -1.0}, "/render/adaptive_error"),
                         ({"preintegrated": True, "renderer": "slicing"}, "/render/preintegrated"),
                         ({"preintegrated": "yes"}, "/render/preintegrated")):
        with pytest.raises(SceneError) as e:
            Scene.from_json({"render": render})
        assert e.value.path == path, (render, e.value.path)


def _delta(before: dict, after: dict) -> dict:
    return {k: after.get(k, 0) - before.get(k, 0) for k in set(after) | set(before) if after.get(k, 0) != before.get(k, 0)}


def test_preintegrated_and_adaptive_resources_rebuild_only_on_their_inputs():
    r = Renderer()
    vol = make_synthetic({"kind": "phantom", "size": 32})
    sc = Scene.from_json({"tf": {"preset": "ramp-grayscale"}, "render": {"preintegrated": True}},
                         default_camera=framing_camera(vol.extent))
    r.render(sc, vol, 32, 32)
    assert r.cache.builds["preintegrated_tf"] == 1

    def step(edit: dict) -> dict:
        before = dict(r.cache.builds)
        sc.update(edit)
        r.render(sc, vol, 32, 32)
        return _delta(before, dict(r.cache.builds))
    assert step({"camera": sc.camera.orbit(30, 10).to_json()}) == {}
    assert step({"render": {"step": 1.5}}) == {}, "the integral-function table does not depend on the step"
    tf = sc.tf.to_json()
    tf["opacity_scale"] = 0.5
    assert step({"tf": tf}) == {"tf_table": 1, "tf_lut": 1, "empty_space_map": 1, "preintegrated_tf": 1}
    # Adaptive steps: one program, the brick steps from the cached table and bricks.
    assert step({"render": {"adaptive_error": 0.01}}) == {"program": 1, "brick_steps": 1}
    assert step({"render": {"step": 0.75}}) == {}
    assert step({"render": {"adaptive_error": 0.02}}) == {"brick_steps": 1}
    tf["opacity_scale"] = 0.7
    assert step({"tf": tf}) == {"tf_table": 1, "tf_lut": 1, "empty_space_map": 1, "preintegrated_tf": 1,
                                "brick_steps": 1}
    assert step({"render": {"preintegrated": False, "adaptive_error": 0.0}}) == {"program": 1}


def test_interactive_frames_take_the_frontiers_setting():
    """render.interactive: step 1 with adaptive steps (the Pareto pick), still frames untouched."""
    from volserve.render.plan import VolumeMeta, make_plan
    vol = make_synthetic({"kind": "phantom", "size": 32})
    sc = Scene.from_json({}, default_camera=framing_camera(vol.extent))
    meta = VolumeMeta.of(vol)
    still, inter = make_plan(sc, meta, 64, 64), make_plan(sc, meta, 64, 64, interactive=True)
    assert "ADAPTIVE" not in dict(still.passes[0].defines) and still.step == 0.5
    assert dict(inter.passes[0].defines).get("ADAPTIVE") is True and inter.step == 1.0
    assert "brick_steps" in inter.kinds
    mip = Scene.from_json({"render": {"compositing": "mip"}}, default_camera=framing_camera(vol.extent))
    assert "ADAPTIVE" not in dict(make_plan(mip, meta, 64, 64, interactive=True).passes[0].defines)
    with pytest.raises(SceneError) as e:
        sc.update({"render": {"interactive": {"adaptive_error": 2}}})
    assert e.value.path == "/render/interactive/adaptive_error"
