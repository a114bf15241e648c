"""Synthetic volumes with known content: test signals, closed-form references and demos.

Every generator samples [−1, 1]³ with ``size`` voxels per axis, voxel
centres on both ends (x_i = −1 + 2i/(size−1)), and returns a Volume with
spacing 2/(size−1), so physical coordinates are the formula's coordinates:
``Volume.extent`` is exactly 2 on every axis and a ball of radius 0.8 has a
physical radius of 0.8. Closed-form tests (chord length through the sphere,
slab thickness, ramp gradient) rely on this.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

import numpy as np

from .model import Volume, VolumeError

#: Largest ``size`` :func:`make_synthetic` accepts: 512³ f4 is 512 MiB, the
#: most one request should be able to make the server allocate.
MAX_SIZE = 512

_AXES = {"x": 2, "y": 1, "z": 0}  # axis name → array axis of a (Z, Y, X) array


def _check(ok: bool, kind: str, param: str, why: str) -> None:
    if not ok:
        raise VolumeError(f"synthetic {kind!r}: parameter {param!r} {why}")


def _check_size(kind: str, size: int, minimum: int = 2) -> None:
    _check(isinstance(size, (int, np.integer)) and not isinstance(size, bool), kind, "size", "must be an integer")
    _check(minimum <= size <= MAX_SIZE, kind, "size", f"must be in [{minimum}, {MAX_SIZE}], got {size}")


def _check_axis(kind: str, axis: str) -> None:
    _check(axis in _AXES, kind, "axis", f"must be one of 'x', 'y', 'z', got {axis!r}")


def _coords(size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Open grids (z, y, x) of voxel-centre coordinates on [−1, 1], broadcastable to (Z, Y, X).

    float64 so the formulas match their reference to rounding; the results are cast to f4.
    """
    c = np.linspace(-1.0, 1.0, size)
    return c[:, None, None], c[None, :, None], c[None, None, :]


def _volume(data: np.ndarray, kind: str, **params: Any) -> Volume:
    size = data.shape[0]
    step = 2.0 / (size - 1)
    args = ", ".join(f"{k}={v!r}" for k, v in params.items())
    return Volume(np.ascontiguousarray(data), spacing=(step, step, step), name=kind,
                  source=f"synthetic:{kind}({args})")


def marschner_lobb(size: int = 41, fm: float = 6.0, alpha: float = 0.25) -> Volume:
    """Marschner–Lobb test signal: a slow z-ramp modulated by rings of frequency fm (f4 in [0, 1]).

    ρ(x,y,z) = (1 − sin(πz/2) + α(1 + ρr(√(x²+y²)))) / (2(1+α)),
    ρr(r) = cos(2π fm cos(πr/2))  (Marschner & Lobb 1994). The standard
    test uses 41³ samples, fm = 6, α = 0.25: nearly at the Nyquist limit, so
    reconstruction-filter artefacts show.
    """
    _check_size("marschner_lobb", size)
    _check(np.isfinite(fm) and fm >= 0, "marschner_lobb", "fm", f"must be >= 0, got {fm}")
    _check(np.isfinite(alpha) and alpha >= 0, "marschner_lobb", "alpha", f"must be >= 0, got {alpha}")
    z, y, x = _coords(size)
    r = np.sqrt(x * x + y * y)
    rho_r = np.cos(2.0 * np.pi * fm * np.cos(np.pi * r / 2.0))
    rho = (1.0 - np.sin(np.pi * z / 2.0) + alpha * (1.0 + rho_r)) / (2.0 * (1.0 + alpha))
    return _volume(rho.astype(np.float32), "marschner_lobb", size=size, fm=fm, alpha=alpha)


def marschner_lobb_value(x: float, y: float, z: float, fm: float = 6.0, alpha: float = 0.25) -> float:
    """The Marschner–Lobb function at one point: the continuous reference for reconstruction tests."""
    rho_r = np.cos(2.0 * np.pi * fm * np.cos(np.pi * np.hypot(x, y) / 2.0))
    return float((1.0 - np.sin(np.pi * z / 2.0) + alpha * (1.0 + rho_r)) / (2.0 * (1.0 + alpha)))


def shells(size: int = 64, n: int = 3) -> Volume:
    """Nested spherical shells: shell k (1..n) at radius 0.9·k/n peaks at value k/n (f4).

    Each shell is a Gaussian profile in r with σ = 0.15/n, so shells are
    smooth (finite gradients) and separate; the maximum over shells is taken
    so a voxel's value tells which shell it belongs to.
    """
    _check_size("shells", size)
    _check(isinstance(n, (int, np.integer)) and not isinstance(n, bool) and 1 <= n <= 32,
           "shells", "n", f"must be an integer in [1, 32], got {n!r}")
    z, y, x = _coords(size)
    r = np.sqrt(x * x + y * y + z * z)
    sigma = 0.15 / n
    out = np.zeros((size, size, size), dtype=np.float64)
    for k in range(1, n + 1):
        np.maximum(out, (k / n) * np.exp(-0.5 * ((r - 0.9 * k / n) / sigma) ** 2), out=out)
    return _volume(out.astype(np.float32), "shells", size=size, n=n)


#: Phantom parts, painted in order (later parts overwrite earlier ones, so each
#: voxel holds exactly one material value): (value, shape, centre, semi-axes).
#: Cylinders are infinite along their axis within the semi-axis length.
PHANTOM_PARTS: tuple[tuple[int, str, tuple[float, float, float], tuple[float, float, float]], ...] = (
    (60, "ellipsoid", (0.0, 0.0, 0.0), (0.85, 0.7, 0.9)),      # body
    (120, "ellipsoid", (0.0, 0.0, 0.0), (0.7, 0.55, 0.75)),    # soft tissue
    (200, "ellipsoid", (-0.3, 0.1, 0.2), (0.2, 0.15, 0.3)),    # dense organ
    (90, "ellipsoid", (0.35, -0.15, -0.1), (0.18, 0.25, 0.2)),  # low-density cavity
    (250, "cylinder_z", (0.25, 0.25, 0.0), (0.08, 0.08, 0.8)),  # bone / contrast vessel along z
    (160, "cylinder_x", (0.0, -0.3, 0.4), (0.6, 0.06, 0.06)),   # vessel along x
    (30, "ellipsoid", (0.0, 0.3, -0.4), (0.12, 0.12, 0.12)),    # air pocket
)


def phantom(size: int = 64) -> Volume:
    """Multi-material phantom: overlapping ellipsoids and cylinders with distinct u1 values.

    Materials are listed in :data:`PHANTOM_PARTS`; background is 0. Edges are
    sharp (binary per part), which makes material boundaries easy to find with
    a TF and exercises gradient estimation at steps.
    """
    _check_size("phantom", size)
    z, y, x = _coords(size)
    out = np.zeros((size, size, size), dtype=np.uint8)
    for value, shape, (cx, cy, cz), (ax, ay, az) in PHANTOM_PARTS:
        dx, dy, dz = (x - cx) / ax, (y - cy) / ay, (z - cz) / az
        if shape == "ellipsoid":
            inside = dx * dx + dy * dy + dz * dz <= 1.0
        elif shape == "cylinder_z":
            inside = (dx * dx + dy * dy <= 1.0) & (np.abs(dz) <= 1.0)
        else:  # cylinder_x
            inside = (dy * dy + dz * dz <= 1.0) & (np.abs(dx) <= 1.0)
        out[np.broadcast_to(inside, out.shape)] = value
    return _volume(out, "phantom", size=size)


def sphere(size: int = 64, radius: float = 0.8, value: float = 1.0) -> Volume:
    """Homogeneous ball: ``value`` where x²+y²+z² ≤ radius², 0 outside (f4).

    The closed-form reference: a ray through the centre crosses 2·radius of
    constant extinction.
    """
    _check_size("sphere", size)
    _check(np.isfinite(radius) and radius > 0, "sphere", "radius", f"must be > 0, got {radius}")
    _check(np.isfinite(value), "sphere", "value", f"must be finite, got {value}")
    z, y, x = _coords(size)
    inside = x * x + y * y + z * z <= radius * radius
    return _volume(np.where(inside, np.float32(value), np.float32(0.0)).astype(np.float32),
                   "sphere", size=size, radius=radius, value=value)


def slab(size: int = 64, thickness: float = 0.5, axis: str = "z", value: float = 1.0) -> Volume:
    """Homogeneous slab: ``value`` where |coordinate along axis| ≤ thickness/2, 0 elsewhere (f4).

    A ray along ``axis`` crosses exactly ``thickness`` of material: Beer–Lambert in closed form.
    """
    _check_size("slab", size)
    _check(np.isfinite(thickness) and thickness > 0, "slab", "thickness", f"must be > 0, got {thickness}")
    _check_axis("slab", axis)
    _check(np.isfinite(value), "slab", "value", f"must be finite, got {value}")
    coord = _coords(size)[_AXES[axis]]
    inside = np.broadcast_to(np.abs(coord) <= thickness / 2.0, (size, size, size))
    return _volume(np.where(inside, np.float32(value), np.float32(0.0)).astype(np.float32),
                   "slab", size=size, thickness=thickness, axis=axis, value=value)


def ramp(size: int = 32, axis: str = "x") -> Volume:
    """Linear ramp from 0 at coordinate −1 to 1 at +1 along ``axis`` (f4).

    Trilinear reconstruction reproduces it exactly, so any error is the renderer's.
    """
    _check_size("ramp", size)
    _check_axis("ramp", axis)
    coord = _coords(size)[_AXES[axis]]
    data = np.broadcast_to((coord + 1.0) / 2.0, (size, size, size)).astype(np.float32)
    return _volume(data, "ramp", size=size, axis=axis)


#: Generators by kind; the kind is the function name and the Volume's name.
SYNTHETIC: dict[str, Callable[..., Volume]] = {
    f.__name__: f for f in (marschner_lobb, shells, phantom, sphere, slab, ramp)
}


def _params(kind: str) -> dict[str, Any]:
    return {p.name: p.default for p in inspect.signature(SYNTHETIC[kind]).parameters.values()}


def _coerce(kind: str, name: str, value: Any, default: Any) -> Any:
    """Check a JSON parameter against the type of its default (ints stay ints, floats accept ints)."""
    if isinstance(default, str):
        _check(isinstance(value, str), kind, name, f"must be a string, got {value!r}")
    elif isinstance(default, int):
        # bool is an int in Python but never a meaningful size or count.
        _check(not isinstance(value, bool) and (isinstance(value, int) or
                                                (isinstance(value, float) and value.is_integer())),
               kind, name, f"must be an integer, got {value!r}")
        return int(value)
    elif isinstance(default, float):
        _check(not isinstance(value, bool) and isinstance(value, (int, float)),
               kind, name, f"must be a number, got {value!r}")
        _check(bool(np.isfinite(value)), kind, name, f"must be finite, got {value!r}")
        return float(value)
    return value


def make_synthetic(spec: dict) -> Volume:
    """Build a synthetic volume from ``{"kind": name, "size": int, ...other parameters}``.

    Raises:
        VolumeError: unknown kind, unknown parameter, or a value of the wrong
            type or out of range; the message names the parameter.
    """
    if not isinstance(spec, dict):
        raise VolumeError(f"synthetic spec must be an object, got {type(spec).__name__}")
    kind = spec.get("kind")
    if kind not in SYNTHETIC:
        raise VolumeError(f"synthetic: parameter 'kind' must be one of {', '.join(SYNTHETIC)}, got {kind!r}")
    defaults = _params(kind)
    args = {k: v for k, v in spec.items() if k != "kind"}
    unknown = sorted(set(args) - set(defaults))
    if unknown:
        raise VolumeError(f"synthetic {kind!r}: unknown parameter {unknown[0]!r}; "
                          f"accepts {', '.join(defaults) or 'none'}")
    kwargs = {k: _coerce(kind, k, v, defaults[k]) for k, v in args.items()}
    return SYNTHETIC[kind](**kwargs)


def describe_synthetic() -> list[dict]:
    """The synthetic kinds for clients: ``[{kind, description, params: {name: default}}]``."""
    return [
        {"kind": kind, "description": inspect.getdoc(f).splitlines()[0], "params": _params(kind)}
        for kind, f in SYNTHETIC.items()
    ]
