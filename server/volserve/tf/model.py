"""The 1D transfer function: data value → straight RGBA, opacity per reference step of one voxel.

A TF is either a list of control points (piecewise linear in the data value)
or a basis function of the thesis (Eqs. 3.20–3.23, :mod:`.basis`) for opacity
plus a colormap for colour, both over the domain normalised to [0, 1]. The
renderer never evaluates a TF itself: it samples :meth:`TransferFunction.lut`.

JSON form (``proto/README.md``, scene ``tf``)::

    {"points": [{"x": 0, "rgba": [0, 0, 0, 0]}, {"x": 255, "rgba": [1, 1, 1, 0.5]}],
     "domain": [0, 255], "opacity_scale": 1.0}
    {"basis": {"kind": "gaussian", "mu": 0.5, "sigma": 0.1}, "colormap": "viridis"}
    {"preset": "ct-bone", "opacity_scale": 0.5}
    {"points": [...], "gradient_opacity": {"points": [[0, 0], [40, 1]], "enabled": true}}

``gradient_opacity`` (optional, any TF form) is VTK's/Slicer's second curve
(``vtkVolumeProperty::SetGradientOpacity``): a factor in [0, 1], piecewise linear in the
gradient magnitude ``|∇v|`` and constant beyond the first and last point, that scales the
extinction coefficient τ of every sample (so a slab's opacity is 1 − exp(−f·τ·Δ)).
``|∇v|`` is in **data units per world length unit** (the unit of the volume's spacing, mm for
medical data): the central differences of the trilinear field at ±1 voxel per axis,
``(v(x + e_i) − v(x − e_i)) / (2·spacing_i)``, as ``shading.glsl``'s ``gradient_at`` and the
reference compute it. Absent, disabled or 1 everywhere, it costs nothing (:attr:`GradientOpacity.active`).

Normalisation (what :meth:`TransferFunction.to_json` writes): numbers as
floats, points **sorted** by x (stable, so equal x keep their order and make
a step), every basis parameter spelt out, ``colormap`` always present for a
basis TF (default ``grayscale``), ``opacity_scale`` always present, ``domain``
omitted while unresolved, ``preset`` expanded away.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .basis import BASIS_KINDS, Basis, basis_from_json, opacity
from .colormaps import COLORMAPS, colormap as _colormap
from .errors import TFError, array, number, obj, only_keys

#: Colormap of a basis TF that names none.
DEFAULT_COLORMAP = "grayscale"

_TF_KEYS = ("points", "basis", "colormap", "domain", "opacity_scale", "preset", "gradient_opacity")
#: Points of a gradient-opacity curve at most (the shaders hold them in a uniform array: include/gradient_opacity.glsl).
MAX_GRADIENT_POINTS = 32


@dataclass(frozen=True)
class GradientOpacity:
    """The gradient-opacity curve: (|∇v|, factor) points, sorted by |∇v| (stable: equal |∇v| make a step).

    ``|∇v|`` ≥ 0 in data units per world length unit (see the module docstring); factor in [0, 1].
    ``enabled`` false keeps the curve (an editor's toggle) but applies nothing.
    """

    points: tuple[tuple[float, float], ...]
    enabled: bool = True

    def __post_init__(self) -> None:
        pts = array(self.points, "/points")
        if not 1 <= len(pts) <= MAX_GRADIENT_POINTS:
            raise TFError(f"a gradient-opacity curve has 1 to {MAX_GRADIENT_POINTS} points, got {len(pts)}", "/points")
        checked = []
        for i, p in enumerate(pts):
            g, f = array(p, f"/points/{i}", 2)
            g, f = number(g, f"/points/{i}/0"), number(f, f"/points/{i}/1")
            if g < 0:
                raise TFError(f"gradient magnitude {g} must be >= 0", f"/points/{i}/0")
            if not 0.0 <= f <= 1.0:
                raise TFError(f"factor {f} is outside [0, 1]", f"/points/{i}/1")
            checked.append((g, f))
        if not isinstance(self.enabled, bool):
            raise TFError("enabled must be true or false", "/enabled")
        object.__setattr__(self, "points", tuple(sorted(checked, key=lambda p: p[0])))

    @property
    def active(self) -> bool:
        """Whether it changes anything: enabled and some factor below 1."""
        return self.enabled and any(f != 1.0 for _, f in self.points)

    def factor(self, magnitude: ArrayLike) -> np.ndarray:
        """The factor (float64) at gradient magnitudes; right-continuous at a step, as :meth:`TransferFunction.evaluate`."""
        g = np.asarray(magnitude, dtype=np.float64)
        xs = np.array([p[0] for p in self.points])
        fs = np.array([p[1] for p in self.points])
        idx = np.searchsorted(xs, g, side="right")
        left = np.clip(idx - 1, 0, len(xs) - 1)
        right = np.clip(idx, 0, len(xs) - 1)
        width = xs[right] - xs[left]
        t = np.where(width > 0, (g - xs[left]) / np.where(width > 0, width, 1.0), 0.0)
        return fs[left] + t * (fs[right] - fs[left])

    def to_json(self) -> dict[str, Any]:
        return {"points": [[g, f] for g, f in self.points], "enabled": self.enabled}

    @classmethod
    def from_json(cls, value: Any) -> GradientOpacity:
        o = obj(value, "")
        only_keys(o, ("points", "enabled"), "")
        if "points" not in o:
            raise TFError("missing 'points'", "/points")
        return cls(tuple(array(o["points"], "/points")), o.get("enabled", True))


@dataclass(frozen=True)
class ControlPoint:
    """One TF control point: data value ``x`` and straight (not premultiplied) ``rgba`` in [0, 1]."""

    x: float
    rgba: tuple[float, float, float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", number(self.x, "/x"))
        values = array(self.rgba, "/rgba", 4)
        rgba = tuple(number(v, f"/rgba/{k}") for k, v in enumerate(values))
        for k, v in enumerate(rgba):
            if not 0.0 <= v <= 1.0:
                raise TFError(f"{'rgba'[k]} = {v} is outside [0, 1]", f"/rgba/{k}")
        object.__setattr__(self, "rgba", rgba)

    def to_json(self) -> dict[str, Any]:
        return {"x": self.x, "rgba": list(self.rgba)}

    @classmethod
    def from_json(cls, value: Any) -> ControlPoint:
        o = obj(value, "")
        only_keys(o, ("x", "rgba"), "")
        for key in ("x", "rgba"):
            if key not in o:
                raise TFError(f"missing {key!r}", "/" + key)
        return cls(o["x"], o["rgba"])


@dataclass(frozen=True)
class TransferFunction:
    """A 1D transfer function.

    Exactly one of ``points`` (at least one :class:`ControlPoint`) and ``basis``
    is given; ``colormap`` colours a basis TF and must be absent for a points
    TF. ``domain`` is the (lo, hi) data-value interval the LUT spans and a basis
    is normalised over; None means "the volume's value range", fixed by
    :meth:`resolved`. ``opacity_scale`` multiplies every opacity (then clamped
    to 1). Construction validates and normalises (points sorted by x, numbers
    as floats), raising :class:`TFError` with a pointer relative to the TF.

    Frozen so that a scene can hold it by reference: edit with
    :func:`dataclasses.replace`. Not hashable (``points`` is a list).
    """

    points: list[ControlPoint] = field(default_factory=list)
    basis: Basis | None = None
    colormap: str | None = None
    domain: tuple[float, float] | None = None
    opacity_scale: float = 1.0
    #: The second curve: a factor of the gradient magnitude on every sample's extinction (None: none).
    gradient_opacity: GradientOpacity | None = None

    __hash__ = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        points = list(self.points)
        if self.basis is None:
            if not points:
                raise TFError("a TF needs at least one control point (or a basis)", "/points")
            if self.colormap is not None:
                raise TFError("colormap applies to basis TFs only; points carry their own colour", "/colormap")
        else:
            if points:
                raise TFError("give either points or basis, not both", "/basis")
            if not isinstance(self.basis, tuple(BASIS_KINDS.values())):
                raise TFError(f"expected a basis function, got {type(self.basis).__name__}", "/basis")
            name = DEFAULT_COLORMAP if self.colormap is None else self.colormap
            if name not in COLORMAPS:
                raise TFError(f"unknown colormap {name!r}; expected one of {list(COLORMAPS)}", "/colormap")
            object.__setattr__(self, "colormap", name)
        checked = []
        for i, p in enumerate(points):
            if not isinstance(p, ControlPoint):
                raise TFError(f"expected a ControlPoint, got {type(p).__name__}", f"/points/{i}")
            checked.append(p)
        # Sorting (rather than refusing) lets an editor send points in the order they were dragged; errors
        # above still name the index the client sent. sorted() is stable: equal x keep their order (a step).
        object.__setattr__(self, "points", sorted(checked, key=lambda p: p.x))
        if self.domain is not None:
            lo, hi = (number(v, f"/domain/{k}") for k, v in enumerate(array(self.domain, "/domain", 2)))
            if not lo < hi:
                raise TFError(f"domain must have lo < hi, got [{lo}, {hi}]", "/domain")
            object.__setattr__(self, "domain", (lo, hi))
        scale = number(self.opacity_scale, "/opacity_scale")
        if scale < 0:
            raise TFError("opacity_scale must be >= 0", "/opacity_scale")
        object.__setattr__(self, "opacity_scale", scale)
        if self.gradient_opacity is not None and not isinstance(self.gradient_opacity, GradientOpacity):
            raise TFError(f"expected a GradientOpacity, got {type(self.gradient_opacity).__name__}",
                          "/gradient_opacity")

    @property
    def gradient_active(self) -> bool:
        """Whether the gradient-opacity curve changes anything (renderers add its shader code only then)."""
        return self.gradient_opacity is not None and self.gradient_opacity.active

    # -- evaluation -----------------------------------------------------------------------------------------

    def resolved(self, value_range: tuple[float, float]) -> TransferFunction:
        """This TF with an unset domain replaced by ``value_range`` (the volume's (min, max)).

        A constant volume has min == max; its domain becomes [v − 0.5, v + 0.5] so
        that the renderer's value → LUT mapping (which divides by hi − lo) stays defined.
        """
        if self.domain is not None:
            return self
        lo, hi = float(value_range[0]), float(value_range[1])
        if not lo < hi:
            lo, hi = lo - 0.5, hi + 0.5
        return replace(self, domain=(lo, hi))

    def evaluate(self, values: ArrayLike) -> np.ndarray:
        """Exact RGBA (float64, shape ``values.shape + (4,)``) at data ``values``, opacity_scale applied.

        This is what the LUT samples; the float64 reference integrator uses it
        directly. Points TFs are constant beyond the first and last point; at a
        step (two points with equal x) the value is the later point's.
        """
        v = np.asarray(values, dtype=np.float64)
        if self.basis is not None:
            lo, hi = self._domain()
            t = (v - lo) / (hi - lo)
            out = np.empty(v.shape + (4,))
            out[..., :3] = _colormap(self.colormap or DEFAULT_COLORMAP)(t)
            out[..., 3] = opacity(self.basis, t)
        else:
            xs = np.array([p.x for p in self.points])
            rgba = np.array([p.rgba for p in self.points])
            # side="right" picks the segment [xs[i-1], xs[i]) holding v, so a step is right-continuous.
            idx = np.searchsorted(xs, v, side="right")
            left = np.clip(idx - 1, 0, len(xs) - 1)
            right = np.clip(idx, 0, len(xs) - 1)
            width = xs[right] - xs[left]
            t = np.where(width > 0, (v - xs[left]) / np.where(width > 0, width, 1.0), 0.0)
            out = rgba[left] + t[..., None] * (rgba[right] - rgba[left])
        out[..., 3] = np.minimum(out[..., 3] * self.opacity_scale, 1.0)
        return out

    def lut(self, n: int = 256) -> np.ndarray:
        """The TF sampled into a lookup table, shape (n, 4) float32, straight RGBA.

        Sampling convention: entry ``i`` holds the TF at the data value
        ``lo + i·(hi − lo)/(n − 1)``, so entry 0 is exactly ``lo`` and entry
        n − 1 exactly ``hi``. A renderer storing the LUT as an n-texel 1D
        texture (linear filtering, clamp to edge) must therefore sample at
        texture coordinate ``u = (0.5 + (v − lo)/(hi − lo)·(n − 1)) / n``,
        i.e. at texel centres, not ``(v − lo)/(hi − lo)``. Values outside
        the domain take the end entries.

        Raises:
            TFError: the domain is unresolved (call :meth:`resolved` first).
            ValueError: ``n < 2``.
        """
        if n < 2:
            raise ValueError(f"a LUT needs at least 2 entries, got {n}")
        lo, hi = self._domain()
        return self.evaluate(np.linspace(lo, hi, n)).astype(np.float32)

    def _domain(self) -> tuple[float, float]:
        if self.domain is None:
            raise TFError("the domain is unresolved; call resolved(volume.value_range) first", "/domain")
        return self.domain

    # -- JSON ---------------------------------------------------------------------------------------------------

    def to_json(self) -> dict[str, Any]:
        """The normalised JSON form (see the module docstring); ``from_json(tf.to_json()) == tf``."""
        out: dict[str, Any] = {}
        if self.basis is not None:
            out["basis"] = self.basis.to_json()
            out["colormap"] = self.colormap
        else:
            out["points"] = [p.to_json() for p in self.points]
        if self.domain is not None:
            out["domain"] = list(self.domain)
        out["opacity_scale"] = self.opacity_scale
        if self.gradient_opacity is not None:
            out["gradient_opacity"] = self.gradient_opacity.to_json()
        return out

    @classmethod
    def from_json(cls, value: Any) -> TransferFunction:
        """Build a TF from its JSON form.

        ``preset: NAME`` starts from that preset's TF and the other given keys
        replace the preset's; giving ``basis`` drops the preset's ``points`` and
        giving ``points`` drops its ``basis`` and ``colormap``, so a preset can
        be switched between the two forms.

        Raises:
            TFError: with ``path`` the JSON pointer of the offending field, relative to ``value``.
        """
        o: Mapping[str, Any] = obj(value, "")
        only_keys(o, _TF_KEYS, "")
        if "preset" in o:
            o = _merge_preset(o)
        points: list[ControlPoint] = []
        if "points" in o:
            for i, p in enumerate(array(o["points"], "/points")):
                try:
                    points.append(ControlPoint.from_json(p))
                except TFError as e:
                    raise e.under(f"/points/{i}") from None
        basis = None
        if o.get("basis") is not None:
            try:
                basis = basis_from_json(o["basis"])
            except TFError as e:
                raise e.under("/basis") from None
        colormap = o.get("colormap")
        if colormap is not None and not isinstance(colormap, str):
            raise TFError(f"expected a colormap name, got {type(colormap).__name__}", "/colormap")
        domain = o.get("domain")
        if domain is not None:
            domain = tuple(array(domain, "/domain", 2))
        gradient = None
        if o.get("gradient_opacity") is not None:
            try:
                gradient = GradientOpacity.from_json(o["gradient_opacity"])
            except TFError as e:
                raise e.under("/gradient_opacity") from None
        return cls(points=points, basis=basis, colormap=colormap, domain=domain,  # type: ignore[arg-type]
                   opacity_scale=o.get("opacity_scale", 1.0), gradient_opacity=gradient)


def _merge_preset(o: Mapping[str, Any]) -> dict[str, Any]:
    """The preset's TF JSON overridden by the keys of ``o`` (``o`` without ``preset``)."""
    # Imported here because presets are built from TransferFunction.from_json at import time.
    from .presets import PRESETS

    name = o["preset"]
    if not isinstance(name, str) or name not in PRESETS:
        raise TFError(f"unknown preset {name!r}; expected one of {sorted(PRESETS)}", "/preset")
    merged = dict(PRESETS[name].tf)
    if "basis" in o:
        merged.pop("points", None)
    if "points" in o:
        merged.pop("basis", None)
        merged.pop("colormap", None)
    merged.update({k: v for k, v in o.items() if k != "preset"})
    return merged


def as_points(rows: Sequence[tuple[float, Sequence[float]]]) -> list[ControlPoint]:
    """Control points from ``(x, (r, g, b, a))`` rows: shorthand for code-built TFs and tests."""
    out = []
    for i, (x, rgba) in enumerate(rows):
        try:
            out.append(ControlPoint(x, tuple(rgba)))  # type: ignore[arg-type]
        except TFError as e:
            raise e.under(f"/points/{i}") from None
    return out
