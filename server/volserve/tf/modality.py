"""Is this volume CT in Hounsfield units? A documented heuristic, so presets are offered only where they fit.

HU presets place air at −1000, fat near −100, water at 0, soft tissue at 20–80 and bone
above 300. On data in other units they show the wrong tissue or nothing: cthead stores
air ≈ 0 and soft tissue ≈ 1050 (HU + 1024 without the DICOM rescale), and an HU bone preset
paints its skin and head holder. So ``volume.info.modality`` says what the server concluded
and why, and ``tf.presets {volume}`` marks each preset ``fits`` by it.

The rules, in order (the first that decides wins):

1. **DICOM tags** (a DICOM series, read from its first slice's header): ``Modality`` other
   than ``CT`` (MR, PT, US, …) → not HU. ``Modality`` CT with ``RescaleType`` HU, or a
   rescale intercept ≤ −500 (−1024 is usual) → HU. CT without a rescale (raw detector
   values) is judged by rule 2 like any other file.
2. **Values and histogram** (every format; the 256-bin histogram of ``volume.info``):
   HU when all of
   * the minimum is ≤ −900 (air at −1000, or padding at −1024/−2048/−3024 outside the field of view),
   * the maximum is ≥ 300 (there is bone or contrast) and ≤ 32767 (int16 storage),
   * among the voxels ≥ −1100 (padding excluded), at least 1 % lie in the air window
     [−1100, −850] and at least 5 % in the water/soft-tissue window [−200, 200], and each
     window holds a peak: a local maximum of the (3-bin smoothed) histogram at least 3× its
     median bin above −1100 (noise ripples on a flat histogram are no peaks).
3. Otherwise: not HU (``kind`` ``unknown``; the histogram TF of tf/auto.py is the first TF).

``kind`` is ``ct_hu`` (HU CT), ``mr`` (DICOM says MR), ``other`` (DICOM names another
modality) or ``unknown``; ``hounsfield`` is the boolean presets test; ``rule`` names the
rule that decided and ``evidence`` lists the facts in words, for people.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

#: Rule 2's thresholds (HU), named so the docstring and tests read the same numbers.
AIR_MIN = -900.0
BONE_MIN = 300.0
INT16_MAX = 32767.0
PADDING_BELOW = -1100.0
AIR_WINDOW = (-1100.0, -850.0)
SOFT_WINDOW = (-200.0, 200.0)
AIR_FRACTION = 0.01
SOFT_FRACTION = 0.05
#: A peak is a local maximum at least this many times the median bin above the padding.
PROMINENCE = 3.0
#: Rule 1: a rescale intercept at or below this is the CT convention (−1024 for 12-bit data).
HU_INTERCEPT = -500.0


def _result(kind: str, hounsfield: bool, rule: str, evidence: list[str]) -> dict[str, Any]:
    return {"kind": kind, "hounsfield": hounsfield, "rule": rule, "evidence": evidence}


def dicom_tags(source: str | None) -> dict[str, Any] | None:
    """Modality and rescale of a DICOM series' first slice, or None when the source is no DICOM folder."""
    if not source:
        return None
    folder = Path(source)
    if not folder.is_dir():
        return None
    try:
        import pydicom

        from ..volume.formats.dicom import dicom_files
        files = dicom_files(folder)
        if not files:
            return None
        ds = pydicom.dcmread(str(files[0]), stop_before_pixels=True)
    except Exception:  # noqa: BLE001 - the volume was read already; an unreadable header only means no evidence
        return None
    out: dict[str, Any] = {"modality": str(ds.get("Modality", "") or "").upper()}
    if "RescaleIntercept" in ds:
        out["intercept"] = float(ds.RescaleIntercept)
    if "RescaleSlope" in ds:
        out["slope"] = float(ds.RescaleSlope)
    if "RescaleType" in ds:
        out["rescale_type"] = str(ds.RescaleType).upper()
    return out


def _peak_in(centres: np.ndarray, smooth: np.ndarray, window: tuple[float, float], floor: float) -> bool:
    """A local maximum of ``smooth`` in ``window`` that stands out: at least PROMINENCE × ``floor``
    (the median bin of the body), so the ripples of a flat, noisy histogram are no peaks."""
    lo, hi = window
    for i in np.nonzero((centres >= lo) & (centres <= hi))[0]:
        left = smooth[i - 1] if i > 0 else -1.0
        right = smooth[i + 1] if i + 1 < len(smooth) else -1.0
        if smooth[i] > 0 and smooth[i] >= left and smooth[i] >= right and smooth[i] >= PROMINENCE * floor:
            return True
    return False


def from_values(value_range: tuple[float, float], counts: np.ndarray) -> dict[str, Any]:
    """Rule 2: HU judged from the value range and the histogram (``counts`` of equal bins over the range)."""
    lo, hi = (float(v) for v in value_range)
    if lo > AIR_MIN:
        return _result("unknown", False, "values", [f"the minimum {lo:g} is above {AIR_MIN:g}: no air at −1000 HU, "
                                                   "so the values are not Hounsfield units"])
    if not BONE_MIN <= hi <= INT16_MAX:
        return _result("unknown", False, "values", [f"the maximum {hi:g} is outside [{BONE_MIN:g}, {INT16_MAX:g}]: "
                                                   "not the range of CT in Hounsfield units"])
    counts = np.asarray(counts, dtype=np.float64)
    edges = np.linspace(lo, hi, len(counts) + 1)
    centres = 0.5 * (edges[:-1] + edges[1:])
    body = counts * (centres >= PADDING_BELOW)
    total = body.sum()
    if total <= 0:
        return _result("unknown", False, "values", ["no voxels above the padding value"])
    air = body[(centres >= AIR_WINDOW[0]) & (centres <= AIR_WINDOW[1])].sum() / total
    soft = body[(centres >= SOFT_WINDOW[0]) & (centres <= SOFT_WINDOW[1])].sum() / total
    smooth = np.convolve(body, np.ones(3) / 3.0, mode="same")
    floor = float(np.median(smooth[centres >= PADDING_BELOW]))
    air_peak = _peak_in(centres, smooth, AIR_WINDOW, floor)
    soft_peak = _peak_in(centres, smooth, SOFT_WINDOW, floor)
    evidence = [f"values span [{lo:g}, {hi:g}]",
                f"{100 * air:.1f} % of the voxels in [{AIR_WINDOW[0]:g}, {AIR_WINDOW[1]:g}] (air), "
                f"{'with' if air_peak else 'without'} a histogram peak there",
                f"{100 * soft:.1f} % in [{SOFT_WINDOW[0]:g}, {SOFT_WINDOW[1]:g}] (water, soft tissue), "
                f"{'with' if soft_peak else 'without'} a peak there"]
    ok = air >= AIR_FRACTION and soft >= SOFT_FRACTION and air_peak and soft_peak
    evidence.append("so the values look like Hounsfield units" if ok else "so they do not look like Hounsfield units")
    return _result("ct_hu" if ok else "unknown", ok, "values", evidence)


def classify(value_range: tuple[float, float], counts: np.ndarray, source: str | None = None) -> dict[str, Any]:
    """``volume.info.modality`` of a volume: rules 1-3 of the module docstring."""
    tags = dicom_tags(source)
    if tags is not None and tags.get("modality"):
        mod = tags["modality"]
        if mod != "CT":
            kind = "mr" if mod == "MR" else "other"
            return _result(kind, False, "dicom", [f"DICOM Modality is {mod}, not CT"])
        intercept = tags.get("intercept")
        if tags.get("rescale_type") == "HU" or (intercept is not None and intercept <= HU_INTERCEPT):
            why = ("DICOM RescaleType is HU" if tags.get("rescale_type") == "HU"
                   else f"DICOM RescaleIntercept is {intercept:g} (applied at load)")
            return _result("ct_hu", True, "dicom", ["DICOM Modality is CT", why])
        judged = from_values(value_range, counts)
        judged["evidence"].insert(0, "DICOM Modality is CT without a Hounsfield rescale; judged by the values")
        return judged
    return from_values(value_range, counts)


def fits(preset_modality: str, modality: dict[str, Any] | None) -> tuple[bool, str]:
    """Whether a preset made for ``preset_modality`` (``ct_hu``, ``mr``, ``any``) suits a volume, and why not."""
    if preset_modality == "any":
        return True, ""
    hu = bool(modality and modality.get("hounsfield"))
    if preset_modality == "ct_hu":
        return (True, "") if hu else (False, "made for CT in Hounsfield units; this volume's values are not")
    if preset_modality == "mr":
        return (False, "made for MR intensities; this volume is CT in Hounsfield units") if hu else (True, "")
    return False, f"unknown preset modality {preset_modality!r}"
