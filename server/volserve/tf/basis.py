"""Basis transfer functions of the thesis (Section 3.3, Eqs. 3.20–3.23) on the domain normalised to [0, 1].

A basis gives the opacity curve of a TF with four to eight parameters, which is
what the TF search varies. ``basis(x)`` returns the raw function value f(x);
the opacity is ``clamp(f, 0, 1)`` (:func:`opacity`) because offsets ``b``/``c``
and steep ramps can leave [0, 1].

JSON form (parameters named as in the thesis)::

    {"kind": "gaussian", "mu": 0.5, "sigma": 0.1, "a": 1.0, "b": 0.0}
    {"kind": "ramp", "a": 0.2, "b": 0.6, "c": 0.0, "m": 2.5}
    {"kind": "double_gaussian", "g1": {mu, sigma, a, b}, "g2": {mu, sigma, a, b}}
    {"kind": "ramp_gaussian", "ramp": {a, b, c, m}, "gaussian": {mu, sigma, a, b}}

Defaults: Gaussian ``a = 1``, ``b = 0``; ramp ``c = 0`` and ``m = 1/(b − a)``
(a ramp from 0 up to 1 between a and b).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from .errors import TFError, number, obj, only_keys, pointer


def _set_floats(inst: Any, names: tuple[str, ...]) -> None:
    """Coerce the named fields of a frozen dataclass to finite floats, reporting the field's pointer."""
    for name in names:
        object.__setattr__(inst, name, number(getattr(inst, name), "/" + name))


@dataclass(frozen=True)
class Gaussian:
    """f(x) = a·exp(−((x − µ)/σ)²) + b (thesis Eq. 3.20): amplitude a, offset b, position µ, width σ."""

    mu: float
    sigma: float
    a: float = 1.0
    b: float = 0.0
    kind: ClassVar[str] = "gaussian"

    def __post_init__(self) -> None:
        _set_floats(self, ("mu", "sigma", "a", "b"))
        if self.sigma <= 0:
            raise TFError("sigma must be positive", "/sigma")

    def __call__(self, x: ArrayLike) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        return self.a * np.exp(-(((x - self.mu) / self.sigma) ** 2)) + self.b

    def params_json(self) -> dict[str, float]:
        return {"mu": self.mu, "sigma": self.sigma, "a": self.a, "b": self.b}

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind, **self.params_json()}

    @classmethod
    def from_params(cls, value: Any, path: str = "") -> Gaussian:
        """Build from a parameter object (no ``kind``); errors carry pointers relative to ``path``."""
        o = obj(value, path)
        only_keys(o, ("mu", "sigma", "a", "b"), path)
        for key in ("mu", "sigma"):
            if key not in o:
                raise TFError(f"missing {key!r}", pointer(path, key))
        try:
            return cls(o["mu"], o["sigma"], o.get("a", 1.0), o.get("b", 0.0))
        except TFError as e:
            raise e.under(path) from None


@dataclass(frozen=True)
class Ramp:
    """f(x) = c if x < a; c + (b − a)·m if x > b; c + (x − a)·m otherwise (thesis Eq. 3.21)."""

    a: float
    b: float
    c: float = 0.0
    #: None means 1/(b − a): a ramp rising by exactly 1 between a and b.
    m: float | None = None
    kind: ClassVar[str] = "ramp"

    def __post_init__(self) -> None:
        _set_floats(self, ("a", "b", "c"))
        if self.b < self.a:
            raise TFError("the ramp must end (b) at or after its start (a)", "/b")
        if self.m is None:
            if self.b == self.a:
                raise TFError("'m' is required when a == b (the default 1/(b − a) is undefined)", "/m")
            object.__setattr__(self, "m", 1.0 / (self.b - self.a))
        _set_floats(self, ("m",))

    def __call__(self, x: ArrayLike) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        # Clipping x to [a, b] is Eq. 3.21 exactly: below a the ramp holds c, above b it holds c + (b − a)m.
        return self.c + (np.clip(x, self.a, self.b) - self.a) * self.m

    def params_json(self) -> dict[str, float]:
        return {"a": self.a, "b": self.b, "c": self.c, "m": self.m}

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind, **self.params_json()}

    @classmethod
    def from_params(cls, value: Any, path: str = "") -> Ramp:
        o = obj(value, path)
        only_keys(o, ("a", "b", "c", "m"), path)
        for key in ("a", "b"):
            if key not in o:
                raise TFError(f"missing {key!r}", pointer(path, key))
        try:
            return cls(o["a"], o["b"], o.get("c", 0.0), o.get("m"))
        except TFError as e:
            raise e.under(path) from None


@dataclass(frozen=True)
class DoubleGaussian:
    """f(x) = max(G1(x), G2(x)) (thesis Eq. 3.22): two separately placed hot spots."""

    g1: Gaussian
    g2: Gaussian
    kind: ClassVar[str] = "double_gaussian"

    def __call__(self, x: ArrayLike) -> np.ndarray:
        return np.maximum(self.g1(x), self.g2(x))

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind, "g1": self.g1.params_json(), "g2": self.g2.params_json()}

    @classmethod
    def from_params(cls, value: Any, path: str = "") -> DoubleGaussian:
        o = obj(value, path)
        only_keys(o, ("g1", "g2"), path)
        parts = []
        for key in ("g1", "g2"):
            if key not in o:
                raise TFError(f"missing {key!r}", pointer(path, key))
            parts.append(Gaussian.from_params(o[key], pointer(path, key)))
        return cls(*parts)


@dataclass(frozen=True)
class RampGaussian:
    """f(x) = max(R(x), G(x)) (thesis Eq. 3.23): a ramp with a Gaussian accentuating one range."""

    ramp: Ramp
    gaussian: Gaussian
    kind: ClassVar[str] = "ramp_gaussian"

    def __call__(self, x: ArrayLike) -> np.ndarray:
        return np.maximum(self.ramp(x), self.gaussian(x))

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind, "ramp": self.ramp.params_json(), "gaussian": self.gaussian.params_json()}

    @classmethod
    def from_params(cls, value: Any, path: str = "") -> RampGaussian:
        o = obj(value, path)
        only_keys(o, ("ramp", "gaussian"), path)
        for key in ("ramp", "gaussian"):
            if key not in o:
                raise TFError(f"missing {key!r}", pointer(path, key))
        return cls(Ramp.from_params(o["ramp"], pointer(path, "ramp")),
                   Gaussian.from_params(o["gaussian"], pointer(path, "gaussian")))


Basis = Gaussian | Ramp | DoubleGaussian | RampGaussian

#: JSON ``kind`` → class.
BASIS_KINDS: dict[str, type[Basis]] = {cls.kind: cls for cls in (Gaussian, Ramp, DoubleGaussian, RampGaussian)}


def basis_from_json(value: Any) -> Basis:
    """Parse a basis object (with ``kind``); TFError paths are relative to the basis object."""
    o = obj(value, "")
    if "kind" not in o:
        raise TFError(f"missing 'kind'; expected one of {sorted(BASIS_KINDS)}", "/kind")
    kind = o["kind"]
    cls = BASIS_KINDS.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise TFError(f"unknown basis kind {kind!r}; expected one of {sorted(BASIS_KINDS)}", "/kind")
    params: Mapping[str, Any] = {k: v for k, v in o.items() if k != "kind"}
    return cls.from_params(params, "")


def opacity(basis: Basis, x: ArrayLike) -> np.ndarray:
    """Opacity per reference step at normalised values ``x``: the basis value clamped to [0, 1]."""
    return np.clip(basis(x), 0.0, 1.0)


@dataclass(frozen=True)
class ParamSpec:
    """One basis parameter as an editor offers it: default and slider range on the normalised domain.

    The range is what an editor shows, not what the model accepts (the model only refuses
    what makes no sense, e.g. sigma <= 0); nested parameters are dotted (``g1.mu``).
    """

    name: str
    default: float
    min: float
    max: float

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "default": self.default, "min": self.min, "max": self.max}


def _gaussian_params(prefix: str = "", mu: float = 0.5, sigma: float = 0.1) -> tuple[ParamSpec, ...]:
    return (ParamSpec(prefix + "mu", mu, 0.0, 1.0), ParamSpec(prefix + "sigma", sigma, 0.001, 1.0),
            ParamSpec(prefix + "a", 1.0, 0.0, 1.0), ParamSpec(prefix + "b", 0.0, -1.0, 1.0))


def _ramp_params(prefix: str = "", a: float = 0.2, b: float = 1.0) -> tuple[ParamSpec, ...]:
    # m defaults to 1/(b - a): the ramp rises by exactly 1 between a and b.
    return (ParamSpec(prefix + "a", a, 0.0, 1.0), ParamSpec(prefix + "b", b, 0.0, 1.0),
            ParamSpec(prefix + "c", 0.0, -1.0, 1.0), ParamSpec(prefix + "m", round(1.0 / (b - a), 6), 0.0, 100.0))


#: kind -> its parameters (server.hello ``capabilities.basis``); the defaults form a valid basis.
BASIS_PARAMS: dict[str, tuple[ParamSpec, ...]] = {
    "gaussian": _gaussian_params(),
    "ramp": _ramp_params(),
    "double_gaussian": _gaussian_params("g1.", mu=0.3, sigma=0.05) + _gaussian_params("g2.", mu=0.7, sigma=0.05),
    "ramp_gaussian": _ramp_params("ramp.", a=0.5, b=1.0) + _gaussian_params("gaussian.", mu=0.3, sigma=0.05),
}


def default_basis_json(kind: str) -> dict[str, Any]:
    """The basis JSON of ``kind`` with every parameter at its :data:`BASIS_PARAMS` default."""
    out: dict[str, Any] = {"kind": kind}
    for p in BASIS_PARAMS[kind]:
        *groups, leaf = p.name.split(".")
        node = out
        for g in groups:
            node = node.setdefault(g, {})
        node[leaf] = p.default
    return out
