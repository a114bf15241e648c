"""ParaView colour-map/opacity presets (the JSON of "Save as preset" / ``*.json`` colormap files).

A file is a JSON array of presets (or one preset object)::

    [{"Name": "Bone", "ColorSpace": "RGB", "RGBPoints": [x0, r0, g0, b0, x1, r1, g1, b1, ...],
      "Points": [x0, o0, mid0, sharp0, x1, o1, mid1, sharp1, ...], "NanColor": [1, 0, 0]}]

``RGBPoints`` is the colour transfer function (``vtkColorTransferFunction``), ``Points`` the
scalar opacity (``vtkPiecewiseFunction``: value, opacity, midpoint, sharpness). Reading turns
them into one points TF on the union of their x positions:

* colour interpolates in ``ColorSpace``: RGB exactly; ``Lab``, ``Diverging`` (Moreland's Msh,
  2009) and ``HSV`` are sampled at SUBDIVISIONS points per segment and interpolated linearly
  in RGB between them (the colour error is below 1/255 for ParaView's maps);
* opacity segments with midpoint 0.5 and sharpness 0 are linear and kept exactly; others are
  sampled the way ``vtkPiecewiseFunction`` evaluates them (midpoint shift, sharpness squish,
  Hermite blend) at SUBDIVISIONS points;
* without ``Points`` the opacity is ParaView's default for volumes: a ramp from 0 to 1 over the
  colour range.

ParaView applies most colormaps rescaled to the data range; :func:`read_paraview` returns the
file's own x positions and :mod:`.files` decides whether to rescale them (``rescale``).
Writing exports a TF as one preset with ``ColorSpace`` RGB and linear opacity segments, so
ParaView shows exactly the TF's control points.
"""

from __future__ import annotations

import colorsys
import json
import math
from typing import Any

import numpy as np

from .errors import TFError

#: Samples per segment where the file's interpolation is not linear in RGB.
SUBDIVISIONS = 8
COLOR_SPACES = ("RGB", "Lab", "CIELAB", "Diverging", "HSV")


def _floats(value: Any, path: str, group: int) -> np.ndarray:
    if not isinstance(value, list) or not value or len(value) % group:
        raise TFError(f"expected a flat list of numbers in groups of {group}", path)
    try:
        arr = np.array([float(v) for v in value], dtype=np.float64)
    except (TypeError, ValueError):
        raise TFError("expected numbers", path) from None
    if not np.isfinite(arr).all():
        raise TFError("expected finite numbers", path)
    return arr.reshape(-1, group)


# -- colour spaces ----------------------------------------------------------------------------------

def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _linear_to_srgb(c: np.ndarray) -> np.ndarray:
    c = np.clip(c, 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


_M = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
_WHITE = np.array([0.9505, 1.0, 1.089])


def rgb_to_lab(rgb: np.ndarray) -> np.ndarray:
    xyz = _srgb_to_linear(np.asarray(rgb, dtype=np.float64)) @ _M.T / _WHITE
    f = np.where(xyz > 0.008856, np.cbrt(xyz), 7.787 * xyz + 16 / 116)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])], axis=-1)


def lab_to_rgb(lab: np.ndarray) -> np.ndarray:
    lab = np.asarray(lab, dtype=np.float64)
    fy = (lab[..., 0] + 16) / 116
    f = np.stack([fy + lab[..., 1] / 500, fy, fy - lab[..., 2] / 200], axis=-1)
    xyz = np.where(f ** 3 > 0.008856, f ** 3, (f - 16 / 116) / 7.787) * _WHITE
    return np.clip(_linear_to_srgb(xyz @ np.linalg.inv(_M).T), 0.0, 1.0)


def _msh(lab: np.ndarray) -> np.ndarray:
    m = math.sqrt(float(np.dot(lab, lab)))
    s = math.acos(lab[0] / m) if m > 0 else 0.0
    h = math.atan2(lab[2], lab[1]) if m > 0 else 0.0
    return np.array([m, s, h])


def _lab(msh: np.ndarray) -> np.ndarray:
    m, s, h = msh
    return np.array([m * math.cos(s), m * math.sin(s) * math.cos(h), m * math.sin(s) * math.sin(h)])


def _adjust_hue(msh: np.ndarray, m_unsat: float) -> float:
    m, s, h = msh
    if m >= m_unsat - 0.1:
        return h
    spin = s * math.sqrt(m_unsat ** 2 - m ** 2) / (m * math.sin(s)) if s > 0 else 0.0
    return h + spin if h > -math.pi / 3 else h - spin


def diverging(c1: np.ndarray, c2: np.ndarray, t: float) -> np.ndarray:
    """Moreland's diverging interpolation (vtkColorTransferFunction's Diverging space) between two sRGB colours."""
    a, b = _msh(rgb_to_lab(c1)), _msh(rgb_to_lab(c2))
    if a[1] > 0.05 and b[1] > 0.05 and abs(a[2] - b[2]) > math.pi / 3:
        mid = max(a[0], b[0], 88.0)
        if t < 0.5:
            b, t = np.array([mid, 0.0, 0.0]), 2 * t
        else:
            a, t = np.array([mid, 0.0, 0.0]), 2 * t - 1
    if a[1] < 0.05 and b[1] > 0.05:
        a[2] = _adjust_hue(b, a[0])
    elif b[1] < 0.05 and a[1] > 0.05:
        b[2] = _adjust_hue(a, b[0])
    return lab_to_rgb(_lab((1 - t) * a + t * b))


def _interp_color(space: str, c1: np.ndarray, c2: np.ndarray, t: float) -> np.ndarray:
    if space == "RGB":
        return (1 - t) * c1 + t * c2
    if space in ("Lab", "CIELAB"):
        return lab_to_rgb((1 - t) * rgb_to_lab(c1) + t * rgb_to_lab(c2))
    if space == "Diverging":
        return diverging(c1, c2, t)
    h1, s1, v1 = colorsys.rgb_to_hsv(*c1)
    h2, s2, v2 = colorsys.rgb_to_hsv(*c2)
    return np.array(colorsys.hsv_to_rgb((1 - t) * h1 + t * h2, (1 - t) * s1 + t * s2, (1 - t) * v1 + t * v2))


def color_at(space: str, pts: np.ndarray, x: float) -> np.ndarray:
    """The colour function of ``pts`` (rows x, r, g, b) at ``x``; constant beyond the ends."""
    xs = pts[:, 0]
    if x <= xs[0]:
        return pts[0, 1:].copy()
    if x >= xs[-1]:
        return pts[-1, 1:].copy()
    i = int(np.searchsorted(xs, x, side="right")) - 1
    w = xs[i + 1] - xs[i]
    t = (x - xs[i]) / w if w > 0 else 0.0
    return np.clip(_interp_color(space, pts[i, 1:], pts[i + 1, 1:], t), 0.0, 1.0)


# -- opacity (vtkPiecewiseFunction) -------------------------------------------------------------------

def _segment(v1: float, v2: float, mid: float, sharp: float, t: float) -> float:
    """vtkPiecewiseFunction between two nodes at fraction ``t``: midpoint shift, sharpness squish, Hermite."""
    mid = min(max(mid, 1e-5), 1 - 1e-5)
    x = 0.5 * t / mid if t < mid else 0.5 + 0.5 * (t - mid) / (1 - mid)
    if sharp > 0.99:
        return v1 if x < 0.5 else v2
    if sharp < 0.01:
        return (1 - x) * v1 + x * v2
    if x < 0.5:
        x = 0.5 * (2 * x) ** (1 + 10 * sharp)
    elif x > 0.5:
        x = 1 - 0.5 * (2 * (1 - x)) ** (1 + 10 * sharp)
    xx, xxx = x * x, x * x * x
    h1, h2, h3, h4 = 2 * xxx - 3 * xx + 1, -2 * xxx + 3 * xx, xxx - 2 * xx + x, xxx - xx
    slope = (1 - sharp) * (v2 - v1)
    val = h1 * v1 + h2 * v2 + h3 * slope + h4 * slope
    return min(max(val, min(v1, v2)), max(v1, v2))


def opacity_at(pts: np.ndarray, x: float) -> float:
    """The opacity function of ``pts`` (rows x, o, mid, sharp) at ``x``; constant beyond the ends."""
    xs = pts[:, 0]
    if x <= xs[0]:
        return float(pts[0, 1])
    if x >= xs[-1]:
        return float(pts[-1, 1])
    i = int(np.searchsorted(xs, x, side="right")) - 1
    w = xs[i + 1] - xs[i]
    t = (x - xs[i]) / w if w > 0 else 0.0
    return _segment(pts[i, 1], pts[i + 1, 1], pts[i, 2], pts[i, 3], t)


# -- reading and writing -------------------------------------------------------------------------------

def parse_presets(text: str) -> list[dict[str, Any]]:
    """The preset objects of a ParaView colormap JSON file (an array, or one object)."""
    try:
        doc = json.loads(text)
    except ValueError as e:
        raise TFError(f"not JSON: {e}", "") from None
    presets = doc if isinstance(doc, list) else [doc]
    out = [p for p in presets if isinstance(p, dict) and "RGBPoints" in p]
    if not out:
        raise TFError("no ParaView preset here: expected objects with RGBPoints", "")
    return out


def read_paraview(text: str, index: int = 0) -> tuple[dict[str, Any], str, list[str]]:
    """(points TF JSON without domain, preset name, notes) of preset ``index`` of a ParaView file.

    The x positions are the file's own; :mod:`.files` rescales them to a volume when asked.
    """
    presets = parse_presets(text)
    if not 0 <= index < len(presets):
        raise TFError(f"the file holds {len(presets)} presets; index {index} is not one of them", "/index")
    p = presets[index]
    where = f"/{index}" if len(presets) > 1 else ""
    color = _floats(p["RGBPoints"], f"{where}/RGBPoints", 4)
    color = color[np.argsort(color[:, 0], kind="stable")]
    if ((color[:, 1:] < 0) | (color[:, 1:] > 1)).any():
        raise TFError("RGBPoints colours must lie in [0, 1]", f"{where}/RGBPoints")
    space = str(p.get("ColorSpace", "RGB"))
    notes: list[str] = []
    if space not in COLOR_SPACES:
        notes.append(f"colour space {space!r} is unknown here; interpolated in RGB")
        space = "RGB"
    if "Points" in p:
        op = _floats(p["Points"], f"{where}/Points", 4)
        op = op[np.argsort(op[:, 0], kind="stable")]
        if ((op[:, 1] < 0) | (op[:, 1] > 1)).any():
            raise TFError("opacities must lie in [0, 1]", f"{where}/Points")
    else:
        lo, hi = float(color[0, 0]), float(color[-1, 0])
        op = np.array([[lo, 0.0, 0.5, 0.0], [hi if hi > lo else lo + 1, 1.0, 0.5, 0.0]])
        notes.append("no opacity points: a ramp from 0 to 1 over the colour range, as ParaView does")
    xs = set(color[:, 0].tolist()) | set(op[:, 0].tolist())
    if space != "RGB":
        for a, b in zip(color[:-1, 0], color[1:, 0]):
            xs.update(np.linspace(a, b, SUBDIVISIONS + 1)[1:-1].tolist())
    for i in range(len(op) - 1):  # a node's midpoint and sharpness shape the segment after it
        if not (abs(op[i, 2] - 0.5) < 1e-9 and op[i, 3] < 0.01):
            xs.update(np.linspace(op[i, 0], op[i + 1, 0], SUBDIVISIONS + 1)[1:-1].tolist())
    points = []
    for x in sorted(xs):
        rgb = color_at(space, color, x)
        points.append({"x": float(x), "rgba": [round(float(c), 6) for c in rgb] + [round(opacity_at(op, x), 6)]})
    name = str(p.get("Name", "") or "ParaView preset")
    if len(presets) > 1:
        notes.append(f"the file holds {len(presets)} presets; this is #{index} ({name})")
    return {"points": points}, name, notes


def write_paraview(points: list[tuple[float, tuple[float, float, float, float]]], name: str) -> str:
    """One ParaView preset (RGB colour, linear opacity) holding exactly these control points."""
    rgb: list[float] = []
    op: list[float] = []
    for x, (r, g, b, a) in points:
        rgb += [x, r, g, b]
        op += [x, a, 0.5, 0.0]
    return json.dumps([{"Name": name, "Creator": "volserve", "ColorSpace": "RGB", "RGBPoints": rgb, "Points": op,
                        "NanColor": [1, 0, 0]}], indent=1) + "\n"
