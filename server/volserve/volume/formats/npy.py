"""NumPy ``.npy`` arrays (and ``.npz`` archives holding one array), shaped (Z, Y, X)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..model import Volume, VolumeError
from .common import library_errors, make_volume, require_file, spacing_or_default
from . import mapped


def read_npy(path: str | Path, spacing: Sequence[float] | None = None) -> Volume:
    """Read a 3D array saved by numpy; the array is (Z, Y, X) as a Volume holds it.

    Pickled object arrays are refused (``allow_pickle=False``): a dataset
    file must not be able to run code on the server.
    """
    path = Path(path)
    require_file(path)
    with library_errors(path, "NumPy data"):
        # .npy maps (no copy unless the dtype needs converting); .npz members are read.
        loaded = np.load(str(path), allow_pickle=False, mmap_mode="r" if mapped.ENABLED else None)
        if isinstance(loaded, np.lib.npyio.NpzFile):
            with loaded:
                names = list(loaded.files)
                if len(names) != 1:
                    raise VolumeError(f"{path}: .npz must hold exactly one array, it holds {names}")
                loaded = loaded[names[0]]
        data = np.asarray(loaded)
    sp = spacing_or_default(None, path) if spacing is None else spacing
    return make_volume(data, sp, path)
