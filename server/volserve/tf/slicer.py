"""3D Slicer volume-property presets (``.vp``, vtkMRMLVolumePropertyStorageNode's text format).

Nine lines, each a number or a counted list (the count is the number of values that follow)::

    1                                   interpolation (0 nearest, 1 linear)
    1                                   shading on
    0.9                                 diffuse
    0.1                                 ambient
    0.2                                 specular
    10                                  specular power
    12 -3024 0 -86.97 0 ... 3071 0.6    scalar opacity: value, opacity pairs
    4 0 1 255 1                         gradient opacity: |gradient|, factor pairs
    24 -3024 0 0 0 ... 3071 1 1 1       colour: value, r, g, b quadruples

(the order diffuse, ambient is Slicer's writer's: ``vtkMRMLVolumePropertyStorageNode::WriteDataInternal``).
Values are data values (Hounsfield units for CT presets). Reading gives a points TF on the
union of the opacity and colour nodes (both piecewise linear, so the union is exact), the
render options it sets (``shading``, ``material``) and the gradient opacity rows; writing
exports a TF and render options the same way.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import TFError

LINES = ("interpolation", "shade", "diffuse", "ambient", "specular", "specular power", "scalar opacity",
         "gradient opacity", "color")


def _counted(line: str, group: int, lineno: int) -> np.ndarray:
    where = f"/line/{lineno}"
    try:
        values = [float(v) for v in line.split()]
    except ValueError:
        raise TFError(f"line {lineno} ({LINES[lineno - 1]}): expected numbers", where) from None
    if not values:
        raise TFError(f"line {lineno} ({LINES[lineno - 1]}) is empty", where)
    n = int(values[0])
    if n != values[0] or n != len(values) - 1 or n == 0 or n % group:
        raise TFError(f"line {lineno} ({LINES[lineno - 1]}): the count {values[0]:g} must equal the "
                      f"{len(values) - 1} values after it, a multiple of {group}", where)
    arr = np.array(values[1:], dtype=np.float64).reshape(-1, group)
    if not np.isfinite(arr).all():
        raise TFError(f"line {lineno} ({LINES[lineno - 1]}): expected finite numbers", where)
    return arr[np.argsort(arr[:, 0], kind="stable")]


def _scalar(line: str, lineno: int) -> float:
    try:
        v = float(line.split()[0])
    except (ValueError, IndexError):
        raise TFError(f"line {lineno} ({LINES[lineno - 1]}): expected a number", f"/line/{lineno}") from None
    if not np.isfinite(v):
        raise TFError(f"line {lineno} ({LINES[lineno - 1]}): expected a finite number", f"/line/{lineno}")
    return v


def read_vp(text: str) -> dict[str, Any]:
    """``{tf, render, gradient_opacity, notes}`` of a .vp file.

    ``tf`` is a points TF (no domain), ``render`` ``{shading, material}``, ``gradient_opacity``
    the (|gradient|, factor) rows, or None when they are 1 everywhere (no effect).

    Raises:
        TFError: with ``path`` ``/line/<n>`` for the offending line.
    """
    lines = [ln.strip() for ln in text.replace("\r\n", "\n").split("\n")]
    while lines and not lines[-1]:
        lines.pop()
    if len(lines) < 9:
        raise TFError(f"a .vp file has 9 lines ({', '.join(LINES)}); this one has {len(lines)}", "")
    nums = [_scalar(lines[i], i + 1) for i in range(6)]
    opacity = _counted(lines[6], 2, 7)
    gradient = _counted(lines[7], 2, 8)
    color = _counted(lines[8], 4, 9)
    if ((opacity[:, 1] < 0) | (opacity[:, 1] > 1)).any():
        raise TFError("line 7 (scalar opacity): opacities must lie in [0, 1]", "/line/7")
    if ((color[:, 1:] < 0) | (color[:, 1:] > 1)).any():
        raise TFError("line 9 (color): colours must lie in [0, 1]", "/line/9")
    xs = sorted(set(opacity[:, 0].tolist()) | set(color[:, 0].tolist()))
    points = []
    for x in xs:
        rgb = [float(np.interp(x, color[:, 0], color[:, k])) for k in (1, 2, 3)]
        a = float(np.interp(x, opacity[:, 0], opacity[:, 1]))
        points.append({"x": float(x), "rgba": [round(c, 6) for c in rgb] + [round(a, 6)]})
    notes = []
    if int(nums[0]) == 0:
        notes.append("nearest-neighbour interpolation was asked for; volserve samples linearly")
    render = {"shading": bool(int(nums[1])),
              "material": {"diffuse": nums[2], "ambient": nums[3], "specular": nums[4], "shininess": nums[5]}}
    go = None if np.allclose(gradient[:, 1], 1.0) else [{"g": float(g), "a": float(a)} for g, a in gradient]
    return {"tf": {"points": points}, "render": render, "gradient_opacity": go, "notes": notes}


def _line(rows: list[list[float]]) -> str:
    flat = [v for row in rows for v in row]
    return " ".join([str(len(flat))] + [f"{v:.6g}" for v in flat])


def write_vp(points: list[tuple[float, tuple[float, float, float, float]]], render: dict[str, Any] | None,
             gradient_opacity: list[dict[str, float]] | None = None) -> str:
    """A .vp file of control points, shading and material (defaults: Slicer's), and a gradient opacity."""
    render = render or {}
    m = render.get("material") or {}
    go = [[g["g"], g["a"]] for g in gradient_opacity] if gradient_opacity else [[0.0, 1.0], [255.0, 1.0]]
    lines = ["1", "1" if render.get("shading", True) else "0", f"{m.get('diffuse', 0.9):.6g}",
             f"{m.get('ambient', 0.1):.6g}", f"{m.get('specular', 0.2):.6g}", f"{m.get('shininess', 10.0):.6g}",
             _line([[x, rgba[3]] for x, rgba in points]), _line(go),
             _line([[x, *rgba[:3]] for x, rgba in points])]
    return "\n".join(lines) + "\n"
