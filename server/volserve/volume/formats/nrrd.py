"""NRRD files, attached (``.nrrd``) or detached (``.nhdr`` + data file), through pynrrd."""

from __future__ import annotations

from pathlib import Path

import nrrd as pynrrd  # the pynrrd package; aliased so it is not mistaken for this module
import numpy as np

from ..model import Volume, VolumeError
from ..paths import side_file
from .common import library_errors, make_volume, require_file, spacing_or_default
from .mapped import map_nrrd
from .orientation import NRRD_SPACES, split_affine


# Scalar types NRRD defines ("type:" field of the format spec), in all their spellings;
# "block" (opaque bytes) is left out because it has no numeric meaning.
_NRRD_TYPES = frozenset({
    "signed char", "int8", "int8_t", "uchar", "unsigned char", "uint8", "uint8_t",
    "short", "short int", "signed short", "signed short int", "int16", "int16_t",
    "ushort", "unsigned short", "unsigned short int", "uint16", "uint16_t",
    "int", "signed int", "int32", "int32_t", "uint", "unsigned int", "uint32", "uint32_t",
    "longlong", "long long", "long long int", "signed long long", "signed long long int", "int64", "int64_t",
    "ulonglong", "unsigned long long", "unsigned long long int", "uint64", "uint64_t",
    "float", "double",
})


def _orientation(header: dict, path: Path) -> dict:
    """``make_volume`` keywords (spacing, direction, origin, orientation) from ``space``,
    ``space directions`` and ``space origin``; {} when the header has no space directions.

    The directions are the index axes in the header's space (pynrrd gives one row per axis),
    converted to LPS by the sign flips of :data:`~.orientation.NRRD_SPACES`. A header with
    directions but no ``space`` names no anatomy: its directions are read as LPS, and an
    identity there is left to :func:`~.orientation.known_orientation` (make_volume).
    """
    dirs = header.get("space directions")
    if dirs is None:
        return {}
    rows = [np.asarray(d, dtype=np.float64) for d in dirs]
    spatial = [r for r in rows if r.ndim and r.shape == (3,) and np.isfinite(r).all()]
    if len(spatial) != 3:
        return {}
    space = str(header.get("space", "")).strip().lower()
    if space and space not in NRRD_SPACES:
        raise VolumeError(f"{path}: unsupported NRRD space {header.get('space')!r}")
    flip = np.asarray(NRRD_SPACES.get(space, (1, 1, 1)), dtype=np.float64)
    origin = header.get("space origin")
    o = np.zeros(3) if origin is None else np.asarray(origin, dtype=np.float64).reshape(-1)
    if o.shape != (3,) or not np.isfinite(o).all():
        o = np.zeros(3)
    m = flip[:, None] * np.stack(spatial, axis=1)   # columns = axes i, j, k
    spacing, direction, o = split_affine(m, flip * o, path, "space directions")
    if not space and np.allclose(direction, np.eye(3)):
        return {"spacing": spacing, "origin": o}
    return {"spacing": spacing, "direction": direction, "origin": o,
            "orientation": f"nrrd-{space}" if space else "nrrd (no space: read as LPS)"}


def _spacing(header: dict, path: Path) -> tuple[float, float, float]:
    """Voxel size along (X, Y, Z) from ``space directions`` (column norms) or ``spacings``."""
    dirs = header.get("space directions")
    if dirs is not None:
        rows = [np.asarray(d, dtype=np.float64) for d in dirs]
        # Non-spatial axes (e.g. a vector axis) have a direction of "none" that pynrrd gives as NaNs.
        lengths = [float(np.linalg.norm(r)) for r in rows if r.ndim and np.isfinite(r).all()]
        if len(lengths) == 3:
            return spacing_or_default(lengths, path)
    spacings = header.get("spacings")
    if spacings is not None:
        finite = [float(s) for s in spacings if np.isfinite(s)]
        if len(finite) == 3:
            return spacing_or_default(finite, path)
    return (1.0, 1.0, 1.0)


def _named_data_file(header: dict) -> object:
    """The ``data file`` value the way pynrrd reads it: ``datafile`` wins over ``data file``."""
    return header.get("datafile", header.get("data file"))


def detached_data_file(header: dict, path: Path) -> Path | None:
    """The checked data file of a detached header (None: the voxels follow the header).

    pynrrd would open whatever the header names, relative to the header or absolute;
    this resolves it through :func:`~volserve.volume.paths.side_file` first, so
    ``data file: ../../etc/passwd``, an absolute path or a symlink out of the header's
    folder is refused before any byte of it is read.

    Raises:
        PathError: the name leaves the header's folder, loops, or is not a usable name.
    """
    name = _named_data_file(header)
    if name is None:
        return None
    if not isinstance(name, str) or not name.strip():
        raise VolumeError(f"{path}: data file {name!r} is not a file name")
    # pynrrd reads one literal name (LIST and printf templates included, as names): check that one.
    return side_file(path, name.strip())


def data_file_of(path: Path) -> list[Path]:
    """Files a detached header reads voxels from (used to hide them from dataset lists).

    A header whose data file lies outside its folder names nothing here, so listings
    never stat files outside the data directory.
    """
    try:
        with library_errors(path, "the NRRD header"), open(path, "rb") as fh:
            header = pynrrd.read_header(fh)
        target = detached_data_file(header, path)
    except VolumeError:  # PathError included
        return []
    # Listed by the name the header uses (beside the header), not by the resolved target.
    return [] if target is None else [path.parent / str(_named_data_file(header)).strip()]


def read_nrrd(path: str | Path) -> Volume:
    """Read a scalar 3D NRRD; NRRD's fastest axis is X, so C order gives (Z, Y, X).

    Endianness, gzip/bzip2 encodings and detached data files are handled by
    pynrrd; big-endian voxels are converted to native order.
    """
    path = Path(path)
    require_file(path)
    with open(path, "rb") as fh:
        if not fh.read(4) == b"NRRD":
            raise VolumeError(f"{path}: not a NRRD file (no 'NRRD' magic at the start)")
        fh.seek(0)
        # Header first, on its own, so a garbage header is reported as such rather than as
        # whatever Python error the data reader trips over.
        with library_errors(path, "the NRRD header (garbage header?)"):
            header = pynrrd.read_header(fh)
        for field in ("type", "dimension", "sizes", "encoding"):
            if field not in header:
                raise VolumeError(f"{path}: NRRD header lacks the required field {field!r} (truncated or garbage?)")
        kind = str(header["type"])
        if kind not in _NRRD_TYPES:
            raise VolumeError(f"{path}: unsupported NRRD type {kind!r}")
        data_file = detached_data_file(header, path)
        if data_file is not None:
            # pynrrd opens exactly the file we checked (an absolute name skips its own join).
            header.pop("datafile", None)
            header["data file"] = str(data_file)
        with library_errors(path, "NRRD voxels"):
            # encoding raw: a map of the file (attached or detached); compressed or unusual: pynrrd reads.
            data = map_nrrd(header, fh, data_file)
            if data is None:
                data = pynrrd.read_data(header, fh, str(path), index_order="C")
    if data.ndim > 3:
        # Drop singleton non-spatial axes; anything else (RGB, vectors) is not a scalar volume.
        if sum(n != 1 for n in data.shape) != 3:
            raise VolumeError(f"{path}: expected a scalar 3D NRRD, got sizes {list(header.get('sizes', []))}")
    oriented = _orientation(header, path)
    if oriented:
        spacing = spacing_or_default(oriented.pop("spacing"), path)
        return make_volume(data, spacing, path, **oriented)
    return make_volume(data, _spacing(header, path), path)
