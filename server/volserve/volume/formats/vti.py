"""VTK XML ImageData (``.vti``, ParaView's format), parsed with the standard library.

Supported: ``format="appended"`` with ``encoding="raw"`` or ``"base64"``,
inline ``format="binary"`` (base64) and ``format="ascii"``; header_type
UInt32/UInt64; no compressor or ``vtkZLibDataCompressor``; either byte order;
several pieces assembled into the WholeExtent. The first PointData array
(or the one named by ``Scalars``) must have one component.

Binary layout (VTK file-formats documentation): uncompressed data is
``[nbytes][bytes]``; compressed data is ``[nblocks][block size][last block
size][csize_0 .. csize_{n-1}][zlib blocks]``, all header words of header_type.
"""

from __future__ import annotations

import base64
import binascii
import re
import xml.etree.ElementTree as ET
import zlib
from pathlib import Path

import numpy as np

from ..model import Volume, VolumeError
from .common import library_errors, make_volume, require_file, spacing_or_default
from .orientation import split_affine

_VTK_TYPES = {
    "Int8": "i1", "UInt8": "u1", "Int16": "i2", "UInt16": "u2", "Int32": "i4", "UInt32": "u4",
    "Int64": "i8", "UInt64": "u8", "Float32": "f4", "Float64": "f8",
    "Char": "i1", "UnsignedChar": "u1", "Short": "i2", "UnsignedShort": "u2", "Int": "i4",
    "UnsignedInt": "u4", "Float": "f4", "Double": "f8",
}


def _b64_chars(nbytes: int) -> int:
    """Length of the base64 text that encodes ``nbytes`` bytes (with padding)."""
    return -(-nbytes // 3) * 4


class _Decoder:
    """Decodes one DataArray's bytes given the file-level header type, byte order and compressor."""

    def __init__(self, path: Path, root: ET.Element) -> None:
        self.path = path
        order = "<" if root.get("byte_order", "LittleEndian") == "LittleEndian" else ">"
        header_type = root.get("header_type", "UInt32")
        if header_type not in ("UInt32", "UInt64"):
            raise VolumeError(f"{path}: unsupported header_type {header_type!r}")
        self.order = order
        self.word = np.dtype(order + ("u4" if header_type == "UInt32" else "u8"))
        compressor = root.get("compressor")
        if compressor not in (None, "", "vtkZLibDataCompressor"):
            raise VolumeError(f"{path}: unsupported compressor {compressor!r} (only vtkZLibDataCompressor)")
        self.compressed = bool(compressor)

    def _words(self, raw: bytes, count: int, at: int = 0) -> np.ndarray:
        need = at + count * self.word.itemsize
        if len(raw) < need:
            raise VolumeError(f"{self.path}: truncated binary data block header")
        return np.frombuffer(raw, dtype=self.word, count=count, offset=at).astype(np.int64)

    def _inflate(self, header: np.ndarray, blocks: bytes) -> bytes:
        sizes = header[3:]
        if int(sizes.sum()) > len(blocks):
            raise VolumeError(f"{self.path}: truncated compressed data ({len(blocks)} of {int(sizes.sum())} bytes)")
        out, at = [], 0
        for n in sizes:
            try:
                out.append(zlib.decompress(blocks[at: at + int(n)]))
            except zlib.error as e:
                raise VolumeError(f"{self.path}: corrupt zlib block: {e}") from e
            at += int(n)
        return b"".join(out)

    def raw(self, buf: bytes | memoryview, at: int) -> bytes:
        """Bytes of the array starting at ``at`` in raw appended data."""
        buf = memoryview(buf)
        if not self.compressed:
            (n,) = self._words(buf[at: at + self.word.itemsize].tobytes(), 1)
            start = at + self.word.itemsize
            if start + n > len(buf):
                raise VolumeError(f"{self.path}: truncated appended data ({len(buf) - start} of {n} bytes)")
            return buf[start: start + n].tobytes()
        (nblocks,) = self._words(buf[at: at + self.word.itemsize].tobytes(), 1)
        hlen = (3 + int(nblocks)) * self.word.itemsize
        header = self._words(buf[at: at + hlen].tobytes(), 3 + int(nblocks))
        total = int(header[3:].sum())
        return self._inflate(header, buf[at + hlen: at + hlen + total].tobytes())

    def base64(self, text: bytes) -> bytes:
        """Bytes of the array encoded as base64 text (inline binary or base64 appended)."""
        text = re.sub(rb"\s+", b"", text)
        try:
            if not self.compressed:
                decoded = base64.b64decode(text)
                (n,) = self._words(decoded, 1)
                if len(decoded) == self.word.itemsize:
                    # The header was encoded on its own (padded), the data follows as a second stream.
                    return base64.b64decode(text[_b64_chars(self.word.itemsize):])[:n]
                return decoded[self.word.itemsize: self.word.itemsize + n]
            # Compressed: the header is its own base64 stream, followed by the blocks' stream.
            (nblocks,) = self._words(base64.b64decode(text[: _b64_chars(self.word.itemsize)]), 1)
            hchars = _b64_chars((3 + int(nblocks)) * self.word.itemsize)
            header = self._words(base64.b64decode(text[:hchars]), 3 + int(nblocks))
            return self._inflate(header, base64.b64decode(text[hchars:]))
        except binascii.Error as e:
            raise VolumeError(f"{self.path}: bad base64 data: {e}") from e


def _split_appended(path: Path, blob: bytes) -> tuple[ET.Element, bytes | None, str]:
    """Parse the XML part of the file; return the root, the appended bytes and their encoding.

    Why by hand: raw appended data is binary after the '_' marker, so the
    whole file is not XML; the text before it plus closing tags is.
    """
    start = blob.find(b"<AppendedData")
    if start < 0:
        with library_errors(path, "VTK XML"):
            return ET.fromstring(blob), None, ""
    mark = blob.find(b"_", blob.find(b">", start))
    if mark < 0:
        raise VolumeError(f"{path}: AppendedData without the '_' marker")
    with library_errors(path, "VTK XML"):
        root = ET.fromstring(blob[:mark] + b"</AppendedData></VTKFile>")
    appended = root.find("AppendedData")
    encoding = appended.get("encoding", "raw") if appended is not None else "raw"
    return root, blob[mark + 1:], encoding


def _extent(text: str | None, path: Path, what: str) -> list[int]:
    try:
        ext = [int(v) for v in (text or "").split()]
    except ValueError as e:
        raise VolumeError(f"{path}: bad {what} {text!r}") from e
    if len(ext) != 6 or any(ext[2 * i + 1] < ext[2 * i] for i in range(3)):
        raise VolumeError(f"{path}: bad {what} {text!r}")
    return ext


def read_vti(path: str | Path) -> Volume:
    """Read the first point-data scalar array of a VTK XML ImageData file."""
    path = Path(path)
    require_file(path)
    blob = path.read_bytes()
    root, appended, encoding = _split_appended(path, blob)
    if root.tag != "VTKFile" or root.get("type") != "ImageData":
        raise VolumeError(f"{path}: not a VTK ImageData file (type={root.get('type')!r})")
    image = root.find("ImageData")
    if image is None:
        raise VolumeError(f"{path}: no <ImageData> element")
    decoder = _Decoder(path, root)
    whole = _extent(image.get("WholeExtent"), path, "WholeExtent")
    dims = [whole[2 * i + 1] - whole[2 * i] + 1 for i in range(3)]
    try:
        spacing = [float(v) for v in image.get("Spacing", "1 1 1").split()]
    except ValueError as e:
        raise VolumeError(f"{path}: bad Spacing {image.get('Spacing')!r}") from e
    oriented = _orientation(image, whole, spacing, path)

    volume: np.ndarray | None = None
    for piece in image.findall("Piece"):
        ext = _extent(piece.get("Extent"), path, "Piece Extent")
        pdata = piece.find("PointData")
        arrays = pdata.findall("DataArray") if pdata is not None else []
        if not arrays:
            raise VolumeError(f"{path}: no PointData array (cell data is not supported)")
        wanted = pdata.get("Scalars")
        array = next((a for a in arrays if wanted and a.get("Name") == wanted), arrays[0])
        vtype = array.get("type", "")
        if vtype not in _VTK_TYPES:
            raise VolumeError(f"{path}: unsupported DataArray type {vtype!r}")
        if int(array.get("NumberOfComponents", "1")) != 1:
            raise VolumeError(f"{path}: array {array.get('Name')!r} has "
                              f"{array.get('NumberOfComponents')} components; need a scalar array")
        dtype = np.dtype(decoder.order + _VTK_TYPES[vtype])
        pdims = [ext[2 * i + 1] - ext[2 * i] + 1 for i in range(3)]
        count = pdims[0] * pdims[1] * pdims[2]
        fmt = array.get("format", "ascii")
        if fmt == "appended":
            if appended is None:
                raise VolumeError(f"{path}: array is appended but the file has no AppendedData")
            offset = int(array.get("offset", "0"))
            if encoding == "raw":
                data = decoder.raw(appended, offset)
            else:
                data = decoder.base64(appended[offset:].split(b"<", 1)[0])
        elif fmt == "binary":
            data = decoder.base64((array.text or "").encode("ascii"))
        elif fmt == "ascii":
            with library_errors(path, "ascii DataArray"):
                values = np.array((array.text or "").split(), dtype=np.float64).astype(dtype)
            data = values.tobytes()
        else:
            raise VolumeError(f"{path}: unsupported DataArray format {fmt!r}")
        if len(data) < count * dtype.itemsize:
            raise VolumeError(f"{path}: truncated array: {len(data)} bytes for {count} voxels of {vtype}")
        block = np.frombuffer(data, dtype=dtype, count=count).reshape(pdims[2], pdims[1], pdims[0])
        if volume is None:
            volume = np.zeros((dims[2], dims[1], dims[0]), dtype=dtype)
        lo = [ext[2 * i] - whole[2 * i] for i in range(3)]
        if any(lo[i] < 0 or lo[i] + pdims[i] > dims[i] for i in range(3)):
            raise VolumeError(f"{path}: Piece Extent {ext} lies outside WholeExtent {whole}")
        volume[lo[2]: lo[2] + pdims[2], lo[1]: lo[1] + pdims[1], lo[0]: lo[0] + pdims[0]] = block
    if volume is None:
        raise VolumeError(f"{path}: no <Piece> in ImageData")
    if oriented is not None:
        sp, direction, origin = oriented
        return make_volume(volume, sp, path, direction=direction, origin=origin, orientation="vti")
    return make_volume(volume, spacing_or_default(spacing, path), path)


def _orientation(image: ET.Element, whole: list[int], spacing: list[float], path: Path):
    """(spacing, direction, origin) in LPS from ``Origin``, ``Direction`` (row-major, VTK 9: its
    columns are the index axes) and ``Spacing``; None when the file has neither Origin nor
    Direction, or both are the default (the identity at 0). VTK's world carries no anatomy: it
    is read as LPS, as ITK writes it. ``Origin`` is the point of index (0, 0, 0), so a
    WholeExtent starting elsewhere moves the first voxel by direction @ (spacing * start)."""
    try:
        origin = np.asarray([float(v) for v in image.get("Origin", "0 0 0").split()], dtype=np.float64)
        direction = np.asarray([float(v) for v in image.get("Direction", "1 0 0 0 1 0 0 0 1").split()],
                               dtype=np.float64)
    except ValueError as e:
        raise VolumeError(f"{path}: bad Origin or Direction") from e
    if origin.shape != (3,) or direction.shape != (9,):
        raise VolumeError(f"{path}: Origin needs 3 numbers and Direction 9")
    d = direction.reshape(3, 3)
    start = np.asarray(whole[0::2], dtype=np.float64)
    if not origin.any() and np.array_equal(d, np.eye(3)) and not start.any():
        return None
    sp = np.asarray(spacing_or_default(spacing, path), dtype=np.float64)
    return split_affine(d * sp, origin + d @ (sp * start), path, "Direction")
