"""Render options of the ``slice`` renderer and of windowed projections: the plane, the window.

``render.slice`` places a plane in world space (LPS, centred on the volume: proto/README.md):
either ``origin`` + ``normal``, or ``axis`` + ``index`` (the plane through the voxel layer
``index`` of the voxel axis ``x``, ``y`` or ``z``). ``render.window`` maps data values to
grey (or to a colormap) for slices and for the MIP, MinIP and average projections::

    y = clamp((v - center) / width + 0.5, 0, 1)

``"auto"`` picks the window from the data (render/window.py), ``"tf"`` classifies with the
scene's TF instead. Pure data; imported by render/options.py (so it imports nothing of it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

AXES = ("x", "y", "z")
INTERPOLATIONS = ("linear", "nearest")
#: ``render.window`` besides an explicit {center, width}.
WINDOW_MODES = ("auto", "tf")
#: The slab thickness is bounded (world units) so a slab never needs more than MAX_SLAB_SAMPLES.
MAX_SLAB_SAMPLES = 512


class SliceOptionsError(ValueError):
    def __init__(self, message: str, path: str = "") -> None:
        super().__init__(message)
        self.path = path


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _check(cond: bool, message: str, path: str) -> None:
    if not cond:
        raise SliceOptionsError(message, path)


def _vec3(v: Any, path: str) -> tuple[float, float, float]:
    _check(isinstance(v, (list, tuple)) and len(v) == 3 and all(_finite(c) for c in v),
           "expected three finite numbers", path)
    return (float(v[0]), float(v[1]), float(v[2]))


@dataclass(frozen=True)
class Window:
    """A linear window in data units: ``center`` maps to mid-grey, ``width`` is the ramp's length."""

    center: float
    width: float

    def to_json(self) -> dict:
        return {"center": self.center, "width": self.width}


@dataclass(frozen=True)
class SliceOptions:
    """The plane of the ``slice`` renderer and how its values become colour.

    ``colormap``: a colormap name (``server.hello`` colormaps) applied to the windowed value,
    or ``"tf"``: the scene's TF gives colour and opacity (the window is not used).
    ``thickness`` > 0 makes a slab along the normal, reduced by ``render.compositing``
    (mip, minip, average) from samples ``step`` voxels apart.
    """

    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    axis: str | None = None
    index: float = 0.0
    thickness: float = 0.0
    interpolation: str = "linear"
    colormap: str = "grayscale"

    def __post_init__(self) -> None:
        from ..tf.colormaps import COLORMAPS
        _check(self.axis is None or self.axis in AXES, f"render.slice.axis must be null or one of {AXES}", "/axis")
        _check(_finite(self.index), "render.slice.index must be a finite number", "/index")
        _check(any(c != 0 for c in self.normal), "render.slice.normal must not be zero", "/normal")
        _check(_finite(self.thickness) and self.thickness >= 0, "render.slice.thickness must be >= 0", "/thickness")
        _check(self.interpolation in INTERPOLATIONS,
               f"render.slice.interpolation must be one of {INTERPOLATIONS}", "/interpolation")
        maps = (*COLORMAPS, "tf")
        _check(self.colormap in maps, f"render.slice.colormap must be one of {maps}", "/colormap")

    @classmethod
    def from_json(cls, obj: Any) -> "SliceOptions":
        _check(isinstance(obj, dict), "render.slice must be an object", "")
        known = {f.name for f in fields(cls)}
        for k in obj:
            _check(k in known, f"unknown slice option {k!r}", f"/{k}")
        kw = dict(obj)
        for name in ("origin", "normal"):
            if name in kw:
                kw[name] = _vec3(kw[name], f"/{name}")
        for name in ("index", "thickness"):
            if name in kw:
                _check(_finite(kw[name]), f"render.slice.{name} must be a finite number", f"/{name}")
                kw[name] = float(kw[name])
        for name in ("axis", "interpolation", "colormap"):
            if name in kw and kw[name] is not None:
                _check(isinstance(kw[name], str), f"render.slice.{name} must be a string", f"/{name}")
        return cls(**kw)

    def to_json(self) -> dict:
        return {"origin": list(self.origin), "normal": list(self.normal), "axis": self.axis, "index": self.index,
                "thickness": self.thickness, "interpolation": self.interpolation, "colormap": self.colormap}


def parse_window(obj: Any) -> str | Window:
    """``render.window``: "auto", "tf" or {center, width} with width > 0."""
    if isinstance(obj, Window):
        return obj
    if isinstance(obj, str):
        _check(obj in WINDOW_MODES, f"render.window must be one of {WINDOW_MODES} or {{center, width}}", "")
        return obj
    _check(isinstance(obj, dict) and set(obj) == {"center", "width"},
           "render.window must be 'auto', 'tf' or {center, width}", "")
    _check(_finite(obj["center"]), "render.window.center must be a finite number", "/center")
    _check(_finite(obj["width"]) and obj["width"] > 0, "render.window.width must be a number > 0", "/width")
    return Window(float(obj["center"]), float(obj["width"]))


def window_json(w: str | Window) -> str | dict:
    return w.to_json() if isinstance(w, Window) else w
