"""Headerless raw voxel files: the caller (or the file name) supplies dims and type."""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..model import Volume, VolumeError
from .common import library_errors, make_volume, require_file, spacing_or_default
from .dtypes import parse_endian, parse_type
from .mapped import map_voxels

# Open SciVis / klacansky naming: "bonsai_256x256x256_uint8.raw".
_NAME_PATTERN = re.compile(r"(\d+)x(\d+)x(\d+)_(u?int(?:8|16|32)|float(?:32|64)?)", re.IGNORECASE)


def dims_from_name(path: str | Path) -> tuple[tuple[int, int, int], str] | None:
    """Dims (x, y, z) and type encoded in a file name like ``name_256x256x128_uint8.raw``, if any."""
    m = _NAME_PATTERN.search(Path(path).name)
    if not m:
        return None
    return (int(m.group(1)), int(m.group(2)), int(m.group(3))), m.group(4).lower()


def read_raw(path: str | Path, dims: Sequence[int], dtype: str = "u1", endian: str = "little",
             spacing: Sequence[float] = (1.0, 1.0, 1.0), offset: int = 0) -> Volume:
    """Read a raw voxel file with X varying fastest.

    Args:
        path: the file.
        dims: grid size (x, y, z).
        dtype: voxel type, e.g. 'u1', 'u2', 'i2', 'f4' (or 'uint16', 'float', ...).
        endian: 'little' or 'big'; ignored for one-byte types.
        spacing: voxel size along (x, y, z).
        offset: bytes to skip before the first voxel (a header we do not parse).

    Raises:
        VolumeError: the file is missing, or its size does not match dims × type + offset.
    """
    path = Path(path)
    require_file(path)
    try:
        nx, ny, nz = (int(d) for d in dims)
    except (TypeError, ValueError) as e:
        raise VolumeError(f"{path}: dims must be three integers (x, y, z), got {dims!r}") from e
    if min(nx, ny, nz) < 1:
        raise VolumeError(f"{path}: dims must be positive, got {dims!r}")
    offset = int(offset)
    if offset < 0:
        raise VolumeError(f"{path}: offset must be >= 0, got {offset}")
    dt = parse_type(dtype, path).newbyteorder(parse_endian(endian, path))
    expected = nx * ny * nz * dt.itemsize
    actual = path.stat().st_size - offset
    # An exact match is required: a longer file usually means wrong dims or type, not trailing junk.
    if actual != expected:
        raise VolumeError(
            f"{path}: size mismatch: dims {nx}x{ny}x{nz} of {dt.str[1:]} need {expected} bytes"
            f"{f' after offset {offset}' if offset else ''}, the file has {actual} bytes"
        )
    with library_errors(path, "raw voxels"):
        data = map_voxels(path, dt, (nz, ny, nx), offset)  # no copy unless dtype/endian need converting
        if data is None:
            data = np.fromfile(path, dtype=dt, count=nx * ny * nz, offset=offset).reshape(nz, ny, nx)
    # A user-given spacing is validated strictly by Volume; only an absent one defaults to 1.
    return make_volume(data, spacing_or_default(None, path) if spacing is None else spacing, path)
