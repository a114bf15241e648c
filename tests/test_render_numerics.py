"""The GL ray caster against the float64 reference integrator and closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from volserve.render.camera import Camera
from volserve.render.reference import error_metrics, render_reference
from volserve.render.scene import Scene
from volserve.volume import Volume
from volserve.volume.synthetic import make_synthetic

W = H = 48


def ball(n=40, dtype="f4", spacing=(1.0, 1.0, 1.0), scale=1.0) -> Volume:
    """A smooth radial bump: a field with every value from 0 to scale."""
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
    c = (n - 1) / 2
    r = np.sqrt((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2) / c
    return Volume((np.clip(1 - r, 0, 1) * scale).astype(dtype), spacing=spacing, name="ball")


def ramp_tf(lo, hi, a=0.4):
    return {"points": [{"x": lo, "rgba": [0.1, 0.2, 0.9, 0.0]},
                       {"x": lo + 0.45 * (hi - lo), "rgba": [0.9, 0.5, 0.1, 0.05]},
                       {"x": lo + 0.55 * (hi - lo), "rgba": [1.0, 0.9, 0.3, a]},
                       {"x": hi, "rgba": [1.0, 1.0, 1.0, a]}], "domain": [lo, hi]}


def cam(vol: Volume, projection="perspective", direction=(0.3, 0.4, 1.0)) -> Camera:
    from volserve.render.camera import framing_camera
    return framing_camera(vol.extent, projection=projection, direction=direction)


def scene(vol, tf, projection="perspective", **render) -> Scene:
    render.setdefault("ert", 0.0)
    return Scene.from_json({"tf": tf, "render": render}, default_camera=cam(vol, projection))


@pytest.mark.parametrize("compositing", ["extinction", "alpha_corrected", "alpha_first_order", "mip", "minip", "average"])
@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_gl_matches_reference_same_samples(renderer, compositing, projection):
    """Same step and jitter: GL float32 vs float64 differ only by rounding and filtering."""
    vol = ball()
    tf = ramp_tf(0.0, 1.0)
    if compositing == "minip":  # the minimum along every ray is 0: make 0 visible
        tf["points"][0]["rgba"] = [0.2, 0.3, 0.9, 0.5]
    sc = scene(vol, tf, projection, compositing=compositing, step=0.7, jitter=True, seed=3)
    img = renderer.render(sc, vol, W, H)
    ref = render_reference(sc, vol, W, H)
    m = error_metrics(img, ref)
    assert np.isfinite(img).all()
    assert ref[..., 3].max() > (0.02 if compositing == "average" else 0.1), "the scene must show something"
    assert m["max_abs"] < 2e-3 and m["rmse"] < 1e-4, m


@pytest.mark.parametrize("gradients", ["on_the_fly", "precomputed"])
@pytest.mark.parametrize("dtype,scale", [("u1", 255), ("u2", 65535), ("i2", 3000), ("f4", 1.0)])
def test_dtypes_and_anisotropic_spacing(renderer, dtype, scale, gradients):
    # Fine spacing on full-range 16-bit data: gradients up to ~1e7 per unit length.
    sp = (0.01, 0.016, 0.025) if dtype == "u2" else (1.0, 1.6, 2.5)
    vol = ball(n=32, dtype=dtype, spacing=sp, scale=scale)
    sc = scene(vol, ramp_tf(0.0, float(scale)), shading=True, step=0.5, gradients=gradients)
    img = renderer.render(sc, vol, W, H)
    ref = render_reference(sc, vol, W, H)
    m = error_metrics(img, ref)
    assert m["max_abs"] < 5e-3 and m["rmse"] < 3e-4, m


def test_extinction_converges_to_ground_truth(renderer):
    """Against the fine-step integral the error shrinks with the step, and extinction beats alpha."""
    vol = make_synthetic({"kind": "marschner_lobb"})
    tf = ramp_tf(0.0, 1.0, a=0.2)
    errs = {}
    gt = render_reference(scene(vol, tf, step=0.5), vol, W, H, step=1 / 16, jitter="midpoint")
    for comp in ("extinction", "alpha_first_order"):
        for step in (2.0, 1.0, 0.5):
            img = renderer.render(scene(vol, tf, compositing=comp, step=step, jitter=False), vol, W, H)
            errs[comp, step] = error_metrics(img, gt)["rmse"]
    assert errs["extinction", 0.5] < errs["extinction", 1.0] < errs["extinction", 2.0]
    assert errs["extinction", 0.5] < 5e-3
    assert errs["extinction", 2.0] < errs["alpha_first_order", 2.0]


def _homogeneous(n=33, spacing=(1.0, 1.0, 1.0)) -> Volume:
    return Volume(np.full((n, n, n), 0.5, np.float32), spacing=spacing, name="const")


def _chord(o, d, lo, hi):
    with np.errstate(divide="ignore"):
        ta, tb = (lo - o) / d, (hi - o) / d
    t0 = np.maximum(np.minimum(ta, tb).max(1), 0)
    t1 = np.maximum(ta, tb).min(1)
    return np.maximum(t1 - t0, 0)


@pytest.mark.parametrize("direction", [(0, 0, 1), (0.3, 0.5, 1.0)])
def test_homogeneous_slab_closed_form(renderer, direction):
    """A slab of homogeneous medium (crop box) seen orthographically: alpha = 1 - exp(-tau L)."""
    vol = _homogeneous()
    a0 = 0.08  # opacity of one voxel
    tf = {"points": [{"x": 0.0, "rgba": [1, 0.5, 0.25, a0]}, {"x": 1.0, "rgba": [1, 0.5, 0.25, a0]}],
          "domain": [0, 1]}
    c = Camera(position=tuple(60 * np.asarray(direction) / np.linalg.norm(direction)), target=(0, 0, 0),
               up=(0, 1, 0), projection="orthographic", height=40)
    crop = {"min": [0.0, 0.0, 0.3], "max": [1.0, 1.0, 0.7]}
    sc = Scene.from_json({"tf": tf, "render": {"crop": crop, "ert": 0.0, "step": 0.75}}, default_camera=c)
    img = renderer.render(sc, vol, W, H)
    o, d = c.rays(W, H)
    half = vol.extent / 2
    L = _chord(o, d, np.array([-half[0], -half[1], -half[2] + 0.3 * 2 * half[2]]),
               np.array([half[0], half[1], -half[2] + 0.7 * 2 * half[2]])).reshape(H, W)
    tau = -math.log(1 - a0)
    expect = 1 - np.exp(-tau * L)
    assert expect.max() > 0.5
    np.testing.assert_allclose(img[..., 3], expect, atol=2e-5)
    np.testing.assert_allclose(img[..., 1], 0.5 * expect, atol=2e-5)


def test_homogeneous_sphere_closed_form(renderer):
    """A homogeneous ball (distance field + step TF), orthographic: alpha = 1 - exp(-tau 2 sqrt(R^2 - rho^2))."""
    n, R = 41, 14.0
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
    c = (n - 1) / 2
    dist = np.sqrt((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2).astype(np.float32)
    vol = Volume(dist, name="distance")
    a0 = 0.1
    tf = {"points": [{"x": 0.0, "rgba": [1, 1, 1, a0]}, {"x": R, "rgba": [1, 1, 1, a0]},
                     {"x": R + 1e-3, "rgba": [1, 1, 1, 0]}, {"x": 40.0, "rgba": [1, 1, 1, 0]}], "domain": [0, 40]}
    cm = Camera(position=(0, 0, 80), target=(0, 0, 0), up=(0, 1, 0), projection="orthographic", height=36)
    step = 1 / 16
    sc = Scene.from_json({"tf": tf, "render": {"step": step, "ert": 0.0, "skip_empty": True}}, default_camera=cm)
    img = renderer.render(sc, vol, W, H)
    o, _ = cm.rays(W, H)
    rho2 = (o[:, 0] ** 2 + o[:, 1] ** 2).reshape(H, W)
    L = 2 * np.sqrt(np.maximum(R * R - rho2, 0))
    tau = -math.log(1 - a0)
    expect = 1 - np.exp(-tau * L)
    err = np.abs(img[..., 3] - expect)
    # Point samples find each boundary crossing to within one step: |error| <= 2 tau step.
    # Near the silhouette the chord is ill-conditioned (dL/dR -> inf) and trilinear
    # reconstruction of the distance field (error ~0.03 voxel in R) dominates, so the bound
    # is asserted inside 0.9 R and only the mean over the whole image.
    inner = rho2 < (0.9 * R) ** 2
    assert err[inner].max() <= 2 * tau * step + 2e-3, err[inner].max()
    assert err.mean() < 2e-3


def test_alpha_to_one_stays_finite(renderer):
    vol = ball()
    tf = {"points": [{"x": 0.0, "rgba": [1, 1, 1, 1.0]}, {"x": 1.0, "rgba": [1, 0, 0, 1.0]}], "domain": [0, 1]}
    for comp in ("extinction", "alpha_corrected", "alpha_first_order"):
        sc = scene(vol, tf, compositing=comp, step=0.05)
        img = renderer.render(sc, vol, W, H)
        assert np.isfinite(img).all()
        ref = render_reference(sc, vol, W, H)
        assert error_metrics(img, ref)["max_abs"] < 2e-3
        opaque = ref[..., 3] > 0.999
        assert opaque.sum() > 100 and img[..., 3][opaque].min() > 0.998


@pytest.mark.parametrize("step", [0.02, 16.0])
def test_extreme_steps(renderer, step):
    vol = ball()
    sc = scene(vol, ramp_tf(0.0, 1.0), step=step)
    img = renderer.render(sc, vol, 32, 32)
    ref = render_reference(sc, vol, 32, 32)
    assert np.isfinite(img).all()
    assert error_metrics(img, ref)["max_abs"] < 3e-3


def test_constant_and_empty_volumes(renderer):
    const = _homogeneous(n=16)
    sc = scene(const, ramp_tf(0.0, 1.0))
    img = renderer.render(sc, const, 32, 32)
    assert np.isfinite(img).all()
    np.testing.assert_allclose(img, render_reference(sc, const, 32, 32), atol=2e-4)
    empty = Volume(np.zeros((16, 16, 16), np.float32))
    sc = scene(empty, {"points": [{"x": 0.0, "rgba": [1, 1, 1, 0]}, {"x": 0.2, "rgba": [1, 1, 1, 0]},
                                  {"x": 1.0, "rgba": [1, 1, 1, 1]}]})
    img = renderer.render(sc, empty, 32, 32)
    assert np.isfinite(img).all() and np.abs(img).max() == 0.0


def test_nan_and_inf_in_float_volume(renderer):
    data = ball().data.copy()
    data[5:9, 5:9, 5:9] = np.nan
    data[20, 20, 20] = np.inf
    data[21, 20, 20] = -np.inf
    vol = Volume(data)
    assert vol.nonfinite_replaced == 4 * 4 * 4 + 2
    assert np.isfinite(vol.data).all()
    img = renderer.render(scene(vol, ramp_tf(0.0, 1.0)), vol, 32, 32)
    assert np.isfinite(img).all()


@pytest.mark.parametrize("case", ["phantom", "constant", "axis-aligned", "odd-dims"])
def test_empty_space_skipping_is_exact(renderer, case):
    """Trimming rays to the bricks the TF does not make transparent changes no pixel.

    The constant and axis-aligned cases have rays leaving through faces that are also brick
    faces (where brick and box intersections differ by rounding), odd dims a partial last brick.
    """
    if case == "constant":
        vol = _homogeneous(n=16)
    elif case == "odd-dims":
        vol = Volume(make_synthetic({"kind": "phantom", "size": 64}).data[:37, 5:50, :61].copy(), spacing=(1, 1.3, 0.8))
    else:
        vol = make_synthetic({"kind": "phantom", "size": 64})
    lo, hi = vol.value_range
    if hi <= lo:
        tf = ramp_tf(0.0, 1.0)
    else:
        tf = {"points": [{"x": lo, "rgba": [0, 0, 0, 0]}, {"x": lo + 0.3 * (hi - lo), "rgba": [0, 0, 0, 0]},
                         {"x": lo + 0.35 * (hi - lo), "rgba": [1, 0.6, 0.2, 0.3]}, {"x": hi, "rgba": [1, 1, 1, 0.5]}]}
    cams = {"axis-aligned": Camera(position=(0, 0, 10), target=(0, 0, 0), projection="orthographic", height=2.5)}
    def render(skip):
        sc = Scene.from_json({"tf": tf, "render": {"skip_empty": skip, "ert": 0.0}},
                             default_camera=cams.get(case, cam(vol)))
        return renderer.render(sc, vol, W, H)
    a, b = render(True), render(False)
    assert a[..., 3].max() > 0.2
    np.testing.assert_allclose(a, b, atol=1e-5)


@pytest.mark.parametrize("planes", [[[1, 0, 0, 2.0]], [[1, 0, 0, 2.0], [0, -1, 1, 3.0]],
                                    [[1, 0, 0, 9.0]] * 6, [[1e-300, 0, 0, 2e-300]]])
def test_clip_planes_and_crop_match_reference(renderer, planes):
    """One plane is its own case: GL treats a 1-element uniform array as a plain vec4. A normal of
    1e-300 is valid and the same half-space as a unit one: it must not vanish in float32."""
    vol = ball()
    sc = scene(vol, ramp_tf(0.0, 1.0), clip_planes=planes,
               crop={"min": [0.1, 0.0, 0.2], "max": [1.0, 0.8, 1.0]})
    img = renderer.render(sc, vol, W, H)
    ref = render_reference(sc, vol, W, H)
    full = renderer.render(scene(vol, ramp_tf(0.0, 1.0)), vol, W, H)
    assert error_metrics(img, ref)["max_abs"] < 2e-3
    assert np.abs(img - full).max() > 0.05, "clipping must change the image"


def test_precomputed_gradients_close_to_on_the_fly(renderer):
    vol = ball(n=32)
    a = renderer.render(scene(vol, ramp_tf(0.0, 1.0), shading=True, gradients="on_the_fly"), vol, W, H)
    b = renderer.render(scene(vol, ramp_tf(0.0, 1.0), shading=True, gradients="precomputed"), vol, W, H)
    assert np.abs(a - b).max() > 0, "the two variants must both run"
    assert error_metrics(a, b)["rmse"] < 2e-2


def test_sixteen_bit_data_in_a_narrow_part_of_its_range(renderer):
    """12-bit CT in 16-bit storage, TF over 100 of 65535 values: R16 filtering keeps it exact."""
    base = ball(n=32).data
    vol = Volume((1000 + base * 100).astype(np.uint16), spacing=(0.7, 0.7, 2.0))
    tf = ramp_tf(1000.0, 1100.0)
    sc = scene(vol, tf, step=0.5)
    img = renderer.render(sc, vol, W, H)
    ref = render_reference(sc, vol, W, H)
    assert ref[..., 3].max() > 0.2
    m = error_metrics(img, ref)
    assert m["max_abs"] < 3e-3 and m["rmse"] < 2e-4, m


def test_high_frequency_tf(renderer):
    """A TF with ten narrow opacity spikes: GL matches the same-sample reference, and the
    error against the ground truth falls as the step shrinks (no aliasing floor)."""
    vol = ball(n=40)
    pts = [{"x": 0.0, "rgba": [0, 0, 0, 0]}]
    for i in range(10):
        c = 0.05 + 0.09 * i
        pts += [{"x": c - 0.01, "rgba": [1, 0.3 * (i % 3), 0.1 * i, 0]}, {"x": c, "rgba": [1, 0.3 * (i % 3), 0.1 * i, 0.6]},
                {"x": c + 0.01, "rgba": [1, 0.3 * (i % 3), 0.1 * i, 0]}]
    pts.append({"x": 1.0, "rgba": [0, 0, 0, 0]})
    tf = {"points": pts, "domain": [0, 1]}
    same = scene(vol, tf, step=0.5, jitter=True)
    img = renderer.render(same, vol, W, H)
    assert error_metrics(img, render_reference(same, vol, W, H))["max_abs"] < 3e-3
    gt = render_reference(same, vol, W, H, step=1 / 16, jitter="midpoint")
    errs = [error_metrics(renderer.render(scene(vol, tf, step=s, jitter=False), vol, W, H), gt)["rmse"]
            for s in (2.0, 0.5, 0.125)]
    assert errs[0] > errs[1] > errs[2], errs
    assert errs[2] < 0.25 * errs[0]


THREE_LIGHTS = [
    # a red camera-space key light from the upper left, a green world-space point light, a blue rim light
    {"id": "key", "type": "directional", "space": "camera", "direction": [0.5, -0.6, -1.0], "color": [1.0, 0.3, 0.2],
     "intensity": 0.9},
    {"id": "bulb", "type": "point", "space": "world", "position": [30.0, 10.0, 40.0], "color": [0.2, 1.0, 0.3],
     "intensity": 0.7},
    {"id": "rim", "type": "directional", "space": "world", "direction": [-1.0, 0.2, 0.3], "color": [0.3, 0.4, 1.0],
     "intensity": 1.2},
]


def _lit(vol, step=0.5, **render):
    render = {"shading": True, "step": step, "ert": 0.0, **render}
    return Scene.from_json({"tf": ramp_tf(0.0, 1.0), "render": render, "lights": THREE_LIGHTS},
                           default_camera=cam(vol))


@pytest.mark.parametrize("gradients", ["on_the_fly", "precomputed"])
def test_three_coloured_lights_match_the_reference(renderer, gradients):
    """Blinn–Phong summed over a camera-space, a point and a world light: GL = float64, same samples."""
    vol = ball(n=32)
    sc = _lit(vol, gradients=gradients, jitter=True, seed=5)
    img = renderer.render(sc, vol, W, H)
    ref = render_reference(sc, vol, W, H)
    m = error_metrics(img, ref)
    assert m["max_abs"] < 5e-3 and m["rmse"] < 3e-4, m
    # The lights' colours show: the headlight-only image differs by far more than the error.
    head = Scene.from_json({"tf": ramp_tf(0.0, 1.0), "render": {"shading": True, "ert": 0.0, "gradients": gradients}},
                           default_camera=cam(vol))
    assert np.abs(render_reference(head, vol, W, H) - ref).max() > 0.1


def test_slicing_shades_with_the_same_lights(renderer):
    vol = ball(n=32)
    sc = _lit(vol, step=0.25, renderer="slicing", jitter=False, gradients="on_the_fly")
    img = renderer.render(sc, vol, W, H)
    gt = render_reference(sc, vol, W, H, step=1 / 8, jitter="midpoint")
    m = error_metrics(img, gt)
    assert m["rmse"] < 2e-4 and m["max_abs"] < 3e-3, m   # measured 1.6e-5 and 2.5e-4


def test_a_light_edit_changes_the_image(renderer):
    vol = ball(n=32)
    sc = _lit(vol)
    base = renderer.render(sc, vol, W, H)
    lights = sc.to_json()["lights"]
    edits = {"colour": ("key", "color", [0.0, 0.0, 1.0]), "move": ("bulb", "position", [-30.0, -10.0, 40.0]),
             "intensity": ("rim", "intensity", 0.0)}
    for what, (lid, key, value) in edits.items():
        changed = [dict(lt, **({key: value} if lt["id"] == lid else {})) for lt in lights]
        other = Scene.from_json({**sc.to_json(), "lights": changed})
        img = renderer.render(other, vol, W, H)
        assert np.abs(img - base).max() > 0.02, what
        np.testing.assert_allclose(img, render_reference(other, vol, W, H), atol=5e-3)
