"""World-space geometry shared by the planners and the float64 reference: the (cropped) volume box."""

from __future__ import annotations

import numpy as np


def box_bounds(extent: np.ndarray, crop) -> tuple[np.ndarray, np.ndarray]:
    """World-space box spanned by the voxel centres, intersected with the normalised crop box.

    ``extent`` is the volume's physical size (``Volume.extent``); world space is centred on it.
    """
    half = 0.5 * np.asarray(extent, dtype=np.float64)
    lo, hi = -half, half.copy()
    if crop is not None:
        cmin, cmax = (np.asarray(c, dtype=np.float64) for c in crop)
        lo, hi = -half + cmin * 2 * half, -half + cmax * 2 * half
    return lo, hi


def box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The eight corners (8, 3), corner i taking hi on axis a where bit a of i is set."""
    bits = (np.arange(8)[:, None] >> np.arange(3)[None, :]) & 1
    return np.where(bits == 1, hi[None, :], lo[None, :])


def unit_plane(normal, d: float) -> tuple[float, float, float, float]:
    """The half-space ``n·p + d >= 0`` with a unit normal: the same points, and a normal that
    survives float32 (a valid normal may be 1e-300 long). ``d`` may overflow to ±inf: a plane at
    infinity, keeping everything or nothing."""
    n = np.asarray(normal, dtype=np.float64)
    big = float(np.abs(n).max())             # first by the largest component: |n|² cannot underflow
    with np.errstate(over="ignore"):
        n, d = n / big, np.float64(d) / big
        norm = float(np.linalg.norm(n))
        return (*map(float, n / norm), float(d / norm))  # type: ignore[return-value]
