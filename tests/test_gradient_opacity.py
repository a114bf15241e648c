"""Gradient opacity (the TF's second curve): model, closed forms, GL against the reference, refusals, reactivity."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from volserve.render.camera import Camera, framing_camera
from volserve.render.plan import VolumeMeta, make_plan
from volserve.render.reference import error_metrics, render_reference
from volserve.render.scene import Scene, SceneError
from volserve.tf import GradientOpacity, TFError, TransferFunction
from volserve.tf.files import export_tf, import_tf
from volserve.volume import Volume

W = H = 48
A0 = 0.3                     # TF opacity per reference step, everywhere
COLOUR = [1.0, 0.5, 0.25]
SPACING = (0.5, 1.0, 1.0)    # D0 = 0.5; gradient units are data per world length, not per voxel
K = 3.0                      # data units per voxel along x: |grad v| = K / 0.5 = 6 per world unit
GO = {"points": [[0.0, 0.0], [12.0, 0.6]]}   # f(6) = 0.3
F0 = 0.3
CROP = {"min": [0.1, 0.0, 0.3], "max": [0.9, 1.0, 0.55]}   # x: >= 1 voxel from the faces; z: 8 world units


def ramp(dtype="f4", k=K) -> Volume:
    """v = k * i along x: a constant gradient k / spacing_x known without any code under test."""
    n = 33
    v = np.broadcast_to(np.arange(n, dtype=np.float64) * k, (n, n, n))
    return Volume(np.ascontiguousarray(v).astype(dtype), spacing=SPACING, name="ramp")


def flat_tf(hi, gradient=GO):
    tf = {"points": [{"x": 0.0, "rgba": [*COLOUR, A0]}, {"x": hi, "rgba": [*COLOUR, A0]}], "domain": [0.0, hi]}
    if gradient is not None:
        tf["gradient_opacity"] = gradient
    return tf


def ortho() -> Camera:
    return Camera(position=(0, 0, 60), target=(0, 0, 0), up=(0, 1, 0), projection="orthographic", height=40)


def slab_scene(tf, **render):
    opts = {"crop": CROP, "ert": 0.0, "step": 2.0, "jitter": False, **render}
    return Scene.from_json({"tf": tf, "render": opts}, default_camera=ortho())


def covered(img):
    return img[..., 3] > 1e-3


# -- model ------------------------------------------------------------------------------------------------

def test_model_normalises_sorts_and_round_trips():
    tf = TransferFunction.from_json({**flat_tf(1.0), "gradient_opacity": {"points": [[10, 1], [0, 0]]}})
    assert tf.gradient_opacity.points == ((0.0, 0.0), (10.0, 1.0))
    assert TransferFunction.from_json(tf.to_json()) == tf
    assert tf.to_json()["gradient_opacity"] == {"points": [[0.0, 0.0], [10.0, 1.0]], "enabled": True}
    np.testing.assert_allclose(tf.gradient_opacity.factor([-1, 0, 2.5, 10, 99]), [0, 0, 0.25, 1, 1])
    # A step (equal magnitudes) is right-continuous, as the TF's points are.
    step = GradientOpacity(((5.0, 0.0), (5.0, 1.0)))
    np.testing.assert_allclose(step.factor([4.999, 5.0, 6.0]), [0, 1, 1])


@pytest.mark.parametrize("go,active", [(None, False), ({"points": [[0, 1], [9, 1]]}, False),
                                       ({"points": [[0, 0]], "enabled": False}, False), ({"points": [[0, 0.5]]}, True)])
def test_active_only_when_it_changes_something(go, active):
    assert TransferFunction.from_json(flat_tf(1.0, go)).gradient_active is active


@pytest.mark.parametrize("go,path", [
    ({"points": [[0, 0], [1, 1], [2, 1.5]]}, "/gradient_opacity/points/2/1"),
    ({"points": [[-1, 0]]}, "/gradient_opacity/points/0/0"),
    ({"points": [[0, 0, 1]]}, "/gradient_opacity/points/0"),
    ({"points": [[0, "a"]]}, "/gradient_opacity/points/0/1"),
    ({"points": []}, "/gradient_opacity/points"),
    ({"points": [[i, 1] for i in range(33)]}, "/gradient_opacity/points"),
    ({"points": [[0, 0]], "enabled": 1}, "/gradient_opacity/enabled"),
    ({"points": [[0, 0]], "scale": 1}, "/gradient_opacity/scale"),
    ({}, "/gradient_opacity/points"),
    ([[0, 0]], "/gradient_opacity"),
])
def test_bad_curves_name_the_field(go, path):
    with pytest.raises(TFError) as e:
        TransferFunction.from_json(flat_tf(1.0, go))
    assert e.value.path == path


# -- closed form ------------------------------------------------------------------------------------------

def test_reference_matches_the_closed_form():
    """Uniform tau scaled by f(g0): the slab's alpha is 1 - exp(-f tau L), colour C times it (no shared code)."""
    vol = ramp()
    ref = render_reference(slab_scene(flat_tf(200.0)), vol, W, H)
    tau = -math.log(1 - A0) / min(SPACING)
    expect = 1 - math.exp(-F0 * tau * 8.0)
    cov = covered(ref)
    assert cov.sum() > 300
    np.testing.assert_allclose(ref[cov][:, 3], expect, rtol=1e-9)
    np.testing.assert_allclose(ref[cov][:, :3], np.outer(np.full(cov.sum(), expect), COLOUR), rtol=1e-9)


def _alternatives(step_world=1.0, length=8.0):
    """What a renderer would show that ignored the factor, or applied it to each step's alpha."""
    tau = -math.log(1 - A0) / min(SPACING)
    n = round(length / step_world)
    ignored = 1 - math.exp(-tau * length)
    on_alpha = 1 - (1 - F0 * (1 - math.exp(-tau * step_world))) ** n
    return ignored, on_alpha


@pytest.mark.parametrize("renderer_name", ["raycast", "slicing"])
@pytest.mark.parametrize("gradients", ["on_the_fly", "precomputed"])
@pytest.mark.parametrize("dtype,k", [("f4", K), ("u2", 100.0), ("u1", 7.0)])
def test_gl_matches_the_reference_on_the_ramp(renderer, renderer_name, gradients, dtype, k):
    vol = ramp(dtype, k)
    g0 = k / SPACING[0]
    # The same f(g0) = 0.3 whatever the data's scale: the curve is in the data's own units.
    go = {"points": [[0.0, 0.0], [2 * g0, 0.6]]}
    sc = slab_scene(flat_tf(32 * k, go), renderer=renderer_name, gradients=gradients)
    img = renderer.render(sc, vol, W, H)
    ref = render_reference(sc, vol, W, H)
    cov = covered(ref)
    rmse = error_metrics(img, ref)["rmse_covered"]
    ignored, on_alpha = _alternatives()
    expect = ref[cov][:, 3].mean()
    # Tolerance 1e-4: ignoring the factor misses by > 0.17, scaling alpha instead of tau by 0.085.
    assert abs(expect - ignored) > 0.1 and abs(expect - on_alpha) > 0.05
    assert rmse < 1e-4, rmse


def test_a_flat_ramp_interior_needs_the_factor(renderer):
    """Sanity of the tolerance above: the same GL frame without gradient opacity is far from the reference."""
    vol = ramp()
    img = renderer.render(slab_scene(flat_tf(200.0, None)), vol, W, H)
    ref = render_reference(slab_scene(flat_tf(200.0)), vol, W, H)
    assert error_metrics(img, ref)["rmse_covered"] > 0.1


# -- a shell ------------------------------------------------------------------------------------------------

def shell_ball(n=41) -> Volume:
    """A ball of constant value 1 inside a 4-voxel soft shell: flat interior, steep boundary."""
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
    c = (n - 1) / 2
    r = np.sqrt((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2)
    return Volume(np.clip((15.0 - r) / 4.0, 0.0, 1.0).astype(np.float32), name="shell")


SHELL_TF = {"points": [{"x": 0.0, "rgba": [0.9, 0.6, 0.3, 0.0]}, {"x": 0.05, "rgba": [0.9, 0.6, 0.3, 0.08]},
                       {"x": 1.0, "rgba": [0.9, 0.6, 0.3, 0.08]}], "domain": [0.0, 1.0]}


@pytest.mark.parametrize("renderer_name,shading", [("raycast", False), ("raycast", True), ("slicing", True)])
def test_gradient_opacity_hides_the_flat_interior(renderer, renderer_name, shading):
    vol = shell_ball()
    cam = framing_camera(vol.extent, projection="perspective", direction=(0.3, 0.4, 1.0))
    render = {"renderer": renderer_name, "step": 0.5, "ert": 0.0, "shading": shading, "gradients": "on_the_fly"}
    # |grad v| is 0 inside, 0.25 per unit in the shell: keep only the shell.
    tf = {**SHELL_TF, "gradient_opacity": {"points": [[0.0, 0.0], [0.1, 0.0], [0.2, 1.0]]}}
    plain = Scene.from_json({"tf": SHELL_TF, "render": render}, default_camera=cam)
    hidden = Scene.from_json({"tf": tf, "render": render}, default_camera=cam)
    img = renderer.render(hidden, vol, W, H)
    ref = render_reference(hidden, vol, W, H)
    ref_plain = render_reference(plain, vol, W, H)
    centre = (slice(H // 2 - 2, H // 2 + 2), slice(W // 2 - 2, W // 2 + 2))
    # The interior hidden: the centre keeps only the two shell crossings; the rim is hardly changed.
    assert ref[centre][..., 3].mean() < 0.75 * ref_plain[centre][..., 3].mean()
    m = error_metrics(img, ref)
    assert m["rmse_covered"] < 2e-3, m
    assert error_metrics(ref_plain, ref)["rmse_covered"] > 20 * m["rmse_covered"]


# -- plans, refusals, reactivity --------------------------------------------------------------------------

def test_without_an_active_curve_the_plan_is_unchanged():
    vol = VolumeMeta.of(ramp())
    base = make_plan(slab_scene(flat_tf(200.0, None)), vol, 32, 32)
    for go in ({"points": [[0, 1], [50, 1]]}, {"points": [[0, 0]], "enabled": False}):
        p = make_plan(slab_scene(flat_tf(200.0, go)), vol, 32, 32)
        assert p.passes[0].defines == base.passes[0].defines
        assert p.kinds == base.kinds
        assert set(p.passes[0].uniforms) == set(base.passes[0].uniforms)
    on = make_plan(slab_scene(flat_tf(200.0), gradients="on_the_fly"), vol, 32, 32)
    assert dict(on.passes[0].defines)["GRADIENT_OPACITY"] == 32
    assert on.kinds == base.kinds      # on the fly: no gradient field built for it
    pre = make_plan(slab_scene(flat_tf(200.0), gradients="precomputed"), vol, 32, 32)
    assert "gradient_field" in pre.kinds


@pytest.mark.parametrize("render,lights,path", [
    ({"renderer": "splat_axis"}, None, "/render/renderer"),
    ({"renderer": "slice", "compositing": "average"}, None, "/render/renderer"),
    ({"compositing": "mip"}, None, "/render/compositing"),
    ({"shading": True, "illumination": {"model": "extinction"}}, None, "/render/illumination/model"),
    ({"shading": True, "output": "ao", "illumination": {"model": "extinction"}}, None, "/render/output"),
    ({"shading": True, "illumination": {"model": "phong_shadows"}},
     [{"type": "directional", "shadows": True}], "/lights/0/shadows"),
])
def test_renderers_and_caches_without_it_refuse(render, lights, path):
    tf = flat_tf(200.0)
    sc = Scene.from_json({"tf": tf}, default_camera=ortho())
    parts = {"render": render, **({"lights": lights} if lights else {})}
    with pytest.raises(SceneError) as e:
        sc.update(parts)
    assert e.value.path == path and "gradient" in str(e.value)
    # Setting the TF onto such a scene names the TF's field.
    other = Scene.from_json({"tf": flat_tf(200.0, None), **parts}, default_camera=ortho())
    with pytest.raises(SceneError) as e:
        other.update({"tf": tf})
    assert e.value.path == "/tf/gradient_opacity"
    # A disabled curve is no conflict.
    other.update({"tf": flat_tf(200.0, {**GO, "enabled": False})})


def test_phong_without_shadows_is_fine():
    sc = Scene.from_json({"tf": flat_tf(200.0), "render": {"shading": True, "illumination": {"model": "phong_shadows"}}},
                         default_camera=ortho())
    assert sc.tf.gradient_active


# -- files and tf.sample ------------------------------------------------------------------------------------

VP = "1\n1\n0.9\n0.1\n0.2\n10\n4 0 0 255 0.5\n6 0 0 40 0.25 120 1\n8 0 0 0 0 255 1 1 1\n"


def test_slicer_round_trip_keeps_the_curve_in_vtk_units():
    spacing = (0.5, 0.5, 0.5)                        # VTK's per-voxel |gradient| = ours x 0.5
    got = import_tf(VP, spacing=spacing)
    assert got["tf"]["gradient_opacity"]["points"] == [[0.0, 0.0], [80.0, 0.25], [240.0, 1.0]]
    out = export_tf(got["tf"], "slicer", spacing=spacing)
    assert out["text"].splitlines()[7] == "6 0 0 40 0.25 120 1"
    back = import_tf(out["text"], spacing=spacing)
    assert back["tf"] == got["tf"]
    # The volserve format keeps it exactly; ParaView's has no such curve and says so.
    assert import_tf(export_tf(got["tf"], "volserve")["text"])["tf"] == got["tf"]
    pv = export_tf(got["tf"], "paraview")
    assert "gradient" not in pv["text"].lower() and any("left out" in n for n in pv["notes"])
    assert "notes" not in export_tf(flat_tf(1.0, None), "paraview")


def test_slicer_curve_outside_its_range_names_line_8():
    with pytest.raises(TFError) as e:
        import_tf(VP.replace("6 0 0 40 0.25 120 1", "4 0 0 40 1.5"))
    assert e.value.path == "/line/8"


def test_sample_and_import_through_the_session(tmp_path):
    (tmp_path / "data").mkdir()
    tf = {**flat_tf(1.0, None), "domain": None, "gradient_opacity": {"points": [[0.0, 0.0], [0.05, 1.0]]}}

    async def go(s):
        vid = (await s.call("volume.open", {"synthetic": {"kind": "marschner_lobb"}}))["id"]
        info = await s.call("volume.info", {"id": vid})
        sample = await s.call("tf.sample", {"tf": tf, "volume": vid, "n": 64})
        plain = await s.call("tf.sample", {"tf": flat_tf(1.0, None), "n": 300})
        imported = await s.call("tf.import", {"text": VP, "volume": vid})
        exported = await s.call("tf.export", {"tf": imported["tf"], "format": "slicer", "volume": vid})
        return info, sample, plain, imported, exported
    info, sample, plain, imported, exported = asyncio.run(_in_session(tmp_path, go))
    grad = info["gradient"]
    assert 0 < grad["p50"] <= grad["p90"] <= grad["p99"] <= grad["max"] and grad["unit"] == "data units per world length"
    curve = sample["gradient_opacity"]
    assert curve["enabled"] and curve["volume"] == grad and len(curve["values"]) == 64
    assert curve["domain"] == [0.0, pytest.approx(1.25 * grad["p99"])]
    want = GradientOpacity(((0.0, 0.0), (0.05, 1.0))).factor(curve["values"])
    np.testing.assert_allclose(curve["factor"], want, atol=1e-6)
    # Without a curve: factor 1 over [0, 1], at most 256 samples.
    assert plain["gradient_opacity"]["factor"] == [1.0] * 256 and not plain["gradient_opacity"]["enabled"]
    unit = float(np.mean(info["spacing"]))
    assert imported["tf"]["gradient_opacity"]["points"][1] == [pytest.approx(40 / unit), 0.25]
    assert exported["text"].splitlines()[7] == "6 0 0 40 0.25 120 1"


async def _in_session(tmp_path, fn):
    from session_helpers import open_session
    async with open_session(tmp_path / "data", tmp_path / "state") as s:
        return await fn(s)
