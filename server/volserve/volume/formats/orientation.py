"""Orientation from what files carry: affines, direction cosines, anatomical space names → LPS.

Every reader turns its header into ``(spacing, direction, origin)`` in LPS (volume/model.py):
``direction`` orthonormal with the voxel axes i, j, k as columns, ``origin`` the centre of
voxel (0, 0, 0). Affines with shear or unequal handedness are orthonormalised by the polar
decomposition (the nearest orthonormal matrix, the one ITK and nibabel keep), so rendering
never has to deal with skewed grids; the residual is logged.
"""

from __future__ import annotations

import logging

import numpy as np

from ..model import IDENTITY, VolumeError

log = logging.getLogger(__name__)

#: RAS ↔ LPS: negate x and y (an involution, so the same matrix converts both ways).
RAS_TO_LPS = np.diag([-1.0, -1.0, 1.0])

#: NRRD ``space`` values (the format spec's, case-insensitive) → sign flips of x, y, z to reach LPS.
#: Scanner and plain right-handed spaces carry no anatomy: they are read as LPS, as ITK does.
NRRD_SPACES = {
    "left-posterior-superior": (1, 1, 1), "lps": (1, 1, 1),
    "right-anterior-superior": (-1, -1, 1), "ras": (-1, -1, 1),
    "left-anterior-superior": (1, -1, 1), "las": (1, -1, 1),
    "scanner-xyz": (1, 1, 1), "3d-right-handed": (1, 1, 1),
    "left-posterior-superior-time": (1, 1, 1), "lps-time": (1, 1, 1),
    "right-anterior-superior-time": (-1, -1, 1), "ras-time": (-1, -1, 1),
    "left-anterior-superior-time": (1, -1, 1), "las-time": (1, -1, 1),
    "scanner-xyz-time": (1, 1, 1), "3d-right-handed-time": (1, 1, 1),
}


def split_affine(m: np.ndarray, origin, path: str | Path, what: str) -> tuple[tuple[float, float, float],
                                                                             np.ndarray, np.ndarray]:
    """(spacing, orthonormal direction, origin) of an index → LPS map ``p = origin + m @ ijk``.

    Spacing is the column norms; the direction the polar factor of ``m / spacing``.

    Raises:
        VolumeError: a singular or non-finite matrix (the message names the file and ``what``).
    """
    m = np.asarray(m, dtype=np.float64)
    o = np.asarray(origin, dtype=np.float64)
    if m.shape != (3, 3) or not np.isfinite(m).all() or o.shape != (3,) or not np.isfinite(o).all():
        raise VolumeError(f"{path}: {what} is not a finite 3x3 matrix with a finite origin")
    spacing = np.linalg.norm(m, axis=0)
    if not (spacing > 0).all() or abs(np.linalg.det(m)) < 1e-12 * float(np.prod(spacing)):
        raise VolumeError(f"{path}: {what} is singular ({m.tolist()})")
    d = m / spacing
    u, _, vt = np.linalg.svd(d)
    q = u @ vt
    residual = float(np.abs(q - d).max())
    if residual > 1e-4:
        log.warning("%s: %s is sheared (%.3g from orthonormal); rendering its nearest rotation", path, what,
                    residual)
    return tuple(float(s) for s in spacing), q, o  # type: ignore[return-value]


def ras_affine_to_lps(affine: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(3x3 matrix, origin) of a 4x4 index → RAS affine (NIfTI's), in LPS."""
    a = np.asarray(affine, dtype=np.float64)
    return RAS_TO_LPS @ a[:3, :3], RAS_TO_LPS @ a[:3, 3]


def axes_direction(codes: str) -> np.ndarray:
    """The direction matrix of axis codes such as ``RPI`` (i → right, j → posterior, k → inferior)."""
    unit = {"L": (0, 1.0), "R": (0, -1.0), "P": (1, 1.0), "A": (1, -1.0), "S": (2, 1.0), "I": (2, -1.0)}
    d = np.zeros((3, 3))
    used = set()
    for a, c in enumerate(codes.upper()):
        axis, sign = unit[c]
        if axis in used:
            raise ValueError(f"axis codes {codes!r} name one patient axis twice")
        used.add(axis)
        d[axis, a] = sign
    return d


def default_orientation() -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(IDENTITY), np.zeros(3)
