"""Memory-mapped voxels: raw bytes on disk become the Volume's array without a copy.

Where a format stores voxels uncompressed at a known offset (raw files, ``.npy``,
NRRD with ``encoding: raw``, attached or detached), the array is a read-only map of the
file. The render worker then holds page cache the kernel can drop and re-read, instead
of a private copy per process; two workers mapping the same file share it. Voxels that
need a conversion (big-endian, ``i1``, ``f8``, 32-bit integers: formats/dtypes.py) are
converted exactly as before, into memory of their own.

Why read-only: volumes are immutable between versions (model.py). A file truncated while
mapped makes reads past its new end fault (SIGBUS) in the worker, which the supervisor
restarts; data files are not edited in place in practice, and an edited file has a new
mtime, hence a new key and a fresh load.

``VOLSERVE_MMAP=0`` turns mapping off (reads into memory, as before), for comparisons.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: Map voxels where the format allows (see the module docstring).
ENABLED = os.environ.get("VOLSERVE_MMAP", "1") != "0"


def map_voxels(path: str | Path, dtype: np.dtype, shape: Sequence[int], offset: int) -> np.ndarray | None:
    """A read-only array over ``path``'s bytes from ``offset``, or None where mapping does not apply.

    None when mapping is off, the file is not a regular file (a FIFO or a device cannot be
    mapped; the caller's read decides what happens), or the file system refuses ``mmap``.
    The caller has checked that the file holds ``prod(shape) * itemsize`` bytes from ``offset``.
    """
    if not ENABLED:
        return None
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return None
        mm = np.memmap(path, dtype=np.dtype(dtype), mode="r", offset=int(offset), shape=tuple(int(n) for n in shape))
    except (OSError, ValueError):
        return None
    # A plain ndarray view (the map stays alive as its base): memmap's subclass would leak into
    # every reduction (value_range, histograms) as 0-d memmaps.
    return np.asarray(mm)


def is_mapped(data: np.ndarray) -> bool:
    """Whether ``data`` is (a view of) a memory-mapped file."""
    import mmap
    base: Any = data
    while base is not None:
        if isinstance(base, mmap.mmap):
            return True
        base = getattr(base, "base", None) if not isinstance(base, (bytes, bytearray)) else None
    return False


def map_nrrd(header: dict, fh: Any, data_file: Path | None) -> np.ndarray | None:
    """The voxels of a NRRD with ``encoding: raw`` as a map, shaped (Z, Y, X, ...) in C order; else None.

    ``fh`` is the header file positioned just after the header (pynrrd.read_header leaves it
    there): the voxels follow it (attached) or start ``data_file`` (detached). ``byte skip``
    (>= 0, or -1: the voxels end the file) is honoured; ``line skip`` or anything unusual
    (several data files) falls back to pynrrd's reader. Like pynrrd, the bytes after the
    offset must be exactly the voxels.
    """
    import nrrd.reader as pynrrd_reader

    if not ENABLED or str(header.get("encoding", "")).lower() != "raw":
        return None
    if int(header.get("lineskip", header.get("line skip", 0)) or 0) != 0:
        return None
    try:
        dtype = pynrrd_reader._determine_datatype(header)  # noqa: SLF001 - the reader's own endian/type rules
    except Exception:  # noqa: BLE001 - let pynrrd report it
        return None
    sizes = [int(n) for n in header["sizes"]]
    nbytes = int(np.prod(sizes, dtype=np.int64)) * dtype.itemsize
    target = Path(data_file) if data_file is not None else Path(fh.name)
    start = 0 if data_file is not None else fh.tell()
    skip = int(header.get("byteskip", header.get("byte skip", 0)) or 0)
    try:
        size = os.stat(target).st_size
    except OSError:
        return None
    offset = size - nbytes if skip == -1 else start + skip
    if skip < -1 or offset < start or size - offset != nbytes:
        return None  # pynrrd gives the error message
    return map_voxels(target, dtype, sizes[::-1], offset)
