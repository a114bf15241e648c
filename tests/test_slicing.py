"""3D texture slicing against closed forms and the float64 reference (DESIGN.md, Numerics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from volserve.render.camera import Camera, framing_camera
from volserve.render.plan import UNDER, ProxySlices, VolumeMeta, make_plan
from volserve.render.reference import error_metrics, render_reference
from volserve.render.scene import Scene, SceneError
from volserve.volume import Volume
from volserve.volume.synthetic import make_synthetic

W = H = 48


def _scene(tf, camera, **render) -> Scene:
    render = {"renderer": "slicing", "ert": 0.0, "jitter": False, **render}
    return Scene.from_json({"tf": tf, "render": render}, default_camera=camera)


def _chord(o, d, lo, hi):
    with np.errstate(divide="ignore"):
        ta, tb = (lo - o) / d, (hi - o) / d
    t0 = np.maximum(np.minimum(ta, tb).max(1), 0)
    t1 = np.maximum(ta, tb).min(1)
    return np.maximum(t1 - t0, 0)


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
@pytest.mark.parametrize("direction", [(0, 0, 1), (0.3, 0.5, 1.0)])
def test_homogeneous_slab_closed_form(renderer, projection, direction):
    """A slab of homogeneous medium (crop box): alpha = 1 - exp(-tau L) with L each ray's chord.

    Exact up to float32 rounding however the slices fall, because a fragment's segment is
    clipped to its ray's interval; in perspective it is the slice spacing / dot(ray, view).
    """
    vol = Volume(np.full((33, 33, 33), 0.5, np.float32), name="const")
    a0 = 0.08
    tf = {"points": [{"x": 0.0, "rgba": [1, 0.5, 0.25, a0]}, {"x": 1.0, "rgba": [1, 0.5, 0.25, a0]}], "domain": [0, 1]}
    d = np.asarray(direction, dtype=np.float64) / np.linalg.norm(direction)
    if projection == "orthographic":
        cam = Camera(position=tuple(60 * d), target=(0, 0, 0), up=(0, 1, 0), projection="orthographic", height=40)
    else:
        cam = Camera(position=tuple(70 * d), target=(0, 0, 0), up=(0, 1, 0), fov=40)
    crop = {"min": [0.0, 0.0, 0.3], "max": [1.0, 1.0, 0.7]}
    sc = _scene(tf, cam, crop=crop, step=0.75)
    img = renderer.render(sc, vol, W, H)
    o, dirs = cam.rays(W, H)
    half = vol.extent / 2
    L = _chord(o, dirs, np.array([-half[0], -half[1], -half[2] + 0.3 * 2 * half[2]]),
               np.array([half[0], half[1], -half[2] + 0.7 * 2 * half[2]])).reshape(H, W)
    expect = 1 - np.exp(-(-math.log(1 - a0)) * L)
    assert expect.max() > 0.5
    # measured: 1.5e-6 orthographic, 6e-6 perspective (float32 blending over ~60 slices)
    np.testing.assert_allclose(img[..., 3], expect, atol=2e-5)
    np.testing.assert_allclose(img[..., 1], 0.5 * expect, atol=2e-5)


def _phantom():
    vol = make_synthetic({"kind": "phantom", "size": 64})
    lo, hi = vol.value_range
    tf = {"points": [{"x": lo, "rgba": [0, 0, 0, 0]}, {"x": lo + 0.3 * (hi - lo), "rgba": [0, 0, 0, 0]},
                     {"x": lo + 0.35 * (hi - lo), "rgba": [1, 0.6, 0.2, 0.1]}, {"x": hi, "rgba": [1, 1, 1, 0.3]}]}
    return vol, tf, framing_camera(vol.extent)


@pytest.fixture(scope="module")
def phantom_truth():
    """Ground truth: the reference at step 1/8 with midpoint samples (against 1/16: RMSE < 1e-4)."""
    vol, tf, cam = _phantom()
    return render_reference(_scene(tf, cam), vol, W, H, step=1 / 8, jitter="midpoint")


def test_phantom_converges_to_the_reference_like_the_ray_caster(renderer, phantom_truth):
    vol, tf, cam = _phantom()
    errs = {}
    for name in ("slicing", "raycast"):
        for step in (2.0, 1.0, 0.5):
            img = renderer.render(_scene(tf, cam, renderer=name, step=step), vol, W, H)
            errs[name, step] = error_metrics(img, phantom_truth)
    s = [errs["slicing", st]["rmse"] for st in (2.0, 1.0, 0.5)]
    assert s[0] > s[1] > s[2], s
    assert errs["slicing", 0.5]["rmse"] < 1.5e-3 and errs["slicing", 0.5]["max_abs"] < 0.03, errs["slicing", 0.5]
    # Same order of error as the ray caster at the same step (different sample positions).
    for step in (2.0, 1.0, 0.5):
        assert errs["slicing", step]["rmse"] < 1.5 * errs["raycast", step]["rmse"], (step, errs)


def test_alpha_compositing_converges_and_extinction_is_closer(renderer):
    vol = make_synthetic({"kind": "marschner_lobb"})
    tf = {"points": [{"x": 0.0, "rgba": [0.1, 0.2, 0.9, 0.0]}, {"x": 0.45, "rgba": [0.9, 0.5, 0.1, 0.05]},
                     {"x": 0.55, "rgba": [1.0, 0.9, 0.3, 0.2]}, {"x": 1.0, "rgba": [1, 1, 1, 0.2]}], "domain": [0, 1]}
    cam = framing_camera(vol.extent)
    gt = render_reference(_scene(tf, cam), vol, W, H, step=1 / 16, jitter="midpoint")
    errs = {(c, s): error_metrics(renderer.render(_scene(tf, cam, compositing=c, step=s), vol, W, H), gt)["rmse"]
            for c in ("extinction", "alpha_first_order") for s in (2.0, 1.0, 0.5)}
    assert errs["alpha_first_order", 0.5] < errs["alpha_first_order", 1.0] < errs["alpha_first_order", 2.0]
    assert errs["extinction", 2.0] < errs["alpha_first_order", 2.0]
    assert errs["extinction", 0.5] < 5e-3


@pytest.mark.parametrize("planes", [[[1, 0, 0, 2.0]], [[1, 0, 0, 2.0], [0, -1, 1, 3.0]]])
def test_crop_and_clip_planes_match_the_reference(renderer, planes):
    vol, tf, cam = _phantom()
    crop = {"min": [0.1, 0.0, 0.2], "max": [1.0, 0.8, 1.0]}
    sc = _scene(tf, cam, clip_planes=planes, crop=crop, step=0.25)
    img = renderer.render(sc, vol, W, H)
    ref = render_reference(sc, vol, W, H, step=1 / 8, jitter="midpoint")
    full = renderer.render(_scene(tf, cam, step=0.25), vol, W, H)
    m = error_metrics(img, ref)
    assert m["rmse"] < 1e-3 and m["max_abs"] < 0.02, m
    assert np.abs(img - full).max() > 0.05, "clipping must change the image"


def test_empty_space_skipping_changes_no_pixel(renderer):
    vol, tf, cam = _phantom()
    a = renderer.render(_scene(tf, cam, skip_empty=True), vol, W, H)
    b = renderer.render(_scene(tf, cam, skip_empty=False), vol, W, H)
    assert a[..., 3].max() > 0.2
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_camera_inside_the_volume_and_a_background(renderer):
    """Slices start at the eye; the background is composited under everything."""
    vol, tf, _ = _phantom()
    inside = Camera(position=(0.0, 0.0, 10.0), target=(0.0, 0.0, -5.0), fov=60)
    sc = _scene(tf, inside, background=[0.2, 0.3, 0.4, 1.0], step=0.25)
    img = renderer.render(sc, vol, W, H)
    ref = render_reference(sc, vol, W, H, step=1 / 8, jitter="midpoint")
    m = error_metrics(img, ref)
    assert m["rmse"] < 2e-3, m
    np.testing.assert_allclose(img[..., 3], 1.0, atol=1e-6)


def test_plan_is_slices_then_background_blended_under():
    vol, tf, cam = _phantom()
    sc = _scene(tf, cam, step=0.5, shading=True)
    plan = make_plan(sc, VolumeMeta.of(vol), 64, 64)
    slices, bg = plan.passes
    assert isinstance(slices.geometry, ProxySlices) and slices.geometry.n > 0 and slices.clear == (0, 0, 0, 0)
    assert slices.blend == UNDER and bg.blend == UNDER and not bg.resources
    # one slice per step (0.5 voxel) along the view through the box: its diagonal at most
    spacing = 0.5 * min(vol.spacing)
    assert slices.uniforms["u_slice_spacing"] == pytest.approx(spacing)
    assert slices.geometry.n <= math.ceil(float(np.linalg.norm(vol.extent)) / spacing) + 1
    assert {"volume_texture", "tf_lut", "empty_space_map", "gradient_field"} <= plan.kinds


def test_compositing_forms_the_slicer_lacks_are_refused():
    with pytest.raises(SceneError) as e:
        Scene.from_json({"render": {"renderer": "slicing", "compositing": "mip"}})
    assert e.value.path == "/render/compositing"
    sc = Scene.from_json({"render": {"renderer": "slicing"}})
    with pytest.raises(SceneError) as e:
        sc.update({"render": {"compositing": "average"}})
    assert e.value.path == "/render/compositing" and sc.render.compositing == "extinction"
