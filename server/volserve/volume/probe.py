"""Values under world points (``volume.probe``): what a person reads under the cursor, in data units.

World space is the renderers' (LPS centred on the volume, proto/README.md): a point w lies at
volume-frame q = Rᵀ w (R the direction), at continuous voxel index q / spacing + (n − 1)/2, and
at patient position w + centre (LPS millimetres). The value is trilinear (what the renderers
sample) or the nearest voxel's; points outside the voxel centres' box give null.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .model import Volume

#: Points per call (the wire bound: proto/schemas/volume.json).
MAX_POINTS = 1024
INTERPOLATIONS = ("linear", "nearest")


def voxel_index(volume: Volume, points: np.ndarray) -> np.ndarray:
    """Continuous (i, j, k) of world points (N, 3)."""
    q = np.asarray(points, dtype=np.float64) @ np.asarray(volume.direction, dtype=np.float64)   # rows: Rᵀ w
    return q / np.asarray(volume.spacing) + (np.asarray(volume.dims, dtype=np.float64) - 1.0) / 2.0


def _trilinear(data: np.ndarray, xi: np.ndarray) -> np.ndarray:
    n = np.array(data.shape[::-1], dtype=np.float64)
    xi = np.clip(xi, 0.0, n - 1.0)
    i0 = np.minimum(np.floor(xi), np.maximum(n - 2, 0)).astype(np.intp)
    f = xi - i0
    i1 = np.minimum(i0 + 1, (n - 1).astype(np.intp))
    out = np.zeros(len(xi))
    for dz in (0, 1):
        for dy in (0, 1):
            for dx in (0, 1):
                w = ((f[:, 0] if dx else 1 - f[:, 0]) * (f[:, 1] if dy else 1 - f[:, 1])
                     * (f[:, 2] if dz else 1 - f[:, 2]))
                x = i1[:, 0] if dx else i0[:, 0]
                y = i1[:, 1] if dy else i0[:, 1]
                z = i1[:, 2] if dz else i0[:, 2]
                out += w * data[z, y, x].astype(np.float64)
    return out


def probe(volume: Volume, points: Sequence[Sequence[float]], interpolation: str = "linear") -> dict:
    """``{values, voxels, patient}`` for world ``points``: the value (data units, null outside),
    the continuous voxel index and the LPS patient position of each point."""
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"interpolation must be one of {INTERPOLATIONS}")
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    xi = voxel_index(volume, p)
    n = np.asarray(volume.dims, dtype=np.float64)
    inside = np.all((xi >= -1e-6) & (xi <= n - 1 + 1e-6), axis=1)
    if interpolation == "nearest":
        values = volume.data[tuple(np.clip(np.rint(xi[:, a]), 0, n[a] - 1).astype(np.intp) for a in (2, 1, 0))]
        values = values.astype(np.float64)
    else:
        values = _trilinear(volume.data, xi)
    patient = p + volume.center
    return {"values": [float(v) if ok else None for v, ok in zip(values, inside)],
            "voxels": [[float(c) for c in row] for row in xi],
            "patient": [[float(c) for c in row] for row in patient]}
