"""Transfer functions: LUT sampling, the thesis's basis functions (Eqs. 3.20–3.23), JSON form, presets, errors."""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

try:
    import volserve  # noqa: F401
except ImportError:  # not installed: run from the checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "server"))

from volserve.tf import (COLORMAPS, PRESETS, ControlPoint, DoubleGaussian, Gaussian, Ramp, RampGaussian, TFError,
                         TransferFunction, as_points, colormap, preset_for)


def points_tf(rows, **kw) -> TransferFunction:
    return TransferFunction(points=as_points(rows), **kw)


# -- control-point TFs ------------------------------------------------------------------------------------------

RGBA_POINTS = [(0, (0, 0, 0, 0)), (64, (1, 0, 0, 0.2)), (192, (0, 1, 0, 0.8)), (255, (0, 0, 1, 1))]


def test_lut_holds_control_points_at_their_entries():
    lut = points_tf(RGBA_POINTS, domain=(0, 255)).lut(256)  # entry i <-> value i
    assert lut.shape == (256, 4) and lut.dtype == np.float32
    for x, rgba in RGBA_POINTS:
        np.testing.assert_allclose(lut[x], rgba, atol=1e-7)


def test_lut_interpolates_linearly_between_points():
    lut = points_tf(RGBA_POINTS, domain=(0, 255)).lut(256)
    np.testing.assert_allclose(lut[128], (0.5, 0.5, 0, 0.5), atol=1e-7)
    t = (100 - 64) / 128
    np.testing.assert_allclose(lut[100], (1 - t, t, 0, 0.2 + t * 0.6), atol=1e-6)


def test_lut_sampling_convention_off_integer_domain():
    # Entry i is the TF at lo + i·(hi − lo)/(n − 1): here 10, 12.5, 15, 17.5, 20.
    tf = points_tf([(10, (0, 0, 0, 0)), (20, (1, 1, 1, 1))], domain=(10, 20))
    np.testing.assert_allclose(tf.lut(5)[:, 3], [0, 0.25, 0.5, 0.75, 1.0], atol=1e-7)
    np.testing.assert_allclose(tf.lut(5), tf.evaluate(np.linspace(10, 20, 5)), atol=1e-7)


def test_lut_is_constant_beyond_the_end_points():
    lut = points_tf([(50, (0.2, 0.3, 0.4, 0.1)), (200, (0.9, 0.8, 0.7, 0.6))], domain=(0, 255)).lut(256)
    np.testing.assert_allclose(lut[:51], np.tile([0.2, 0.3, 0.4, 0.1], (51, 1)), atol=1e-7)
    np.testing.assert_allclose(lut[200:], np.tile([0.9, 0.8, 0.7, 0.6], (56, 1)), atol=1e-7)


def test_single_point_is_constant():
    tf = points_tf([(3, (0.1, 0.2, 0.3, 0.4))], domain=(0, 10))
    np.testing.assert_allclose(tf.lut(16), np.tile([0.1, 0.2, 0.3, 0.4], (16, 1)), atol=1e-7)


def test_equal_x_makes_a_right_continuous_step():
    tf = points_tf([(0, (0, 0, 0, 0)), (5, (0, 0, 0, 0.1)), (5, (1, 1, 1, 0.9)), (10, (1, 1, 1, 0.9))])
    np.testing.assert_allclose(tf.evaluate([4.999999, 5.0, 7.0])[:, 3], [0.1, 0.9, 0.9], atol=1e-5)


def test_opacity_scale_multiplies_then_clamps():
    base = [(0, (1, 1, 1, 0.5)), (1, (1, 1, 1, 0.5))]
    assert points_tf(base, domain=(0, 1), opacity_scale=0.5).lut(4)[0, 3] == pytest.approx(0.25)
    assert points_tf(base, domain=(0, 1), opacity_scale=3.0).lut(4)[0, 3] == pytest.approx(1.0)
    assert points_tf(base, domain=(0, 1), opacity_scale=3.0).lut(4)[0, 0] == pytest.approx(1.0)  # colour untouched


def test_points_are_sorted_and_errors_name_the_sent_index():
    tf = TransferFunction.from_json({"points": [{"x": 9, "rgba": [1, 1, 1, 1]}, {"x": 1, "rgba": [0, 0, 0, 0]}]})
    assert [p.x for p in tf.points] == [1.0, 9.0]
    with pytest.raises(TFError) as e:
        TransferFunction.from_json({"points": [{"x": 9, "rgba": [1, 1, 1, 1]}, {"x": 1, "rgba": [0, 0, 0, 2]}]})
    assert e.value.path == "/points/1/rgba/3"


def test_domain_resolution():
    tf = points_tf(RGBA_POINTS)
    with pytest.raises(TFError) as e:
        tf.lut()
    assert e.value.path == "/domain"
    assert tf.resolved((0.0, 255.0)).domain == (0.0, 255.0)
    assert tf.resolved((7.0, 7.0)).domain == (6.5, 7.5)  # constant volume: a unit-wide domain around it
    fixed = replace(tf, domain=(0.0, 100.0))
    assert fixed.resolved((0.0, 255.0)) is fixed


# -- basis functions (thesis Eqs. 3.20–3.23) ------------------------------------------------------------------

def test_gaussian_eq_3_20():
    g = Gaussian(mu=0.5, sigma=0.2, a=0.8, b=0.1)
    # x = µ + σ: a·e^(−1) + b; x = µ: a + b; x = µ − 2σ: a·e^(−4) + b.
    np.testing.assert_allclose(g([0.7, 0.5, 0.1]), [0.8 * math.exp(-1) + 0.1, 0.9, 0.8 * math.exp(-4) + 0.1],
                               rtol=1e-14)


def test_ramp_eq_3_21():
    r = Ramp(a=0.2, b=0.6, c=0.1, m=2.0)
    # x < a: c; a <= x <= b: c + (x − a)m; x > b: c + (b − a)m.
    np.testing.assert_allclose(r([0.0, 0.1, 0.2, 0.4, 0.6, 0.9]), [0.1, 0.1, 0.1, 0.5, 0.9, 0.9], rtol=1e-14)
    falling = Ramp(a=0.3, b=0.5, c=1.0, m=-5.0)
    np.testing.assert_allclose(falling([0.0, 0.4, 1.0]), [1.0, 0.5, 0.0], atol=1e-14)
    assert Ramp(a=0.2, b=0.7).m == pytest.approx(2.0)  # default: rises by 1 between a and b


def test_double_gaussian_eq_3_22_and_ramp_gaussian_eq_3_23():
    g1, g2 = Gaussian(0.2, 0.1, 0.5), Gaussian(0.8, 0.05, 0.9)
    x = np.array([0.2, 0.5, 0.8, 0.85])
    np.testing.assert_allclose(DoubleGaussian(g1, g2)(x), np.maximum(g1(x), g2(x)), rtol=1e-15)
    np.testing.assert_allclose(DoubleGaussian(g1, g2)([0.2, 0.8]), [0.5, 0.9], rtol=1e-6)
    r = Ramp(0.4, 0.9, 0.0, 1.0)
    np.testing.assert_allclose(RampGaussian(r, g1)([0.2, 0.5, 0.9]), [0.5, max(0.1, 0.5 * math.exp(-9)), 0.5],
                               rtol=1e-12)


def test_basis_tf_lut_clamps_opacity_and_uses_the_colormap():
    basis = Ramp(a=0.0, b=1.0, c=-0.5, m=3.0)  # f runs from −0.5 to 2.5: clamped to [0, 1]
    tf = TransferFunction(basis=basis, colormap="viridis", domain=(100.0, 200.0))
    lut = tf.lut(11)
    t = np.linspace(0, 1, 11)
    np.testing.assert_allclose(lut[:, 3], np.clip(-0.5 + 3 * t, 0, 1), atol=1e-7)
    np.testing.assert_allclose(lut[0, :3], np.array([0x44, 0x01, 0x54]) / 255, atol=1e-7)
    np.testing.assert_allclose(lut[-1, :3], np.array([0xfd, 0xe7, 0x25]) / 255, atol=1e-7)
    np.testing.assert_allclose(lut[:, :3], colormap("viridis")(t), atol=1e-7)
    # The basis lives on the normalised domain: the Gaussian at µ = 0.25 peaks at value 125.
    peak = TransferFunction(basis=Gaussian(0.25, 0.1), domain=(100.0, 200.0)).evaluate([125.0, 135.0])
    np.testing.assert_allclose(peak[:, 3], [1.0, math.exp(-1)], rtol=1e-12)
    assert TransferFunction(basis=Gaussian(0.25, 0.1)).colormap == "grayscale"


# -- JSON ----------------------------------------------------------------------------------------------------------

ROUND_TRIP = [
    points_tf(RGBA_POINTS, domain=(0, 255)),
    points_tf([(-3.5, (0.1, 0.2, 0.3, 0.4))], opacity_scale=2.0),
    TransferFunction(basis=Gaussian(0.4, 0.1, 0.7, 0.05), colormap="magma"),
    TransferFunction(basis=Ramp(0.1, 0.9, 0.0, 0.5), colormap="bone", domain=(-1.0, 1.0)),
    TransferFunction(basis=DoubleGaussian(Gaussian(0.2, 0.1), Gaussian(0.7, 0.05, 0.5)), colormap="hot"),
    TransferFunction(basis=RampGaussian(Ramp(0.5, 1.0), Gaussian(0.2, 0.03)), colormap="cool-warm",
                     opacity_scale=0.25),
]


@pytest.mark.parametrize("tf", ROUND_TRIP, ids=lambda tf: tf.basis.kind if tf.basis else "points")
def test_json_round_trip(tf):
    assert TransferFunction.from_json(tf.to_json()) == tf
    assert TransferFunction.from_json(tf.to_json()).to_json() == tf.to_json()


def test_to_json_writes_the_normalised_form():
    sent = {"points": [{"x": 255, "rgba": [1, 1, 1, 1]}, {"x": 0, "rgba": [0, 0, 0, 0]}], "domain": [0, 255]}
    assert TransferFunction.from_json(sent).to_json() == {
        "points": [{"x": 0.0, "rgba": [0.0, 0.0, 0.0, 0.0]}, {"x": 255.0, "rgba": [1.0, 1.0, 1.0, 1.0]}],
        "domain": [0.0, 255.0], "opacity_scale": 1.0}
    sent = {"basis": {"kind": "ramp_gaussian", "ramp": {"a": 0.5, "b": 1}, "gaussian": {"mu": 0.2, "sigma": 0.1}},
            "domain": None}
    assert TransferFunction.from_json(sent).to_json() == {
        "basis": {"kind": "ramp_gaussian", "ramp": {"a": 0.5, "b": 1.0, "c": 0.0, "m": 2.0},
                  "gaussian": {"mu": 0.2, "sigma": 0.1, "a": 1.0, "b": 0.0}},
        "colormap": "grayscale", "opacity_scale": 1.0}


def test_preset_in_json_is_overridden_by_given_keys():
    bone = TransferFunction.from_json(PRESETS["ct-bone"].tf)
    assert TransferFunction.from_json({"preset": "ct-bone"}) == bone
    assert TransferFunction.from_json({"preset": "ct-bone", "opacity_scale": 0.5}) == replace(bone, opacity_scale=0.5)
    switched = TransferFunction.from_json({"preset": "ct-bone", "basis": {"kind": "gaussian", "mu": 0.3, "sigma": 0.1}})
    assert switched.basis == Gaussian(0.3, 0.1) and switched.points == [] and switched.domain == bone.domain
    to_points = TransferFunction.from_json({"preset": "gaussian-viridis", "points": [{"x": 1, "rgba": [1, 0, 0, 1]}]})
    assert to_points.basis is None and to_points.colormap is None


@pytest.mark.parametrize("bad, path", [
    ([], ""),
    ({}, "/points"),
    ({"points": []}, "/points"),
    ({"points": {"x": 0}}, "/points"),
    ({"points": [{"x": 0, "rgba": [0, 0, 0, 0]}, {"x": 1, "rgba": [0, 0, 0, 0]}, {"x": 2, "rgba": [0, 0, 0]}]},
     "/points/2/rgba"),
    ({"points": [{"x": 0, "rgba": [0, 0, 0, 0]}, {"x": 1, "rgba": [0, 0, 0, 1.5]}]}, "/points/1/rgba/3"),
    ({"points": [{"x": 0, "rgba": [-0.1, 0, 0, 0]}]}, "/points/0/rgba/0"),
    ({"points": [{"x": 0, "rgba": [True, 0, 0, 0]}]}, "/points/0/rgba/0"),
    ({"points": [{"x": "1", "rgba": [0, 0, 0, 0]}]}, "/points/0/x"),
    ({"points": [{"x": float("nan"), "rgba": [0, 0, 0, 0]}]}, "/points/0/x"),
    ({"points": [{"rgba": [0, 0, 0, 0]}]}, "/points/0/x"),
    ({"points": [{"x": 0, "rgba": [0, 0, 0, 0], "w": 1}]}, "/points/0/w"),
    ({"points": [{"x": 0, "rgba": [0, 0, 0, 0]}], "opactiy_scale": 1}, "/opactiy_scale"),
    ({"points": [{"x": 0, "rgba": [0, 0, 0, 0]}], "a/b~": 1}, "/a~1b~0"),
    ({"points": [{"x": 0, "rgba": [0, 0, 0, 0]}], "opacity_scale": -1}, "/opacity_scale"),
    ({"points": [{"x": 0, "rgba": [0, 0, 0, 0]}], "opacity_scale": float("inf")}, "/opacity_scale"),
    ({"points": [{"x": 0, "rgba": [0, 0, 0, 0]}], "domain": [5, 5]}, "/domain"),
    ({"points": [{"x": 0, "rgba": [0, 0, 0, 0]}], "domain": [0, "a"]}, "/domain/1"),
    ({"points": [{"x": 0, "rgba": [0, 0, 0, 0]}], "domain": [0]}, "/domain"),
    ({"points": [{"x": 0, "rgba": [0, 0, 0, 0]}], "colormap": "viridis"}, "/colormap"),
    ({"points": [{"x": 0, "rgba": [0, 0, 0, 0]}], "basis": {"kind": "gaussian", "mu": 0, "sigma": 1}}, "/basis"),
    ({"basis": {"kind": "sigmoid"}}, "/basis/kind"),
    ({"basis": {"mu": 0.5}}, "/basis/kind"),
    ({"basis": {"kind": "gaussian", "mu": 0.5, "sigma": 0}}, "/basis/sigma"),
    ({"basis": {"kind": "gaussian", "mu": 0.5}}, "/basis/sigma"),
    ({"basis": {"kind": "gaussian", "mu": 0.5, "sigma": 0.1, "height": 1}}, "/basis/height"),
    ({"basis": {"kind": "ramp", "a": 0.5, "b": 0.5}}, "/basis/m"),
    ({"basis": {"kind": "double_gaussian", "g1": {"mu": 0.1, "sigma": 0.1}, "g2": {"sigma": 0.1}}}, "/basis/g2/mu"),
    ({"basis": {"kind": "double_gaussian", "g1": {"mu": 0.1, "sigma": -1}, "g2": {"mu": 0.1, "sigma": 0.1}}},
     "/basis/g1/sigma"),
    ({"basis": {"kind": "ramp_gaussian", "ramp": {"a": 0.6, "b": 0.2}, "gaussian": {"mu": 0.1, "sigma": 0.1}}},
     "/basis/ramp/b"),
    ({"basis": {"kind": "gaussian", "mu": 0.5, "sigma": 0.1}, "colormap": "jet"}, "/colormap"),
    ({"preset": "no-such-preset"}, "/preset"),
    ({"preset": "ct-bone", "points": [{"x": 0, "rgba": [0, 0, 0, 9]}]}, "/points/0/rgba/3"),
])
def test_bad_json_names_the_offending_field(bad, path):
    with pytest.raises(TFError) as e:
        TransferFunction.from_json(bad)
    assert e.value.path == path, str(e.value)
    assert str(e.value).startswith(path or "/")


# -- presets and colormaps ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(PRESETS))
def test_presets_build_luts(name):
    preset = preset_for(name)
    assert preset.name == name and preset.description
    tf = TransferFunction.from_json(preset.tf)
    assert tf.to_json() == preset.tf  # stored normalised
    lut = tf.resolved((0.0, 4095.0)).lut(256)
    assert lut.shape == (256, 4) and np.all(np.isfinite(lut)) and lut.min() >= 0 and lut.max() <= 1
    assert lut[:, 3].max() > 0 and lut[0, 3] < lut[:, 3].max()  # something is visible, and not everything
    assert preset.render["compositing"] in {"extinction", "alpha", "mip", "minip", "average"}
    assert preset.to_json()["tf"] == preset.tf


def test_ct_presets_are_in_hounsfield_units_and_hide_air():
    for name in ("ct-bone", "ct-soft-tissue"):
        tf = TransferFunction.from_json(preset_for(name).tf)
        assert tf.domain == (-1024.0, 3071.0)
        assert tf.evaluate([-1000.0])[0, 3] == 0.0  # air
    bone = TransferFunction.from_json(preset_for("ct-bone").tf)
    assert bone.evaluate([40.0])[0, 3] == 0.0 and bone.evaluate([1000.0])[0, 3] > 0.5  # tissue hidden, bone shown
    assert preset_for("mip-grayscale").render["compositing"] == "mip"
    with pytest.raises(TFError):
        preset_for("nope")


@pytest.mark.parametrize("name", list(COLORMAPS))
def test_colormaps_interpolate_their_tables(name):
    cmap = colormap(name)
    t = np.linspace(0, 1, 257)
    rgb = cmap(t)
    assert rgb.shape == (257, 3) and rgb.min() >= 0 and rgb.max() <= 1
    np.testing.assert_allclose(cmap([0.0, 1.0]), [cmap.stops[0][1], cmap.stops[-1][1]])
    np.testing.assert_allclose(cmap([-1.0, 2.0]), cmap([0.0, 1.0]))  # clamped
    (p0, c0), (p1, c1) = cmap.stops[:2]
    np.testing.assert_allclose(cmap([(p0 + p1) / 2])[0], (np.array(c0) + np.array(c1)) / 2, atol=1e-12)


def test_control_point_validation_outside_json():
    with pytest.raises(TFError) as e:
        ControlPoint(0.0, (0, 0, 0))  # type: ignore[arg-type]
    assert e.value.path == "/rgba"
    with pytest.raises(TFError) as e:
        as_points([(0, (0, 0, 0, 0)), (1, (0, 2, 0, 0))])
    assert e.value.path == "/points/1/rgba/1"
