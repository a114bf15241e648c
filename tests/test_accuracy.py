"""Issue 9's accuracy fixes, each a case that failed before it (error figures that tell the truth).

Sample placement (midpoints: order 2), the exact TF in the reference and the renderer's
table sized by the data, ground truth converged per scene, RMSE over covered pixels, far
cameras, LUT coordinates far from zero, and what the alpha forms mean.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from volserve.render.camera import Camera, framing_camera
from volserve.render.reference import converged_reference, error_metrics, render_reference
from volserve.render.scene import Scene, SceneError
from volserve.render.transfer import exact_classification, table_layout, tf_table
from volserve.tf import TransferFunction
from volserve.volume import Volume

W = H = 32


def _ball(n=33, scale=1.0, offset=0.0, dtype="f4") -> Volume:
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
    c = (n - 1) / 2
    r = np.sqrt((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2) / c
    v = np.clip(1 - r, 0, 1) * scale + offset
    return Volume((np.round(v) if dtype != "f4" else v).astype(dtype), name="ball")


def _z_ramp(n=41) -> Volume:
    """Values linear in z: along z every ray sees a linear ramp, reproduced exactly by trilinear filtering."""
    z = np.linspace(0.0, 1.0, n)[:, None, None] * np.ones((1, n, n))
    return Volume(z.astype(np.float32), name="zramp")


def _tau_ramp_tf(k=0.25, points=65) -> dict:
    """tau*D0 = k v (a linear tau ramp), colour red rising with v: alpha = 1 - exp(-k v) at many points."""
    xs = np.linspace(0.0, 1.0, points)
    return {"points": [{"x": float(x), "rgba": [float(x), 0.5, 1.0 - float(x), float(1 - math.exp(-k * x))]}
                       for x in xs], "domain": [0.0, 1.0]}


def _axis_camera(distance=60.0, height=30.0) -> Camera:
    return Camera(position=(0.0, 0.0, distance), target=(0.0, 0.0, 0.0), projection="orthographic", height=height)


def _order(steps, errs) -> float:
    return float(np.polyfit(np.log(steps), np.log(errs), 1)[0])


# -- sample placement ------------------------------------------------------------------------------------------

def test_midpoint_samples_converge_with_order_two(renderer):
    """A linear tau ramp with a colour ramp: midpoint samples are second order, segment starts were first."""
    vol = _z_ramp()
    cam = _axis_camera()
    tf = _tau_ramp_tf()

    def sc(step):
        return Scene.from_json({"tf": tf, "render": {"step": step, "jitter": False, "ert": 0.0}}, default_camera=cam)
    truth = render_reference(sc(1.0), vol, 8, 8, step=1 / 64, jitter="midpoint")
    assert truth[..., 3].max() > 0.5
    steps = [4.0, 2.0, 1.0]
    gl = [error_metrics(renderer.render(sc(s), vol, 8, 8), truth)["max_abs"] for s in steps]
    ref = [error_metrics(render_reference(sc(s), vol, 8, 8), truth)["max_abs"] for s in steps]
    # measured: GL order 2.0 (segment starts gave 1.0), reference order 2.0
    assert _order(steps, gl) > 1.8, gl
    assert _order(steps, ref) > 1.9, ref
    assert gl[-1] < 1e-3, gl      # measured 5.2e-4 at step 1


def test_partial_last_segment_samples_its_midpoint(renderer):
    """Chords that are no multiple of the step: the short last segment is sampled at its own
    midpoint, so convergence stays second order (the sample clamped to the chord's end was not)."""
    vol = _z_ramp()
    cam = _axis_camera()
    tf = _tau_ramp_tf()

    def sc(step):
        return Scene.from_json({"tf": tf, "render": {"step": step, "jitter": False, "ert": 0.0,
                                                      "crop": {"min": [0, 0, 0], "max": [1, 1, 0.9]}}},
                               default_camera=cam)
    truth = render_reference(sc(1.0), vol, 4, 4, step=1 / 64, jitter="midpoint")
    steps = [2.9, 1.45, 0.725]           # 36-voxel chord: 12.4, 24.8 and 49.7 segments
    gl = [error_metrics(renderer.render(sc(s), vol, 4, 4), truth)["max_abs"] for s in steps]
    ref = [error_metrics(render_reference(sc(s), vol, 4, 4), truth)["max_abs"] for s in steps]
    assert _order(steps, gl) > 1.8, gl
    assert _order(steps, ref) > 1.8, ref


# -- the TF: exact in the reference, a table sized by the data in the renderer --------------------------------

def _peak_tf(level: float, width: float, hi: float) -> dict:
    return {"points": [{"x": 0.0, "rgba": [1, 1, 1, 0]}, {"x": level - width, "rgba": [1, 1, 1, 0]},
                       {"x": level, "rgba": [1, 0.5, 0.2, 0.8]}, {"x": level + width, "rgba": [1, 1, 1, 0]},
                       {"x": hi, "rgba": [1, 1, 1, 0]}], "domain": [0.0, hi]}


def test_reference_classifies_with_the_tf_itself():
    tf = TransferFunction.from_json(_peak_tf(11001.0, 1.0, 22526.0))
    v = np.array([11000.0, 11000.5, 11001.0, 11001.25, 11002.0, -5.0, 30000.0])
    rgb, tau = exact_classification(tf, (0.0, 22526.0), v)
    ev = tf.evaluate(np.clip(v, 0, 22526))
    np.testing.assert_allclose(rgb, ev[:, :3])
    np.testing.assert_allclose(tau, -np.log1p(-ev[:, 3]))
    assert tau[2] == pytest.approx(-math.log(0.2))


def test_a_one_level_tf_peak_on_sixteen_bit_data_survives(renderer):
    """Walnut-like u16 data (0..22526), a TF peak +-1 level wide: a slab of the peak value has the
    closed-form opacity 1 - (1 - 0.8)^(L/D0) in the reference and in GL (a 4096-entry table lost it)."""
    n = 17
    data = np.full((n, n, n), 11001, np.uint16)
    data[0, 0, 0], data[-1, -1, -1] = 0, 22526          # the value range of walnut
    vol = Volume(data, name="walnut-like")
    tf = _peak_tf(11001.0, 1.0, 22526.0)
    cam = _axis_camera(height=4.0)
    crop = {"min": [0.25, 0.25, 0.25], "max": [0.75, 0.75, 0.75]}   # away from the two corner voxels
    sc = Scene.from_json({"tf": tf, "render": {"step": 0.5, "jitter": False, "ert": 0.0, "crop": crop,
                                                "skip_empty": False}}, default_camera=cam)
    L = 0.5 * (n - 1)
    expect = 1 - 0.2 ** L
    ref = render_reference(sc, vol, 8, 8)
    img = renderer.render(sc, vol, 8, 8)
    np.testing.assert_allclose(ref[..., 3], expect, atol=1e-9)
    np.testing.assert_allclose(img[..., 3], expect, atol=1e-4)
    layout = table_layout(sc.tf, vol.value_range, "u2")
    assert layout.entries == 22527 and layout.max_error < 1e-6    # one entry per level


def test_gl_matches_the_exact_reference_on_narrow_tf_features(renderer):
    """Smooth u16 ball over 0..22526 with a +-3-level peak: GL (per-level table) equals the exact reference."""
    vol = _ball(scale=22526.0, dtype="u2")
    tf = _peak_tf(15000.0, 3.0, 22526.0)
    sc = Scene.from_json({"tf": tf, "render": {"step": 0.5, "jitter": True, "seed": 2, "ert": 0.0}},
                         default_camera=framing_camera(vol.extent))
    ref = render_reference(sc, vol, W, H)
    m = error_metrics(renderer.render(sc, vol, W, H), ref)
    assert ref[..., 3].max() > 0.03
    assert m["max_abs"] < 3e-3, m   # measured 1.2e-3; the 4096-entry table: +31 % opacity on the peak
    # The old table (4096 entries over the domain) against the exact TF, the error it hid:
    old = tf_table(sc.tf, vol, n=4096)
    assert old.max_error > 0.2 and tf_table(sc.tf, vol).max_error < 1e-6


@pytest.mark.parametrize("dtype,vrange,tf_pts", [
    ("u1", (0, 255), [(0, 0), (63.75, 0), (153, 0.1), (255, 0.4)]),
    ("f4", (0, 1), [(0, 0), (0.25, 0), (0.6, 0.1), (1.0, 0.4)]),
    ("u2", (0, 4095), [(0, 0), (1000.3, 0), (1000.6, 0.9), (1001, 0), (4095, 0)]),
])
def test_the_stated_table_error_bounds_the_actual_error(dtype, vrange, tf_pts):
    from volserve.render.transfer import MAX_ENTRIES, TABLE_TOLERANCE, table_for
    tf = TransferFunction.from_json({"points": [{"x": x, "rgba": [0.5, 0.6, 0.7, a]} for x, a in tf_pts]})
    t = table_for(tf, vrange, dtype)
    v = np.random.default_rng(1).uniform(*vrange, 200_000)
    lo, hi = t.domain
    u = np.clip((v - lo) / (hi - lo) * (t.entries - 1), 0, t.entries - 1)
    i = np.minimum(np.floor(u).astype(int), t.entries - 2)
    f = (u - i)[:, None]
    lerp = t.rgba[i] * (1 - f) + t.rgba[i + 1] * f
    rgb, tau = exact_classification(tf, vrange, v)
    a = -np.expm1(-tau)
    actual = max(np.abs(lerp[:, 3] - a).max(), np.abs(lerp[:, :3] * lerp[:, 3:] - rgb * a[:, None]).max())
    assert actual <= t.max_error + 1e-7, (actual, t.max_error)
    # within the tolerance, or refined up to the size cap (then the error is stated, not hidden)
    assert t.max_error <= TABLE_TOLERANCE or 2 * t.entries > MAX_ENTRIES, (t.max_error, t.entries)


def test_sixteen_bit_filtering_beats_eight_bit_on_llvmpipe(renderer, monkeypatch):
    """The R16 claim, measured: 8-bit data uploaded as R8 (8-bit filter weights on llvmpipe) against R16,
    a TF spike +-1 level wide. Asserted as a ratio only where the GL is llvmpipe (where it was measured)."""
    import moderngl

    from volserve.render import volume_texture
    vol = _ball(n=24, scale=255.0, dtype="u1")
    tf = _peak_tf(128.0, 1.0, 255.0)
    sc = Scene.from_json({"tf": tf, "render": {"step": 0.5, "jitter": False, "ert": 0.0}},
                         default_camera=framing_camera(vol.extent))
    ref = render_reference(sc, vol, W, H)
    r16 = error_metrics(renderer.render(sc, vol, W, H), ref)["max_abs"]
    assert r16 < 2e-3

    def upload_r8(ctx, volume):
        b = volume_texture.texel_offset("u1", volume.value_range)
        tex = ctx.texture3d(volume.dims, 1, (volume.data.astype(np.int16) - int(b)).astype(np.uint8).tobytes(),
                            dtype="f1")
        tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        tex.repeat_x = tex.repeat_y = tex.repeat_z = False
        return tex
    from volserve.render.renderer import Renderer
    r8_renderer = Renderer(renderer.ctx)
    monkeypatch.setattr(volume_texture, "upload_volume", upload_r8)
    r8 = error_metrics(r8_renderer.render(sc, vol, W, H), ref)["max_abs"]
    if "llvmpipe" in renderer.ctx.info["GL_RENDERER"]:
        assert r8 > 20 * r16, (r8, r16)   # measured on llvmpipe: R8 0.36, R16 2e-4


# -- ground truth, covered pixels --------------------------------------------------------------------------------

def test_ground_truth_halves_the_step_until_converged(renderer):
    """A step-edge TF: the fixed 1/8-voxel truth was not converged for the error measured at step 0.5."""
    vol = _ball(n=33)
    tf = {"points": [{"x": 0.0, "rgba": [1, 1, 1, 0]}, {"x": 0.5, "rgba": [1, 1, 1, 0]},
                     {"x": 0.5, "rgba": [1, 0.6, 0.2, 0.3]}, {"x": 1.0, "rgba": [1, 0.6, 0.2, 0.3]}]}
    sc = Scene.from_json({"tf": tf, "render": {"step": 0.5, "jitter": False, "ert": 0.0}},
                         default_camera=framing_camera(vol.extent))
    img = renderer.render(sc, vol, W, H)
    fine = render_reference(sc, vol, W, H, step=1 / 128, jitter="midpoint")
    measured = error_metrics(img, fine)["rmse_covered"]
    eighth = render_reference(sc, vol, W, H, step=1 / 8, jitter="midpoint")
    assert error_metrics(eighth, fine)["rmse_covered"] > 0.1 * measured     # 1/8 is not converged here
    gt, info = converged_reference(sc, vol, W, H, measured=measured, start=0.25, finest=1 / 128)
    assert info["converged"] and info["gt_step"] < 1 / 8 and info["gt_change"] < 0.1 * measured
    assert error_metrics(gt, fine)["rmse_covered"] < 0.1 * measured


def test_rmse_over_covered_pixels():
    ref = np.zeros((10, 10, 4))
    img = np.zeros((10, 10, 4))
    ref[:1, :, :] = 0.5                    # 10 % of the pixels carry content
    img[:1, :, :] = 0.52
    m = error_metrics(img, ref)
    assert m["covered"] == pytest.approx(0.1)
    assert m["rmse_covered"] == pytest.approx(0.02)
    assert m["rmse"] == pytest.approx(0.02 * math.sqrt(0.1))
    img[5, 5, 3] = 0.01                    # a pixel covered in the image only counts too
    assert error_metrics(img, ref)["covered"] == pytest.approx(0.11)


# -- far cameras and LUT coordinates ------------------------------------------------------------------------------

@pytest.mark.parametrize("distance", [1e4, 1e5, 1e7])
def test_far_orthographic_camera_stays_accurate(renderer, distance):
    """Telephoto framing: GL's ray parameter was float32 from the eye (0.32 error at 1e7)."""
    vol = _ball()
    d = np.array([0.3, 0.4, 1.0]) / np.linalg.norm([0.3, 0.4, 1.0])
    cam = Camera(position=tuple(d * distance), target=(0, 0, 0), projection="orthographic", height=36.0)
    tf = {"points": [{"x": 0.0, "rgba": [0.1, 0.2, 0.9, 0.0]}, {"x": 0.5, "rgba": [1.0, 0.6, 0.2, 0.2]},
                     {"x": 1.0, "rgba": [1, 1, 1, 0.4]}], "domain": [0, 1]}
    sc = Scene.from_json({"tf": tf, "render": {"step": 0.5, "jitter": True, "seed": 1, "ert": 0.0}},
                         default_camera=cam)
    ref = render_reference(sc, vol, W, H)
    m = error_metrics(renderer.render(sc, vol, W, H), ref)
    assert ref[..., 3].max() > 0.3
    assert m["max_abs"] < 2e-3, m


def test_far_perspective_camera_marches_from_the_box_entry(renderer):
    """A narrow perspective view from 1e4 away: sample positions from the entry point, not from the eye."""
    vol = _ball()
    cam = framing_camera(vol.extent, fov=0.2)
    assert np.linalg.norm(cam.position) > 1e4
    tf = {"points": [{"x": 0.0, "rgba": [0.1, 0.2, 0.9, 0.0]}, {"x": 1.0, "rgba": [1, 1, 1, 0.4]}], "domain": [0, 1]}
    sc = Scene.from_json({"tf": tf, "render": {"step": 0.5, "jitter": False, "ert": 0.0}}, default_camera=cam)
    m = error_metrics(renderer.render(sc, vol, W, H), render_reference(sc, vol, W, H))
    assert m["max_abs"] < 2e-3, m


@pytest.mark.parametrize("case", ["u16-65000", "float-1e6"])
def test_lut_coordinate_of_a_narrow_domain_far_from_zero(renderer, case):
    """(s - s_lo) scale instead of s scale + offset: u16 65000..65003 (6.8e-3 before), floats 1e6..1e6+1 (3.6e-2)."""
    if case == "u16-65000":
        vol = _ball(scale=3.0, offset=65000.0, dtype="u2")
        lo = 65000.0
        hi = 65003.0
    else:
        vol = _ball(scale=1.0, offset=1e6, dtype="f4")
        lo, hi = 1e6, 1e6 + 1.0
    tf = {"points": [{"x": lo, "rgba": [0.1, 0.2, 0.9, 0.0]}, {"x": lo + 0.5 * (hi - lo), "rgba": [1, 0.6, 0.2, 0.3]},
                     {"x": hi, "rgba": [1, 1, 1, 0.5]}], "domain": [lo, hi]}
    sc = Scene.from_json({"tf": tf, "render": {"step": 0.5, "jitter": False, "ert": 0.0}},
                         default_camera=framing_camera(vol.extent))
    ref = render_reference(sc, vol, W, H)
    m = error_metrics(renderer.render(sc, vol, W, H), ref)
    assert ref[..., 3].max() > 0.3
    assert m["max_abs"] < 1e-3, m


# -- what the alpha forms mean ------------------------------------------------------------------------------------

@pytest.mark.parametrize("step", [0.25, 1.0, 2.0])
def test_corrected_alpha_is_the_extinction_integral_first_order_is_not(renderer, step):
    """A slab of TF opacity 0.7 per voxel: corrected alpha and extinction give 1 - 0.3^(L/D0) at every
    step; first-order alpha (tau dt, Eq. 2.25) over-estimates: 1.00 at step 1 for a one-voxel slab."""
    n = 33
    vol = Volume(np.full((n, n, n), 0.5, np.float32), name="const")
    tf = {"points": [{"x": 0.0, "rgba": [1, 0.5, 0.25, 0.7]}, {"x": 1.0, "rgba": [1, 0.5, 0.25, 0.7]}],
          "domain": [0, 1]}
    crop = {"min": [0.0, 0.0, 0.5 - 0.5 / (n - 1)], "max": [1.0, 1.0, 0.5 + 0.5 / (n - 1)]}   # one voxel thick
    cam = _axis_camera(height=20.0)
    out = {}
    for comp in ("extinction", "alpha_corrected", "alpha_first_order"):
        sc = Scene.from_json({"tf": tf, "render": {"compositing": comp, "step": step, "jitter": False, "ert": 0.0,
                                                    "crop": crop}}, default_camera=cam)
        img = renderer.render(sc, vol, 8, 8)
        np.testing.assert_allclose(img, render_reference(sc, vol, 8, 8), atol=2e-5)
        out[comp] = float(img[4, 4, 3])
    assert out["extinction"] == pytest.approx(0.7, abs=1e-5)
    assert out["alpha_corrected"] == pytest.approx(0.7, abs=1e-5)
    first = 1 - (1 - min(-math.log(0.3) * step, 1.0)) ** (1 / step)
    assert out["alpha_first_order"] == pytest.approx(first, abs=1e-5)
    assert out["alpha_first_order"] > 0.75


def test_the_old_alpha_name_is_refused_with_the_new_one():
    with pytest.raises(SceneError) as e:
        Scene.from_json({"render": {"compositing": "alpha"}})
    assert e.value.path == "/render/compositing" and "alpha_first_order" in str(e.value)
