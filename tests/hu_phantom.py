"""A CT head phantom in Hounsfield units (int16), for the modality heuristic and the CT presets.

Air −1000 around a head (an ellipsoid of soft tissue 40 HU), a skull shell of 1000 HU, brain
35 HU with ventricles of CSF 8 HU, Gaussian noise of 12 HU, and −3024 padding outside the
circular field of view, as scanners store it.
"""

from __future__ import annotations

import numpy as np


def hu_head(size: int = 64, seed: int = 3, offset: int = 0) -> np.ndarray:
    """(Z, Y, X) int16 in HU (plus ``offset``: 1024 gives cthead's convention, air at 24)."""
    n = size
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, n),) * 3, indexing="ij")
    vol = np.full((n, n, n), -1000.0)
    head = (x / 0.8) ** 2 + (y / 0.9) ** 2 + (z / 0.85) ** 2
    vol[head <= 1.0] = 40.0                                     # scalp and soft tissue
    vol[head <= 0.85] = 1000.0                                  # skull
    vol[head <= 0.7] = 35.0                                     # brain
    vent = (x / 0.15) ** 2 + ((y + 0.1) / 0.3) ** 2 + (z / 0.2) ** 2
    vol[vent <= 1.0] = 8.0                                      # ventricles (CSF)
    vol += np.random.default_rng(seed).normal(0.0, 12.0, vol.shape)
    vol[x ** 2 + y ** 2 > 1.0] = -3024.0                        # outside the field of view
    return (np.round(vol) + offset).astype(np.int16)
