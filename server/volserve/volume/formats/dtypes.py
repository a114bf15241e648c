"""Mapping of file voxel types onto the four dtypes a Volume may hold."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..model import VolumeError

#: Names the formats use for voxel types (raw options, Inviwo .dat, VTK), to numpy dtypes.
TYPE_NAMES: dict[str, str] = {
    "u1": "u1", "uint8": "u1", "uchar": "u1", "unsigned char": "u1",
    "i1": "i1", "int8": "i1", "char": "i1", "signed char": "i1",
    "u2": "u2", "uint16": "u2", "ushort": "u2", "unsigned short": "u2",
    "i2": "i2", "int16": "i2", "short": "i2",
    "u4": "u4", "uint32": "u4", "uint": "u4", "unsigned int": "u4",
    "i4": "i4", "int32": "i4", "int": "i4",
    "u8": "u8", "uint64": "u8",
    "i8": "i8", "int64": "i8",
    "f2": "f2", "float16": "f2", "half": "f2",
    "f4": "f4", "float32": "f4", "float": "f4",
    "f8": "f8", "float64": "f8", "double": "f8",
}


def parse_type(name: str, path: str | Path) -> np.dtype:
    """Turn a type name from a header or an option into a numpy dtype (native order)."""
    key = str(name).strip().lower()
    if key not in TYPE_NAMES:
        raise VolumeError(f"{path}: unsupported voxel type {name!r}; known: u1, i1, u2, i2, u4, i4, f4, f8")
    return np.dtype(TYPE_NAMES[key])


def parse_endian(endian: str, path: str | Path) -> str:
    """Return the numpy byte-order character for 'little'/'big' (and VTK's 'LittleEndian'/'BigEndian')."""
    key = str(endian).strip().lower().replace("endian", "")
    if key in ("little", "l", "<"):
        return "<"
    if key in ("big", "b", ">"):
        return ">"
    raise VolumeError(f"{path}: unknown byte order {endian!r}; use 'little' or 'big'")


def to_supported(data: np.ndarray, path: str | Path) -> np.ndarray:
    """Convert voxels to u1, u2, i2 or f4 in native byte order.

    u1, u2 and i2 are kept: they map onto normalised GL texture formats
    (R8, R16, R16_SNORM) with hardware filtering. i1 becomes i2 because
    that is exact and keeps the sign. Wider integers (u4, i4, u8, i8) and
    other floats (f2, f8) become f4: there is no filterable 32-bit integer
    texture, f4 is the only float texture every renderer path samples, and
    24 bits of mantissa hold every value real scanners produce (values past
    2**24 lose their low bits, which no transfer function can resolve anyway).
    Booleans become u1 (0/1).
    """
    dt = data.dtype
    if dt.kind == "b":
        return data.astype("u1")
    if dt.kind not in "uif" or dt.itemsize > 8:
        raise VolumeError(f"{path}: unsupported voxel type {dt} (need integer or real scalars)")
    if dt.kind == "i" and dt.itemsize == 1:
        return data.astype("i2")
    target = np.dtype(dt.str[1:]) if dt.str[1:] in ("u1", "u2", "i2") else np.dtype("f4")
    # astype to the native dtype both converts and swaps big-endian data.
    return data.astype(target, copy=False) if data.dtype != target else data


def rescale(data: np.ndarray, slopes: Sequence[float] | float, intercepts: Sequence[float] | float,
            path: str | Path) -> np.ndarray:
    """Apply per-slice ``value * slope + intercept`` (DICOM rescale, NIfTI scl_*).

    Identity scaling returns the stored voxels unchanged. Otherwise the result
    is i2 when slopes and intercepts are integers and every value fits (CT
    Hounsfield units: 1·v − 1024), and f4 when it does not: both keep exact
    values where the header promises integers and never wrap around.
    Slices are axis 0 of ``data`` (Z).
    """
    nz = data.shape[0]
    s = np.broadcast_to(np.asarray(slopes, dtype=np.float64), (nz,))
    b = np.broadcast_to(np.asarray(intercepts, dtype=np.float64), (nz,))
    if not (np.isfinite(s).all() and np.isfinite(b).all()):
        raise VolumeError(f"{path}: rescale slope/intercept are not finite")
    if np.all(s == 1.0) and np.all(b == 0.0):
        return to_supported(data, path)
    shape = (nz,) + (1,) * (data.ndim - 1)
    integral = data.dtype.kind in "uib" and np.all(s == np.round(s)) and np.all(b == np.round(b))
    if integral:
        lo = float(data.min()) if data.size else 0.0
        hi = float(data.max()) if data.size else 0.0
        ends = np.stack([s * lo + b, s * hi + b])
        if ends.min() >= np.iinfo("i2").min and ends.max() <= np.iinfo("i2").max:
            out = data.astype(np.int32) * s.astype(np.int32).reshape(shape) + b.astype(np.int32).reshape(shape)
            return out.astype("i2")
    out = data.astype(np.float64) * s.reshape(shape) + b.reshape(shape)
    return out.astype("f4")
