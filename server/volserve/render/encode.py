"""Encode rendered frames (float RGBA) as JPEG, PNG, EXR or raw bytes, and decode them.

Input frames are (H, W, 4) float32, *linear* and *premultiplied* by alpha
(what the compositing passes produce), rows top to bottom. Per format:

* ``jpeg`` — no alpha: the premultiplied colour is composited over the
  background (default black: rgb + (1 − α)·bg), then encoded to sRGB 8-bit.
* ``png`` — 8-bit sRGB with **straight** alpha: rgb/α before the sRGB
  curve, α stored linearly. PNG defines its alpha as straight, so browsers
  and viewers composite correctly; premultiplied values would show dark
  fringes. Fully transparent pixels store rgb = 0.
* ``exr`` — half-float RGBA, linear and premultiplied, as OpenEXR defines it:
  the lossless reference for numerical comparisons.
* ``raw`` — the input as little-endian float32 bytes, unchanged.

OpenImageIO does the encoding. It writes to a named file, so frames go
through an anonymous in-memory file (``memfd``) addressed as
``/proc/self/fd/N``: no disk I/O, no temporary names to clean up. No GL here.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

__all__ = [
    "FORMATS", "EncodeError", "encode_frame", "encode_srgb8", "decode_image", "write_image",
    "linear_to_srgb", "srgb_to_linear", "format_for_path",
]

#: Frame formats :func:`encode_frame` accepts.
#: WebP is not offered: OpenImageIO's WebP writer takes 0.2-0.7 s for a 512x512
#: frame (maximum-effort encoder settings), far too slow for streaming.
FORMATS = ("jpeg", "png", "exr", "raw")

#: zlib level for PNG: level 1 is ~15x faster than 9 for ~5-30% larger frames;
#: PNG frames are streamed interactively, so speed wins.
PNG_COMPRESSION_LEVEL = 1

# File name OpenImageIO picks the writer plugin from (memfd paths have no extension).
_PLUGIN_NAME = {"jpeg": "x.jpg", "png": "x.png", "exr": "x.exr"}

_EXTENSIONS = {".jpg": "jpeg", ".jpeg": "jpeg", ".png": "png", ".exr": "exr", ".raw": "raw"}


class EncodeError(ValueError):
    """A frame could not be encoded or decoded (bad shape, unknown format, codec failure)."""


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    """The sRGB transfer function (IEC 61966-2-1) on values clipped to [0, 1]."""
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def srgb_to_linear(s: np.ndarray) -> np.ndarray:
    """Inverse of :func:`linear_to_srgb`."""
    s = np.clip(np.asarray(s, dtype=np.float64), 0.0, 1.0)
    return np.where(s <= 0.04045, s / 12.92, np.power((s + 0.055) / 1.055, 2.4))


# Linear value quantised to 16 bits -> sRGB byte. Why a table: pow() over a
# 512x512x3 frame costs ~10 ms, a lookup ~1 ms; 65536 entries keep the error
# below 0.05 of a byte even at the steep (12.92x) foot of the curve.
_LUT_SIZE = 65536
_SRGB8_LUT = np.round(linear_to_srgb(np.arange(_LUT_SIZE) / (_LUT_SIZE - 1)) * 255.0).astype(np.uint8)


def _to_srgb8(linear: np.ndarray) -> np.ndarray:
    """Linear float channels -> sRGB uint8 through the lookup table (NaN maps to 0)."""
    # fmax/fmin return the non-NaN operand, so NaN becomes 0 without a separate pass.
    t = np.fmax(linear, np.float32(0.0))
    np.fmin(t, np.float32(1.0), out=t)
    t *= np.float32(_LUT_SIZE - 1)
    t += np.float32(0.5)
    return np.take(_SRGB8_LUT, t.astype(np.uint16))


def _check_frame(rgba: np.ndarray) -> np.ndarray:
    a = np.asarray(rgba)
    if a.ndim != 3 or a.shape[2] != 4 or a.shape[0] < 1 or a.shape[1] < 1:
        raise EncodeError(f"a frame must be an (H, W, 4) RGBA array, got shape {a.shape}")
    if a.dtype.kind != "f":
        raise EncodeError(f"a frame must be float (linear premultiplied RGBA), got {a.dtype}")
    return a.astype(np.float32, copy=False)


def _over_background(rgba: np.ndarray, background: Sequence[float]) -> np.ndarray:
    """Premultiplied colour over an opaque background: rgb + (1 − α)·bg (linear)."""
    rgb = rgba[:, :, :3]
    bg = np.asarray(background, dtype=np.float32).reshape(-1)
    if bg.shape != (3,):
        raise EncodeError(f"background must be three linear RGB values, got {background!r}")
    if not bg.any():
        return rgb
    return rgb + (np.float32(1.0) - rgba[:, :, 3:4]) * bg


def _straight_srgb8(rgba: np.ndarray) -> np.ndarray:
    """Premultiplied linear RGBA -> straight-alpha sRGB RGBA bytes (the PNG convention)."""
    alpha = np.fmin(np.fmax(rgba[:, :, 3:4], np.float32(0.0)), np.float32(1.0))
    with np.errstate(divide="ignore"):
        inverse = np.where(alpha > 0, np.float32(1.0) / alpha, np.float32(0.0))
    out = np.empty(rgba.shape, dtype=np.uint8)
    out[:, :, :3] = _to_srgb8(rgba[:, :, :3] * inverse)
    out[:, :, 3:] = (alpha * np.float32(255.0) + np.float32(0.5)).astype(np.uint8)
    return out


def _encode_with_oiio(pixels: np.ndarray, fmt: str, spec: oiio.ImageSpec) -> bytes:
    """Write pixels with the plugin for ``fmt`` into a memfd and return the file's bytes."""
    fd = os.memfd_create("frame", os.MFD_CLOEXEC)
    try:
        out = oiio.ImageOutput.create(_PLUGIN_NAME[fmt])
        if out is None:
            raise EncodeError(f"no OpenImageIO writer for {fmt}: {oiio.geterror()}")
        path = f"/proc/self/fd/{fd}"
        if not out.open(path, spec):
            raise EncodeError(f"cannot open {fmt} writer: {out.geterror()}")
        ok = out.write_image(np.ascontiguousarray(pixels))
        # close() flushes the codec; keep its status, an unflushed file is corrupt.
        ok = out.close() and ok
        if not ok:
            raise EncodeError(f"{fmt} encoding failed: {out.geterror()}")
        size = os.fstat(fd).st_size
        return os.pread(fd, size, 0)
    finally:
        os.close(fd)


def encode_frame(rgba: np.ndarray, fmt: str, quality: int = 90,
                 background: Sequence[float] = (0.0, 0.0, 0.0)) -> bytes:
    """Encode a linear premultiplied float RGBA frame (rows top to bottom).

    Args:
        rgba: (H, W, 4) float array.
        fmt: one of :data:`FORMATS`; see the module docstring for what each stores.
        quality: 1..100 for JPEG; ignored by the lossless formats.
        background: linear RGB that JPEG frames are composited over.

    Raises:
        EncodeError: bad frame shape or dtype, unknown format, codec failure.
    """
    if fmt not in FORMATS:
        raise EncodeError(f"unknown frame format {fmt!r}; use one of {', '.join(FORMATS)}")
    frame = _check_frame(rgba)
    h, w = frame.shape[:2]
    if fmt == "raw":
        return frame.astype("<f4", copy=False).tobytes()
    q = int(quality)
    if not 1 <= q <= 100:
        raise EncodeError(f"quality must be in 1..100, got {quality!r}")
    if fmt == "exr":
        spec = oiio.ImageSpec(w, h, 4, "half")
        # OpenImageIO converts the float32 buffer to half while writing.
        return _encode_with_oiio(frame, fmt, spec)
    if fmt == "jpeg":
        pixels = _to_srgb8(_over_background(frame, background))
        spec = oiio.ImageSpec(w, h, 3, "uint8")
        spec.attribute("Compression", f"jpeg:{q}")
    else:
        pixels = _straight_srgb8(frame)
        spec = oiio.ImageSpec(w, h, 4, "uint8")
        # We already un-premultiplied; without this OpenImageIO would divide by alpha again.
        spec.attribute("oiio:UnassociatedAlpha", 1)
        spec.attribute("png:compressionLevel", PNG_COMPRESSION_LEVEL)
    spec.attribute("oiio:ColorSpace", "sRGB")
    return _encode_with_oiio(pixels, fmt, spec)


def encode_srgb8(pixels: np.ndarray, fmt: str, quality: int = 90) -> bytes:
    """Encode pixels that are already display-encoded (render/readback.py's GL pass) without a copy.

    ``pixels``: (H, W, 3) uint8 sRGB for JPEG, (H, W, 4) uint8 sRGB with straight alpha for
    PNG, rows top to bottom, C-contiguous (the read-back buffer itself).
    """
    if fmt not in ("jpeg", "png"):
        raise EncodeError(f"encode_srgb8 writes jpeg or png, not {fmt!r}")
    want = 3 if fmt == "jpeg" else 4
    if pixels.dtype != np.uint8 or pixels.ndim != 3 or pixels.shape[2] != want:
        raise EncodeError(f"{fmt} needs (H, W, {want}) uint8 pixels, got {pixels.shape} {pixels.dtype}")
    q = int(quality)
    if not 1 <= q <= 100:
        raise EncodeError(f"quality must be in 1..100, got {quality!r}")
    h, w = pixels.shape[:2]
    spec = oiio.ImageSpec(w, h, want, "uint8")
    if fmt == "jpeg":
        spec.attribute("Compression", f"jpeg:{q}")
    else:
        spec.attribute("oiio:UnassociatedAlpha", 1)
        spec.attribute("png:compressionLevel", PNG_COMPRESSION_LEVEL)
    spec.attribute("oiio:ColorSpace", "sRGB")
    return _encode_with_oiio(pixels, fmt, spec)


def decode_image(data: bytes, as_float: bool = True, shape: tuple[int, int] | None = None) -> np.ndarray:
    """Decode an encoded frame or image file's bytes to an (H, W, C) array of its stored values.

    No colour conversion happens: JPEG/PNG give their sRGB-encoded values
    (and PNG its straight alpha), EXR its linear premultiplied floats.

    Args:
        data: the encoded bytes.
        as_float: return float32 (8/16-bit values scaled to [0, 1]); False
            returns the file's own pixel type (uint8 for JPEG/PNG).
        shape: (H, W) of a ``raw`` frame, which carries no header; without
            it raw bytes are an error.

    Raises:
        EncodeError: the bytes are no image OpenImageIO can read.
    """
    if shape is not None:
        h, w = shape
        if len(data) != h * w * 16:
            raise EncodeError(f"raw frame of {w}x{h} needs {h * w * 16} bytes, got {len(data)}")
        return np.frombuffer(data, dtype="<f4").reshape(h, w, 4).astype(np.float32)
    fd = os.memfd_create("image", os.MFD_CLOEXEC)
    try:
        os.write(fd, data)
        config = oiio.ImageSpec()
        # Return stored (straight) alpha values instead of OpenImageIO's premultiplied view.
        config.attribute("oiio:UnassociatedAlpha", 1)
        inp = oiio.ImageInput.open(f"/proc/self/fd/{fd}", config)
        if inp is None:
            raise EncodeError(f"not a readable image ({len(data)} bytes): {oiio.geterror()}")
        try:
            spec = inp.spec()
            pixels = inp.read_image(0, 0, 0, spec.nchannels, oiio.UNKNOWN)
            if pixels is None:
                raise EncodeError(f"cannot decode {inp.format_name()} image: {inp.geterror()}")
        finally:
            inp.close()
    finally:
        os.close(fd)
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if not as_float:
        return pixels
    if pixels.dtype.kind == "u":
        return pixels.astype(np.float32) / np.float32(np.iinfo(pixels.dtype).max)
    return pixels.astype(np.float32)


def format_for_path(path: str | Path) -> str:
    """The frame format a file extension names (.jpg/.jpeg, .png, .exr, .raw)."""
    ext = Path(path).suffix.lower()
    if ext not in _EXTENSIONS:
        raise EncodeError(f"{path}: unknown image extension {ext!r}; use {', '.join(_EXTENSIONS)}")
    return _EXTENSIONS[ext]


def write_image(path: str | Path, rgba: np.ndarray, quality: int = 95,
                background: Sequence[float] = (0.0, 0.0, 0.0)) -> Path:
    """Write a frame to a file (screenshots, thumbnails, references); format from the extension.

    The file is written beside its final name and renamed, so a reader never
    sees half an image.
    """
    path = Path(path)
    data = encode_frame(rgba, format_for_path(path), quality=quality, background=background)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)
    return path
