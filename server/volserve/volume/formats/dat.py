"""Inviwo / Voreen ``.dat`` text headers ("Key: value" lines) that describe a raw file."""

from __future__ import annotations

from pathlib import Path

from ..model import Volume, VolumeError
from ..paths import side_file
from .common import library_errors, require_file
from .raw import read_raw

#: Inviwo/Voreen ``Format`` values to our type names.
_FORMATS = {
    "uchar": "u1", "uint8": "u1", "char": "i1", "int8": "i1",
    "ushort": "u2", "uint16": "u2", "ushort_12": "u2", "uint12": "u2", "short": "i2", "int16": "i2",
    "uint": "u4", "uint32": "u4", "int": "i4", "int32": "i4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


def parse_dat(path: Path) -> dict[str, str]:
    """Read the ``Key: value`` pairs of a .dat header; keys are lower-cased."""
    require_file(path)
    with library_errors(path, "the .dat header"):
        text = path.read_bytes()[:65536].decode("utf-8")
    fields: dict[str, str] = {}
    for line in text.splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        key, sep, value = line.partition(":")
        if not sep:
            raise VolumeError(f"{path}: garbage in .dat header: {line[:60]!r} is not 'Key: value'")
        fields[key.strip().lower()] = value.strip()
    return fields


def raw_file_of(path: Path) -> Path | None:
    """The raw file a .dat header names, or None when it names none or one outside its folder
    (used by list_datasets, which must not stat files outside the data directory)."""
    try:
        fields = parse_dat(path)
        name = fields.get("objectfilename") or fields.get("rawfile")
        if not name:
            return None
        side_file(path, name, "ObjectFileName")
    except VolumeError:  # PathError included
        return None
    return path.parent / name


def read_dat(path: str | Path) -> Volume:
    """Read an Inviwo/Voreen .dat header and the raw file it names.

    Understood keys: ObjectFileName (or RawFile), Resolution (or Dimensions),
    Format, SliceThickness (or Spacing), ByteOrder, ByteOffset.
    """
    path = Path(path)
    fields = parse_dat(path)
    raw_name = fields.get("objectfilename") or fields.get("rawfile")
    res = fields.get("resolution") or fields.get("dimensions")
    if not raw_name or not res:
        raise VolumeError(f"{path}: .dat header needs ObjectFileName and Resolution")
    fmt = fields.get("format", "").lower()
    if fmt not in _FORMATS:
        raise VolumeError(f"{path}: unsupported Format {fields.get('format')!r} in .dat header")
    try:
        dims = [int(v) for v in res.split()]
        sp_text = fields.get("slicethickness") or fields.get("spacing")
        spacing = [float(v) for v in sp_text.split()] if sp_text else [1.0, 1.0, 1.0]
        offset = int(fields.get("byteoffset", "0"))
    except ValueError as e:
        raise VolumeError(f"{path}: garbage in .dat header: {e}") from e
    if len(dims) != 3 or len(spacing) != 3:
        raise VolumeError(f"{path}: Resolution and SliceThickness need three values each")
    endian = "big" if "big" in fields.get("byteorder", "little").lower() else "little"
    # Resolved inside the header's folder first: "ObjectFileName: ../../etc/passwd" is refused.
    vol = read_raw(side_file(path, raw_name, "ObjectFileName"), dims, _FORMATS[fmt], endian, spacing, offset)
    vol.source = str(path)
    return vol
