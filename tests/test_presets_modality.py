"""tf/modality.py and the preset library: CT in Hounsfield units or not, and which presets fit.

The heuristic is checked on hand-made volumes whose answer is known (an HU head phantom, the
same phantom shifted by +1024 like cthead, noise without peaks, DICOM series whose tags
decide) and on the shared cthead; ``tf.presets {volume}`` must offer cthead no HU preset.
"""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from hu_phantom import hu_head
from session_helpers import open_session
from test_readers import write_dicom_series

from volserve.tf import TransferFunction
from volserve.tf.modality import classify, fits, from_values
from volserve.tf.presets import GROUPS, PRESETS
from volserve.volume import Volume
from volserve.volume.description import describe_volume, numpy_histogram_counts


def judge(data: np.ndarray, source: str | None = None) -> dict:
    vol = Volume(data)
    return classify(vol.value_range, numpy_histogram_counts(vol), source)


def test_an_hu_head_is_ct_in_hounsfield_units():
    m = judge(hu_head())
    assert m["kind"] == "ct_hu" and m["hounsfield"] and m["rule"] == "values"
    assert any("air" in e and "with a histogram peak" in e for e in m["evidence"])


def test_the_same_head_stored_as_hu_plus_1024_is_not():
    """cthead's convention: air at ≈ 0, soft tissue at ≈ 1050 — HU presets would show skin."""
    m = judge(hu_head(offset=1024).clip(0, None).astype(np.uint16))
    assert m["kind"] == "unknown" and not m["hounsfield"]
    assert "minimum 0 is above -900" in m["evidence"][0]


def test_noise_spanning_the_hu_range_without_peaks_is_not():
    flat = np.random.default_rng(0).uniform(-1024, 3000, (32, 32, 32)).astype(np.int16)
    m = judge(flat)
    assert not m["hounsfield"] and m["evidence"][-1].endswith("do not look like Hounsfield units")


def test_no_bone_means_no_hu():
    m = from_values((-1000.0, 150.0), np.ones(256))
    assert not m["hounsfield"] and "maximum 150" in m["evidence"][0]


def test_cthead_is_not_hounsfield(datasets_dir):
    from volserve.volume.readers import open_volume
    vol = open_volume(datasets_dir / "cthead.nrrd")
    info = describe_volume(vol, numpy_histogram_counts(vol))["info"]
    assert info["modality"]["hounsfield"] is False and info["modality"]["kind"] == "unknown"


def _ct_series(tmp_path, data, *, modality="CT", intercept=None):
    write_dicom_series(tmp_path, data, slope=None if intercept is None else 1.0, intercept=intercept)
    import pydicom
    for f in tmp_path.glob("*.dcm"):
        ds = pydicom.dcmread(str(f))
        ds.Modality = modality
        ds.save_as(str(f))
    return tmp_path


def test_dicom_tags_decide_first(tmp_path):
    stored = (hu_head(32) + 1024).clip(0, None).astype(np.uint16)   # raw detector values, rescale -1024
    ct = _ct_series(tmp_path / "ct", stored, intercept=-1024.0)
    mr = _ct_series(tmp_path / "mr", hu_head(32).astype(np.int16), modality="MR")   # HU-looking MR: tags win
    raw = _ct_series(tmp_path / "raw", stored)                                       # CT without rescale
    from volserve.volume.readers import open_volume
    out = {}
    for name, folder in (("ct", ct), ("mr", mr), ("raw", raw)):
        vol = open_volume(folder)
        out[name] = classify(vol.value_range, numpy_histogram_counts(vol), vol.source)
    assert out["ct"]["kind"] == "ct_hu" and out["ct"]["rule"] == "dicom"
    assert "RescaleIntercept is -1024" in out["ct"]["evidence"][1]
    assert out["mr"] == {"kind": "mr", "hounsfield": False, "rule": "dicom", "evidence": ["DICOM Modality is MR, not CT"]}
    assert out["raw"]["rule"] == "values" and not out["raw"]["hounsfield"]
    assert out["raw"]["evidence"][0].startswith("DICOM Modality is CT without a Hounsfield rescale")


def test_the_library():
    assert 25 <= len(PRESETS) <= 32
    groups = {g: [p for p in PRESETS.values() if p.group == g] for g in GROUPS}
    assert len(groups["CT"]) >= 12 and len(groups["MR"]) >= 5 and len(groups["Generic"]) >= 8
    assert list(PRESETS) == [p.name for g in GROUPS for p in groups[g]]      # listed by group
    for p in PRESETS.values():
        tf = TransferFunction.from_json(p.tf).resolved((0.0, 1.0))
        lo, hi = tf.domain
        rgba = tf.evaluate(np.linspace(lo, hi, 512))
        assert np.isfinite(rgba).all() and rgba[:, 3].max() > 0, p.name
        assert (p.modality == "ct_hu") == (p.group == "CT"), p.name
        assert (p.tf.get("domain") is not None) == (p.group == "CT"), p.name   # only CT is in absolute units
        assert p.description and p.render.get("compositing"), p.name


@pytest.mark.parametrize("hu,expect_ct", [(True, True), (False, False)])
def test_fits(hu, expect_ct):
    modality = {"kind": "ct_hu" if hu else "unknown", "hounsfield": hu, "rule": "values", "evidence": []}
    assert fits("ct_hu", modality)[0] is expect_ct
    assert fits("mr", modality)[0] is not expect_ct
    assert fits("any", modality) == (True, "")
    assert "Hounsfield" in fits("ct_hu" if not hu else "mr", modality)[1]


def test_tf_presets_for_a_volume_offers_cthead_no_hu_preset(tmp_path, datasets_dir):
    async def go():
        async with open_session(datasets_dir, tmp_path / "state") as s:
            head = await s.call("volume.open", {"path": "cthead.nrrd"})
            listed = (await s.call("tf.presets", {"volume": head["id"]}))["presets"]
            plain = (await s.call("tf.presets", {}))["presets"]
            return head["info"]["modality"], listed, plain
    modality, listed, plain = asyncio.run(go())
    assert modality["hounsfield"] is False
    fitting = [p["name"] for p in listed if p["fits"]]
    assert fitting and not [n for n in fitting if PRESETS[n].modality == "ct_hu"]
    assert all("Hounsfield" in p["why"] for p in listed if not p["fits"])
    assert all("fits" not in p for p in plain) and [p["name"] for p in plain] == list(PRESETS)


def test_tf_presets_for_an_uploaded_hu_volume(tmp_path):
    (tmp_path / "data").mkdir()
    np.save(tmp_path / "data" / "head.npy", hu_head())

    async def go():
        async with open_session(tmp_path / "data", tmp_path / "state") as s:
            vol = await s.call("volume.open", {"path": "head.npy"})
            return vol["info"]["modality"], (await s.call("tf.presets", {"volume": vol["id"]}))["presets"]
    modality, listed = asyncio.run(go())
    assert modality["kind"] == "ct_hu"
    assert {p["name"] for p in listed if p["fits"]} == {n for n, p in PRESETS.items() if p.modality != "mr"}
