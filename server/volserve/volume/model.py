"""The in-memory volume: a C-order (Z, Y, X) scalar array plus physical spacing and orientation.

Orientation follows ITK (and DICOM): patient coordinates are **LPS** (+x toward the patient's
left, +y posterior, +z superior), and a voxel's centre lies at
``origin + direction @ (spacing * (i, j, k))``: ``direction`` is orthonormal and its columns
are the LPS directions of the voxel axes i (x), j (y), k (z). Files that carry no orientation
read as the identity (i → L, j → P, k → S), ITK's convention for them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..versions import next_version

#: dtypes a volume may hold; everything else is converted by the readers.
SUPPORTED_DTYPES = (np.dtype("u1"), np.dtype("u2"), np.dtype("i2"), np.dtype("f4"))

#: The patient coordinate system of ``origin`` and ``direction`` (and of the renderers' world space).
SPACE = "LPS"
IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
#: How far ``direction`` may be from orthonormal (readers orthonormalise what files give).
ORTHONORMAL_TOLERANCE = 1e-4

class VolumeError(ValueError):
    """A volume could not be read or built; the message names the file and the problem."""


@dataclass(eq=False)
class Volume:
    """A scalar field sampled on a regular grid.

    ``data`` is C-order with shape (Z, Y, X): X varies fastest, as in raw files.
    ``spacing`` is the physical size of one voxel along (X, Y, Z). Float volumes
    never hold NaN or Inf: readers replace them (see :func:`sanitize`) so every
    renderer and the histogram see finite values. ``direction`` (rows of a 3x3
    orthonormal matrix whose columns are the voxel axes in LPS) and ``origin`` (LPS
    position of voxel (0, 0, 0)) place the grid in patient space; ``orientation`` says
    where they came from (``default`` when the file carries none).
    """

    data: np.ndarray
    spacing: tuple[float, float, float] = (1.0, 1.0, 1.0)
    name: str = "volume"
    source: str | None = None
    #: Non-finite voxels replaced at load (0 for integer data).
    nonfinite_replaced: int = 0
    direction: tuple[tuple[float, float, float], ...] = IDENTITY
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: Where direction and origin came from: "default", "nifti-sform", "dicom", "nrrd", ...
    orientation: str = "default"
    #: Bumped only by :meth:`replace_data`: resources key on it.
    version: int = field(default_factory=next_version)

    def __post_init__(self) -> None:
        if self.data.ndim != 3:
            raise VolumeError(f"{self.name}: expected a 3D array, got shape {self.data.shape}")
        if self.data.dtype not in SUPPORTED_DTYPES:
            raise VolumeError(f"{self.name}: unsupported dtype {self.data.dtype}; use u1, u2, i2 or f4")
        if min(self.data.shape) < 2:
            raise VolumeError(f"{self.name}: every dimension needs at least 2 voxels, got {self.dims}")
        sp = tuple(float(s) for s in self.spacing)
        if len(sp) != 3 or not all(np.isfinite(s) and s > 0 for s in sp):
            raise VolumeError(f"{self.name}: spacing must be three positive finite numbers, got {self.spacing}")
        self.spacing = sp  # type: ignore[assignment]
        self.direction, self.origin = check_orientation(self.direction, self.origin, self.name)
        self.data = np.ascontiguousarray(self.data)
        if self.data.dtype.kind == "f" and self.nonfinite_replaced == 0:
            self.data, self.nonfinite_replaced = sanitize(self.data)
        self._range: tuple[float, float] | None = None

    @property
    def dims(self) -> tuple[int, int, int]:
        """Grid size as (X, Y, Z)."""
        z, y, x = self.data.shape
        return (x, y, z)

    @property
    def extent(self) -> np.ndarray:
        """Physical size of the box spanned by the voxel centres, along (X, Y, Z)."""
        return (np.array(self.dims, dtype=np.float64) - 1.0) * np.array(self.spacing)

    @property
    def value_range(self) -> tuple[float, float]:
        """(min, max) of the voxel values; cached because volumes are immutable between versions."""
        if self._range is None:
            self._range = (float(self.data.min()), float(self.data.max()))
        return self._range

    @property
    def nbytes(self) -> int:
        return int(self.data.nbytes)

    @property
    def center(self) -> np.ndarray:
        """LPS position of the box centre: world space (the renderers') is LPS shifted by it."""
        half = (np.array(self.dims, dtype=np.float64) - 1.0) * 0.5 * np.array(self.spacing)
        return np.asarray(self.origin, dtype=np.float64) + np.asarray(self.direction) @ half

    def replace_data(self, data: np.ndarray) -> None:
        """Swap the voxels in place (e.g. after an upload); the one place the version is bumped."""
        self.data = np.ascontiguousarray(data)
        self.__post_init__()
        self.version = next_version()

    def describe(self) -> dict:
        """JSON-ready summary used by ``volume.info``."""
        lo, hi = self.value_range
        return {
            "name": self.name,
            "dims": list(self.dims),
            "dtype": self.data.dtype.str.lstrip("<>|="),
            "spacing": list(self.spacing),
            "value_range": [lo, hi],
            "bytes": self.nbytes,
            "nonfinite_replaced": self.nonfinite_replaced,
            "orientation": orientation_json(self.direction, self.origin, self.orientation, self.center),
        }


def check_orientation(direction, origin, name: str = "volume") -> tuple[tuple[tuple[float, float, float], ...],
                                                                        tuple[float, float, float]]:
    """Direction as a tuple of three rows (orthonormal, finite) and origin as three finite floats."""
    try:
        d = np.asarray(direction, dtype=np.float64)
        o = np.asarray(origin, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise VolumeError(f"{name}: direction must be 3x3 numbers and origin three numbers") from e
    if d.shape != (3, 3) or o.shape != (3,) or not (np.isfinite(d).all() and np.isfinite(o).all()):
        raise VolumeError(f"{name}: direction must be a finite 3x3 matrix and origin three finite numbers")
    if np.abs(d.T @ d - np.eye(3)).max() > ORTHONORMAL_TOLERANCE:
        raise VolumeError(f"{name}: direction {d.tolist()} is not orthonormal")
    return (tuple(tuple(float(v) for v in row) for row in d),  # type: ignore[return-value]
            tuple(float(v) for v in o))  # type: ignore[return-value]


def axis_codes(direction) -> str:
    """Where each voxel axis points, as letters of the nearest patient direction: ``LPS`` for the
    identity, ``RPI`` for i → right, j → posterior, k → inferior (nibabel's aff2axcodes, in LPS)."""
    d = np.asarray(direction, dtype=np.float64)
    out = ""
    for a in range(3):
        col = d[:, a]
        m = int(np.argmax(np.abs(col)))
        out += ("LR", "PA", "SI")[m][0 if col[m] > 0 else 1]
    return out


def orientation_json(direction, origin, source: str, center) -> dict:
    """``volume.info.orientation``: ``{space, direction (rows), origin, center, axes, source}``."""
    return {"space": SPACE, "direction": [list(r) for r in direction], "origin": list(origin),
            "center": [float(c) for c in center], "axes": axis_codes(direction), "source": source}


def sanitize(data: np.ndarray) -> tuple[np.ndarray, int]:
    """Replace NaN by the finite minimum and ±Inf by the finite max/min.

    Why: a single NaN poisons trilinear filtering, min-max bricks and the
    histogram; replacing it by the minimum keeps it "empty" under typical TFs.
    An all-non-finite volume becomes zeros.
    """
    finite = np.isfinite(data)
    bad = int(data.size - np.count_nonzero(finite))
    if bad == 0:
        return data, 0
    out = data.copy()
    if not finite.any():
        out[...] = 0
        return out, bad
    lo = data[finite].min()
    hi = data[finite].max()
    out[np.isnan(out)] = lo
    out[np.isposinf(out)] = hi
    out[np.isneginf(out)] = lo
    return out, bad
