"""Parameter spaces of the basis TFs (thesis Section 3.3, Table 3.1): unit cube ↔ basis parameters ↔ TF JSON.

The search works in the unit cube [0, 1]^d; each axis maps linearly onto one
free parameter's range. Ranges follow Table 3.1, whose entries are fractions of
the full range (the normalised data domain [0, 1] for positions and widths, the
opacity range [0, 1] for levels):

=================  =====================================================  =======================
basis              free parameters (range)                                fixed / derived
=================  =====================================================  =======================
gaussian           µ [0, 1], σ [1/255, 1], a [1/2, 1], b [0, 1/3]          —
ramp               a [0, 1], b−a [1/255, 1/2], c [0, 1/3], end [0, 1]       m = (end − c)/(b − a)
double_gaussian    per Gaussian µ [0, 1], σ [1/255, 1], a [4/5, 1]          b = 0 for both
ramp_gaussian      ramp a [0, 1], b−a [1/255, 1/5], end [0, 1];             ramp c = 0, Gaussian b = 0
                   Gaussian µ [0, 1], σ [1/255, 1], a [1/2, 1]
=================  =====================================================  =======================

Reading "a: 1/2" as the upper half of the amplitude range (an amplitude near 0
shows nothing, the thesis notes that amplitudes make similar images) and "b: 1/3"
as the lowest third of the offset range. The ramp is parameterised by its
*end level* instead of the slope m so that the axis is bounded: Eq. 3.21's m
follows as (end − c)/(b − a), falling ramps (m < 0) included. The smallest σ
and ramp length are one 8-bit TF entry (1/255 of the domain): narrower curves
fall between the data values of 8-bit volumes.

Grid cells per axis (their product is Table 3.1's seed count) follow the
axes' widths: 6 cells on a full-range axis, 3 on a half, 2 on a third or a
fifth — 6·6·3·2 = 216 for the Gaussian (µ, σ, a, b) and 6·3·2·6 = 216 for the
ramp (a, b−a, c, end); 5·5·2 per Gaussian (µ, σ, a) for the double Gaussian and
5·2·5 · 5·5·2 for the ramp Gaussian: 2500 each.

**Central-difference step.** The TF reaches the renderer through a lookup
table and the metric counts 8-bit gray levels, so the rating is piecewise
constant in the parameters: a step that moves the TF by less than one table
entry changes no rendered gray level and yields a zero (or noise) gradient.
:meth:`ParameterSpace.gradient_step` therefore moves each parameter by
``entries`` steps of a 256-entry (8-bit) TF — the resolution of the TF the
search renders (:mod:`.evaluate` samples candidates at 256 entries) — and
converts that to unit-cube units per axis (1/255 over an axis spanning half
the range is 2/255 in the cube).

**Offsets are hazes.** The Gaussian's b and the ramp's c raise the TF's base
line: every voxel, the volume's empty space included, gets that opacity. Read
as opacity per reference step (one voxel), as the renderer defines a TF's
opacity, anything above a few thousandths fills the volume's box with an
opaque fog (b = 0.01 over the 110-voxel diagonal of a 64³ volume is 67 %
opaque; 1/3 is a solid block). The VDE metric then prefers the fog: a bright
polygon whose silhouette differs between views rates about 6.7 bits, smooth (no
noise penalty) and covering (M_C = 1), above the structure it hides — measured
on neghip and on the phantoms, where every one of the top 20 results of a
Table 3.1 search was such a box (0 of 8 materials isolated). The thesis
observed the opposite ("raising the base line through parameter b seldom
produces images with high ratings", Section 3.3), so its offset cannot have
meant that. Here an offset axis is the **opacity of the haze across the
volume**: a level h ∈ [0, 1/3] means the opacity per reference step
1 − (1 − h)^(1/D), D the volume's diagonal in reference steps, so a ray through
the whole volume accumulates at most h and the structure stays visible
through it (:meth:`ParameterSpace.for_depth`; the evaluator applies it). The
basis JSON keeps the renderer's units (opacity per step), so a result TF is
exactly what was rated; the central-difference step of such an axis is one
8-bit level of the haze (``Axis.span``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

#: Entries of the 8-bit TF the search renders (thesis Section 3.3: "an 8 bit transfer function").
TF_ENTRIES = 256
_Q = 1.0 / (TF_ENTRIES - 1)


@dataclass(frozen=True)
class Axis:
    """One free parameter: its name (a JSON pointer inside the basis object) and range."""

    name: str
    lo: float
    hi: float
    cells: int
    #: the axis's range in the units whose 8-bit step is one gradient step (None: hi - lo; a haze axis:
    #: its haze levels, see the module docstring)
    span: float | None = None

    def value(self, u: np.ndarray) -> np.ndarray:
        return self.lo + np.asarray(u, dtype=np.float64) * (self.hi - self.lo)

    def unit(self, value: np.ndarray) -> np.ndarray:
        return (np.asarray(value, dtype=np.float64) - self.lo) / (self.hi - self.lo)


@dataclass(frozen=True)
class ParameterSpace:
    """The search space of one basis kind: axes, and the map from parameter vectors to basis JSON."""

    kind: str
    axes: tuple[Axis, ...]
    _build: Callable[[np.ndarray], dict[str, Any]]
    _read: Callable[[dict[str, Any]], list[float]]
    #: names of the offset axes, read as hazes across the volume (module docstring)
    haze_axes: tuple[str, ...] = ()
    #: the depth (reference steps) the haze axes are scaled to; None: not yet (per-step offsets)
    depth: float | None = None

    @property
    def dim(self) -> int:
        return len(self.axes)

    @property
    def cells(self) -> tuple[int, ...]:
        return tuple(a.cells for a in self.axes)

    @property
    def seeds(self) -> int:
        """Initial seeds: one per grid cell (Table 3.1)."""
        return math.prod(self.cells)

    def params(self, u: np.ndarray) -> np.ndarray:
        """Free parameter values of unit-cube points ``u`` (..., d), clipped into the cube first."""
        u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
        return np.stack([a.value(u[..., k]) for k, a in enumerate(self.axes)], axis=-1)

    def unit(self, params: np.ndarray) -> np.ndarray:
        p = np.asarray(params, dtype=np.float64)
        return np.clip(np.stack([a.unit(p[..., k]) for k, a in enumerate(self.axes)], axis=-1), 0.0, 1.0)

    def basis_json(self, u: np.ndarray) -> dict[str, Any]:
        """The basis object (``tf.basis``) of one unit-cube point, every parameter spelt out."""
        return self._build(self.params(u))

    def tf_json(self, u: np.ndarray, colormap: str = "grayscale",
                domain: tuple[float, float] | None = None) -> dict[str, Any]:
        """What ``scene.update`` accepts as ``tf``: ``{"basis": ..., "colormap": ..., "domain": [lo, hi]}``."""
        out: dict[str, Any] = {"basis": self.basis_json(u), "colormap": colormap}
        if domain is not None:
            out["domain"] = [float(domain[0]), float(domain[1])]
        return out

    def from_basis_json(self, basis: dict[str, Any]) -> np.ndarray:
        """The unit-cube point of a basis object of this kind (clipped into the ranges).

        Raises:
            ValueError: the object is of another kind or lacks a parameter.
        """
        if basis.get("kind") != self.kind:
            raise ValueError(f"expected a {self.kind!r} basis, got {basis.get('kind')!r}")
        try:
            return self.unit(np.array(self._read(basis), dtype=np.float64))
        except (KeyError, TypeError) as e:
            raise ValueError(f"incomplete {self.kind} basis: {e}") from None

    def opacity(self, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Opacity per reference step at normalised values ``x`` (the basis clamped to [0, 1])."""
        from ..tf.basis import basis_from_json, opacity
        return opacity(basis_from_json(self.basis_json(u)), x)

    def gradient_step(self, entries: float = 1.0) -> np.ndarray:
        """Central-difference half-step per axis in unit-cube units: ``entries`` 8-bit TF entries (see above)."""
        return np.array([entries * _Q / (a.span if a.span is not None else a.hi - a.lo) for a in self.axes])

    def for_depth(self, steps: float) -> ParameterSpace:
        """This space with its haze axes mapped to per-step opacities over ``steps`` reference steps.

        Axis h ∈ [lo, hi] (haze levels) becomes [haze_step(lo), haze_step(hi)] with ``span`` hi - lo.
        """
        from dataclasses import replace
        if self.depth is not None or not self.haze_axes:
            return self
        axes = tuple(replace(a, lo=haze_step(a.lo, steps), hi=haze_step(a.hi, steps), span=a.hi - a.lo)
                     if a.name in self.haze_axes else a for a in self.axes)
        return replace(self, axes=axes, depth=float(steps))

    def distance(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Euclidean distance of parameter vectors (Eq. 3.29's ‖x − x′‖ in the basis's parameter space)."""
        return np.linalg.norm(np.asarray(p, dtype=np.float64) - np.asarray(q, dtype=np.float64), axis=-1)


# -- the four bases -------------------------------------------------------------------------------------------

def haze_step(level: float, steps: float) -> float:
    """Opacity per reference step that accumulates to ``level`` over ``steps`` steps: 1 − (1 − level)^(1/steps)."""
    return float(1.0 - (1.0 - min(float(level), 1.0 - 1e-12)) ** (1.0 / max(float(steps), 1.0)))


def _gauss(mu: float, sigma: float, a: float, b: float = 0.0) -> dict[str, float]:
    return {"mu": float(mu), "sigma": float(sigma), "a": float(a), "b": float(b)}


def _ramp(a: float, length: float, c: float, end: float) -> dict[str, float]:
    return {"a": float(a), "b": float(a + length), "c": float(c), "m": float((end - c) / length)}


def _ramp_read(r: dict[str, Any]) -> list[float]:
    length = float(r["b"]) - float(r["a"])
    m = float(r["m"]) if r.get("m") is not None else 1.0 / length
    return [float(r["a"]), length, float(r.get("c", 0.0)), float(r.get("c", 0.0)) + length * m]


GAUSSIAN = ParameterSpace(
    "gaussian",
    (Axis("mu", 0.0, 1.0, 6), Axis("sigma", _Q, 1.0, 6), Axis("a", 0.5, 1.0, 3), Axis("b", 0.0, 1 / 3, 2)),
    lambda p: {"kind": "gaussian", **_gauss(*p)},
    lambda j: [j["mu"], j["sigma"], j.get("a", 1.0), j.get("b", 0.0)],
    haze_axes=("b",),
)

RAMP = ParameterSpace(
    "ramp",
    (Axis("a", 0.0, 1.0, 6), Axis("length", _Q, 0.5, 3), Axis("c", 0.0, 1 / 3, 2), Axis("end", 0.0, 1.0, 6)),
    lambda p: {"kind": "ramp", **_ramp(*p)},
    _ramp_read,
    haze_axes=("c",),
)

DOUBLE_GAUSSIAN = ParameterSpace(
    "double_gaussian",
    (Axis("g1/mu", 0.0, 1.0, 5), Axis("g1/sigma", _Q, 1.0, 5), Axis("g1/a", 0.8, 1.0, 2),
     Axis("g2/mu", 0.0, 1.0, 5), Axis("g2/sigma", _Q, 1.0, 5), Axis("g2/a", 0.8, 1.0, 2)),
    lambda p: {"kind": "double_gaussian", "g1": _gauss(*p[0:3]), "g2": _gauss(*p[3:6])},
    lambda j: [j["g1"]["mu"], j["g1"]["sigma"], j["g1"].get("a", 1.0),
               j["g2"]["mu"], j["g2"]["sigma"], j["g2"].get("a", 1.0)],
)

RAMP_GAUSSIAN = ParameterSpace(
    "ramp_gaussian",
    (Axis("ramp/a", 0.0, 1.0, 5), Axis("ramp/length", _Q, 0.2, 2), Axis("ramp/end", 0.0, 1.0, 5),
     Axis("gaussian/mu", 0.0, 1.0, 5), Axis("gaussian/sigma", _Q, 1.0, 5), Axis("gaussian/a", 0.5, 1.0, 2)),
    lambda p: {"kind": "ramp_gaussian", "ramp": _ramp(p[0], p[1], 0.0, p[2]), "gaussian": _gauss(*p[3:6])},
    lambda j: [*(_ramp_read(j["ramp"])[i] for i in (0, 1, 3)),
               j["gaussian"]["mu"], j["gaussian"]["sigma"], j["gaussian"].get("a", 1.0)],
)

SPACES: dict[str, ParameterSpace] = {s.kind: s for s in (GAUSSIAN, RAMP, DOUBLE_GAUSSIAN, RAMP_GAUSSIAN)}


def space(kind: str) -> ParameterSpace:
    """The parameter space of a basis kind.

    Raises:
        ValueError: unknown kind.
    """
    try:
        return SPACES[kind]
    except KeyError:
        raise ValueError(f"unknown basis {kind!r}; expected one of {sorted(SPACES)}") from None
