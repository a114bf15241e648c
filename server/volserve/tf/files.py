"""TF files: read and write volserve TF files, ParaView colour-map/opacity presets and Slicer ``.vp`` files.

``tf.import {text, format?, volume?}`` and ``tf.export {tf, format, volume?, render?, name?}``
(net/handlers/tf.py) are thin wrappers around :func:`import_tf` and :func:`export_tf`.

* ``volserve`` (``*.vstf.json``): ``{"format": "volserve-tf", "version": 1, "name", "tf", "render"?}`` —
  the TF's own normalised JSON, so a basis TF stays a basis TF: the exact round trip.
* ``paraview`` (``*.json``, :mod:`.paraview`) and ``slicer`` (``*.vp``, :mod:`.slicer`) hold
  piecewise-linear functions: a points TF is written exactly; a basis TF is sampled and
  simplified to at most MAX_POINTS control points within TOLERANCE (:func:`control_points`).
  ``opacity_scale`` is multiplied into the opacities (those formats have no such factor).

ParaView applies presets rescaled to the data range; an imported ParaView preset is rescaled to
the volume's value range unless its own range lies inside it and covers at least half of it
(then it looks made for this data: ``rescale: "auto"``; ``true``/``false`` force it). Slicer presets are in data units
(Hounsfield units for CT) and are never rescaled; a note says when they hardly overlap the volume.
"""

from __future__ import annotations

import json
import re
from typing import Any

import numpy as np

from .errors import TFError
from .model import TransferFunction
from .paraview import read_paraview, write_paraview
from .slicer import read_vp, write_vp

FORMATS = ("volserve", "paraview", "slicer")
EXTENSIONS = {"volserve": ".vstf.json", "paraview": ".json", "slicer": ".vp"}
MEDIA_TYPES = {"volserve": "application/json", "paraview": "application/json", "slicer": "text/plain"}
#: Exported basis TFs: at most this many control points, within this error (opacity, colour).
MAX_POINTS = 64
TOLERANCE = 0.002
#: Render options a TF file may carry (and import hands back).
RENDER_KEYS = ("compositing", "shading", "material")


def detect(text: str) -> str:
    """The format of a TF file's text: JSON with ``format: volserve-tf`` or ``RGBPoints``, else ``.vp`` lines."""
    head = text.lstrip()[:1]
    if head in ("[", "{"):
        try:
            doc = json.loads(text)
        except ValueError as e:
            raise TFError(f"looks like JSON but is not: {e}", "") from None
        if isinstance(doc, dict) and doc.get("format") == "volserve-tf":
            return "volserve"
        items = doc if isinstance(doc, list) else [doc]
        if any(isinstance(p, dict) and "RGBPoints" in p for p in items):
            return "paraview"
        raise TFError("JSON, but neither a volserve TF file (format: volserve-tf) nor a ParaView preset (RGBPoints)", "")
    if re.match(r"^\s*-?\d", text):
        return "slicer"
    raise TFError("not a TF file this server reads (volserve .vstf.json, ParaView .json, Slicer .vp)", "")


def _overlap(a: tuple[float, float], b: tuple[float, float]) -> float:
    """The part of interval ``b`` that ``a`` covers (0 … 1)."""
    width = b[1] - b[0]
    if width <= 0:
        return 1.0 if a[0] <= b[0] <= a[1] else 0.0
    return max(0.0, min(a[1], b[1]) - max(a[0], b[0])) / width


def _range_of(tf: dict[str, Any]) -> tuple[float, float]:
    xs = [p["x"] for p in tf["points"]]
    return (min(xs), max(xs))


def vtk_gradient_unit(spacing: tuple[float, float, float] | None) -> float:
    """World lengths per VTK gradient unit: VTK (and so Slicer's .vp line 8) measures |∇v| in data units per
    *mean voxel spacing* (vtkVolumeShaderComposer: the central difference divided by 2·spacing/mean spacing),
    volserve per world length; without a volume, 1 (unit spacing)."""
    if not spacing:
        return 1.0
    mean = float(np.mean([float(s) for s in spacing]))
    return mean if mean > 0 and np.isfinite(mean) else 1.0


def import_tf(text: str, fmt: str = "auto", value_range: tuple[float, float] | None = None,
              rescale: bool | str = "auto", index: int = 0,
              spacing: tuple[float, float, float] | None = None) -> dict[str, Any]:
    """``{format, name, tf, render, notes}`` of a TF file; ``tf`` is normalised, valid TF JSON.

    ``spacing`` (the volume's) converts a Slicer gradient opacity from VTK's per-voxel units.

    Raises:
        TFError: the file cannot be read (``path`` into the file: ``/line/7``, ``/0/RGBPoints``).
    """
    fmt = detect(text) if fmt == "auto" else fmt
    notes: list[str] = []
    render: dict[str, Any] = {}
    if fmt == "volserve":
        try:
            doc = json.loads(text)
        except ValueError as e:
            raise TFError(f"not JSON: {e}", "") from None
        if not isinstance(doc, dict) or "tf" not in doc:
            raise TFError("a volserve TF file is {format: volserve-tf, version, name, tf, render?}", "")
        try:
            tf = TransferFunction.from_json(doc["tf"]).to_json()
        except TFError as e:
            raise e.under("/tf") from None
        name = str(doc.get("name") or "volserve TF")
        render = {k: v for k, v in (doc.get("render") or {}).items() if k in RENDER_KEYS}
    elif fmt == "paraview":
        tf, name, notes = read_paraview(text, index)
        if value_range is not None:
            lo, hi = (float(v) for v in value_range)
            a, b = _range_of(tf)
            # ParaView applies presets to the data range unless told to keep theirs; "auto" keeps a
            # preset that looks made for this volume: inside its range, covering at least half of it.
            inside = lo <= a and b <= hi and _overlap((a, b), (lo, hi)) >= 0.5
            do = rescale is True or (rescale == "auto" and not inside)
            if do and b > a and hi > lo:
                for p in tf["points"]:
                    p["x"] = lo + (p["x"] - a) * (hi - lo) / (b - a)
                notes.append(f"rescaled from the preset's [{a:g}, {b:g}] to the volume's value range [{lo:g}, {hi:g}]")
        render = {"compositing": "extinction"}
        tf = TransferFunction.from_json(tf).to_json()
    elif fmt == "slicer":
        got = read_vp(text)
        tf = TransferFunction.from_json(got["tf"]).to_json()
        render = {"compositing": "extinction", **got["render"]}
        notes = got["notes"]
        if got["gradient_opacity"] is not None:
            unit = vtk_gradient_unit(spacing)
            rows = got["gradient_opacity"]
            try:
                tf = TransferFunction.from_json(
                    {**tf, "gradient_opacity": {"points": [[r["g"] / unit, r["a"]] for r in rows]}}).to_json()
            except TFError as e:
                raise TFError(f"line 8 (gradient opacity): {e.message}", "/line/8") from None
            notes.append(f"gradient opacity |gradient| divided by the volume's mean spacing {unit:g} (VTK measures it "
                         "per voxel, volserve per world length)" if spacing else
                         "gradient opacity |gradient| taken as per world length (VTK measures it per voxel: "
                         "give volume to convert by its spacing)")
        name = "Slicer preset"
        if value_range is not None and _overlap(_range_of(tf), tuple(value_range)) < 0.05:
            notes.append(f"its values [{_range_of(tf)[0]:g}, {_range_of(tf)[1]:g}] hardly overlap the volume's "
                         f"[{value_range[0]:g}, {value_range[1]:g}] (a CT preset in Hounsfield units?)")
    else:
        raise TFError(f"unknown format {fmt!r}; expected one of {list(FORMATS)}", "/format")
    return {"format": fmt, "name": name, "tf": tf, "render": render, "notes": notes}


def control_points(tf: TransferFunction, max_points: int = MAX_POINTS,
                   tolerance: float = TOLERANCE) -> list[tuple[float, tuple[float, float, float, float]]]:
    """Piecewise-linear control points of a resolved TF, opacity_scale applied.

    A points TF gives its own points (exact). A basis TF is sampled at 1024 values and
    simplified greedily: start from the ends and add the sample the polyline misses most
    until every sample is within ``tolerance`` (opacity and colour) or ``max_points`` are used.
    """
    lo, hi = tf.domain  # type: ignore[misc]
    if tf.basis is None:
        xs = np.array([p.x for p in tf.points])
    else:
        xs = np.linspace(lo, hi, 1024)
    rgba = tf.evaluate(xs)
    if tf.basis is None:
        return [(float(x), tuple(float(c) for c in row)) for x, row in zip(xs, rgba)]  # type: ignore[misc]
    keep = [0, len(xs) - 1]
    while len(keep) < max_points:
        keep.sort()
        approx = np.empty_like(rgba)
        for k in range(4):
            approx[:, k] = np.interp(xs, xs[keep], rgba[keep, k])
        err = np.abs(approx - rgba).max(axis=1)
        i = int(np.argmax(err))
        if err[i] <= tolerance:
            break
        keep.append(i)
    keep.sort()
    return [(float(xs[i]), tuple(round(float(c), 6) for c in rgba[i])) for i in keep]  # type: ignore[misc]


def export_tf(tf_json: dict[str, Any], fmt: str, value_range: tuple[float, float] | None = None,
              render: dict[str, Any] | None = None, name: str = "volserve",
              spacing: tuple[float, float, float] | None = None) -> dict[str, Any]:
    """``{text, filename, media_type, points, notes?}`` of a TF written as ``fmt``.

    Slicer's line 8 gets the gradient opacity in VTK's per-voxel units (``spacing``: the volume's);
    ParaView presets have no such curve (a note says it was left out).

    Raises:
        TFError: a bad TF (path relative to it), or a TF without domain and no value range
            (path ``/domain``).
    """
    tf = TransferFunction.from_json(tf_json)
    safe = re.sub(r"[^\w.-]+", "_", name).strip("._") or "tf"
    if fmt == "volserve":
        doc: dict[str, Any] = {"format": "volserve-tf", "version": 1, "name": name, "tf": tf.to_json()}
        if render:
            doc["render"] = {k: v for k, v in render.items() if k in RENDER_KEYS}
        return {"text": json.dumps(doc, indent=1) + "\n", "filename": safe + EXTENSIONS[fmt],
                "media_type": MEDIA_TYPES[fmt], "points": len(tf.points)}
    if tf.domain is None and tf.basis is None:
        xs = [p.x for p in tf.points]  # points are data values already; the domain only bounds a LUT
        tf = tf.resolved((min(xs), max(xs)))
    if tf.domain is None:
        if value_range is None:
            raise TFError("the TF follows the volume's value range; give volume so it can be written in data values",
                          "/domain")
        tf = tf.resolved(tuple(value_range))  # type: ignore[arg-type]
    points = control_points(tf)
    notes: list[str] = []
    go = tf.gradient_opacity if tf.gradient_active else None
    if fmt == "paraview":
        text = write_paraview(points, name)
        if go is not None:
            notes.append("ParaView presets have no gradient-opacity curve: it was left out")
    elif fmt == "slicer":
        unit = vtk_gradient_unit(spacing)
        rows = [{"g": g * unit, "a": f} for g, f in go.points] if go is not None else None
        text = write_vp(points, render, rows)
        if go is not None and not spacing:
            notes.append("gradient magnitudes written per world length (VTK reads them per voxel: give volume to convert)")
    else:
        raise TFError(f"unknown format {fmt!r}; expected one of {list(FORMATS)}", "/format")
    out = {"text": text, "filename": safe + EXTENSIONS[fmt], "media_type": MEDIA_TYPES[fmt], "points": len(points)}
    if notes:
        out["notes"] = notes
    return out
