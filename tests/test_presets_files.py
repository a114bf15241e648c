"""TF files (tf/files.py, tf/paraview.py, tf/slicer.py) on hand-made files, through tf.import / tf.export.

Each reader is checked against the function the file describes, evaluated independently here
(numpy interpolation of the file's nodes, vtkPiecewiseFunction's step for sharpness 1,
Moreland's cool-warm middle grey); each writer by reading its output back.
"""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest

from session_helpers import open_session

from volserve.net.errors import InvalidParams
from volserve.tf import TransferFunction
from volserve.tf.files import control_points, export_tf, import_tf

# Slicer's documented example (.vp of the Volume Rendering module docs), a CT preset in HU.
VP = """1
1
0.9
0.1
0.2
10
14 -3024 0 -86.9767 0 45.3791 0.169643 139.919 0.589286 347.907 0.607143 1224.16 0.607143 3071 0.616071
4 0 1 255 1
28 -3024 0 0 0 -86.9767 0 0.25098 1 45.3791 1 0 0 139.919 1 0.894893 0.894893 347.907 1 1 0.25098 1224.16 1 1 1 3071 0.827451 0.658824 1
"""

PV_RGB = json.dumps([{"Name": "two ramps", "ColorSpace": "RGB",
                      "RGBPoints": [0, 0, 0, 0, 100, 1, 0.5, 0, 200, 1, 1, 1],
                      "Points": [0, 0, 0.5, 0, 50, 0.2, 0.5, 0, 200, 0.8, 0.5, 0]}])
PV_COOLWARM = json.dumps({"Name": "Cool to Warm", "ColorSpace": "Diverging",
                          "RGBPoints": [-1, 0.231373, 0.298039, 0.752941, 0, 0.865003, 0.865003, 0.865003,
                                        1, 0.705882, 0.0156863, 0.14902]})


def tf_at(tf_json: dict, x):
    return TransferFunction.from_json(tf_json).evaluate(np.asarray(x, dtype=float))


def call(tmp_path, method, params, volume=None):
    (tmp_path / "data").mkdir(exist_ok=True)

    async def go():
        async with open_session(tmp_path / "data", tmp_path / "state") as s:
            if volume is not None:
                vol = await s.call("volume.open", {"synthetic": volume})
                params["volume"] = vol["id"]
            return await s.call(method, params)
    return asyncio.run(go())


def test_slicer_vp_reads_as_the_functions_it_describes(tmp_path):
    got = call(tmp_path, "tf.import", {"text": VP})
    assert got["format"] == "slicer"
    assert got["render"] == {"compositing": "extinction", "shading": True,
                             "material": {"diffuse": 0.9, "ambient": 0.1, "specular": 0.2, "shininess": 10.0}}
    op = np.array([-3024, 0, -86.9767, 0, 45.3791, 0.169643, 139.919, 0.589286, 347.907, 0.607143,
                   1224.16, 0.607143, 3071, 0.616071]).reshape(-1, 2)
    col = np.array(VP.splitlines()[8].split()[1:], dtype=float).reshape(-1, 4)
    xs = np.linspace(-3024, 3071, 777)
    rgba = tf_at(got["tf"], xs)
    np.testing.assert_allclose(rgba[:, 3], np.interp(xs, op[:, 0], op[:, 1]), atol=1e-6)
    for k in range(3):
        np.testing.assert_allclose(rgba[:, k], np.interp(xs, col[:, 0], col[:, k + 1]), atol=1e-6)
    assert got["notes"] == []                            # gradient opacity 1 everywhere: nothing left out


def test_slicer_vp_errors_name_the_line(tmp_path):
    bad = VP.replace("14 -3024", "13 -3024")
    with pytest.raises(InvalidParams) as e:
        call(tmp_path, "tf.import", {"text": bad, "format": "slicer"})
    assert e.value.data["path"] == "/params/text" and "line 7 (scalar opacity)" in e.value.message
    with pytest.raises(InvalidParams) as e:
        call(tmp_path, "tf.import", {"text": "1\n1\n0.9\n", "format": "slicer"})
    assert "9 lines" in e.value.message


def test_slicer_gradient_opacity_becomes_the_tfs_second_curve():
    text = VP.replace("4 0 1 255 1", "4 0 0 90 1")
    got = import_tf(text)
    assert got["tf"]["gradient_opacity"] == {"points": [[0.0, 0.0], [90.0, 1.0]], "enabled": True}
    assert any("taken as per world length" in n for n in got["notes"])
    # VTK measures |gradient| per mean voxel spacing: with the volume's spacing it is converted.
    got = import_tf(text, spacing=(0.5, 0.5, 2.0))
    assert got["tf"]["gradient_opacity"]["points"] == [[0.0, 0.0], [90.0, 1.0]]
    assert any("mean spacing 1" in n for n in got["notes"])
    got = import_tf(text, spacing=(0.5, 0.5, 0.5))
    assert got["tf"]["gradient_opacity"]["points"] == [[0.0, 0.0], [180.0, 1.0]]
    # An all-ones row is no curve at all.
    assert "gradient_opacity" not in import_tf(VP)["tf"]


def test_paraview_rgb_preset_is_exact():
    got = import_tf(PV_RGB)
    assert got["format"] == "paraview" and got["name"] == "two ramps"
    xs = np.linspace(-10, 210, 500)
    rgba = tf_at(got["tf"], xs)
    np.testing.assert_allclose(rgba[:, 3], np.interp(xs, [0, 50, 200], [0, 0.2, 0.8]), atol=1e-6)
    np.testing.assert_allclose(rgba[:, 1], np.interp(xs, [0, 100, 200], [0, 0.5, 1]), atol=1e-6)
    assert [p["x"] for p in got["tf"]["points"]] == [0.0, 50.0, 100.0, 200.0]


def test_paraview_diverging_preset_rescaled_to_the_volume(tmp_path):
    got = call(tmp_path, "tf.import", {"text": PV_COOLWARM}, volume={"kind": "ramp", "size": 8})
    lo, hi = 0.0, 1.0
    xs = [p["x"] for p in got["tf"]["points"]]
    assert min(xs) == pytest.approx(lo) and max(xs) == pytest.approx(hi)
    assert any("rescaled" in n for n in got["notes"]) and any("ramp from 0 to 1" in n for n in got["notes"])
    mid = tf_at(got["tf"], 0.5)
    np.testing.assert_allclose(mid[:3], [0.865003] * 3, atol=2e-3)     # Moreland's white point
    quarter = tf_at(got["tf"], 0.25)[:3]
    assert quarter[2] > quarter[0]                                     # still on the cool side, not an RGB blend
    assert abs(quarter[1] - 0.5 * (0.298039 + 0.865003)) > 0.02 or abs(quarter[0] - 0.548) > 0.02


def test_paraview_sharpness_one_is_a_step_at_the_midpoint():
    step = json.dumps([{"Name": "s", "RGBPoints": [0, 1, 1, 1, 1, 1, 1, 1], "Points": [0, 0, 0.5, 1.0, 1, 1, 0.5, 0]}])
    got = import_tf(step, rescale=False)
    a = tf_at(got["tf"], [0.1, 0.3, 0.55, 0.9])[:, 3]
    np.testing.assert_allclose(a, [0, 0, 1, 1], atol=1e-6)


def test_round_trips(tmp_path):
    basis = {"basis": {"kind": "gaussian", "mu": 0.4, "sigma": 0.08, "a": 0.7, "b": 0.0}, "colormap": "viridis",
             "domain": [0.0, 255.0], "opacity_scale": 1.0}
    points = import_tf(PV_RGB)["tf"]
    # volserve: the TF itself, basis and all, with the render options a file carries.
    out = export_tf(basis, "volserve", render={"shading": True, "step": 0.5, "compositing": "extinction"}, name="my tf")
    assert out["filename"] == "my_tf.vstf.json"
    back = import_tf(out["text"])
    assert back["tf"] == TransferFunction.from_json(basis).to_json() and back["render"] == {"shading": True,
                                                                                             "compositing": "extinction"}
    # ParaView and Slicer: a points TF exactly.
    for fmt in ("paraview", "slicer"):
        text = export_tf(points, fmt, render={"shading": False, "material": {"ambient": 0.3, "diffuse": 0.6,
                                                                             "specular": 0.1, "shininess": 20.0}})["text"]
        again = import_tf(text, rescale=False)
        assert again["format"] == fmt
        assert again["tf"]["points"] == points["points"], fmt
    vp = import_tf(export_tf(points, "slicer", render={"shading": False, "material": {"ambient": 0.3, "diffuse": 0.6,
                                                                                      "specular": 0.1, "shininess": 20.0}})["text"])
    assert vp["render"]["shading"] is False and vp["render"]["material"] == {"diffuse": 0.6, "ambient": 0.3,
                                                                             "specular": 0.1, "shininess": 20.0}
    # A basis TF becomes at most 64 points within 0.002 of it.
    tf = TransferFunction.from_json(basis)
    pts = control_points(tf)
    assert len(pts) <= 64
    xs = np.linspace(0, 255, 2001)
    approx = np.stack([np.interp(xs, [p[0] for p in pts], [p[1][k] for p in pts]) for k in range(4)], axis=1)
    assert np.abs(approx - tf.evaluate(xs)).max() <= 0.0021
    pv = import_tf(export_tf(basis, "paraview")["text"], rescale=False)
    assert np.abs(tf_at(pv["tf"], xs) - tf.evaluate(xs)).max() <= 0.0021


def test_export_needs_a_range_for_a_tf_without_domain(tmp_path):
    tf = {"basis": {"kind": "ramp", "a": 0.2, "b": 1.0}, "colormap": "grayscale"}
    with pytest.raises(InvalidParams) as e:
        call(tmp_path, "tf.export", {"tf": tf, "format": "paraview"})
    assert e.value.data["path"] == "/params/tf/domain"
    out = call(tmp_path, "tf.export", {"tf": tf, "format": "paraview"}, volume={"kind": "ramp", "size": 8})
    rgb = json.loads(out["text"])[0]["RGBPoints"]
    assert rgb[0] == pytest.approx(0.0) and rgb[-4] == pytest.approx(1.0)      # the volume's value range
    assert out["filename"].endswith(".json") and out["points"] >= 2


@pytest.mark.parametrize("text", ["hello", "{\"a\": 1}", "[1, 2, 3]", "{not json"])
def test_unreadable_files(tmp_path, text):
    with pytest.raises(InvalidParams) as e:
        call(tmp_path, "tf.import", {"text": text})
    assert e.value.data["path"] == "/params/text"
