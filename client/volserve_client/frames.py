"""Frames received from the server: the binary header plus the encoded or raw pixels."""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Frame:
    """One image: ``header`` as sent (see proto/schemas/binary.json#/$defs/frame) and ``data``.

    For a ``render`` call, ``result`` holds the JSON result that followed the frame.
    """

    header: dict[str, Any]
    data: bytes
    result: dict[str, Any] = field(default_factory=dict)

    @property
    def width(self) -> int:
        return int(self.header["width"])

    @property
    def height(self) -> int:
        return int(self.header["height"])

    @property
    def format(self) -> str:
        return str(self.header["format"])

    @property
    def seq(self) -> int:
        return int(self.header["seq"])

    @property
    def version(self) -> int | None:
        """Scene version the frame shows (compare with ``update_scene(...).version``)."""
        return self.header.get("version")

    @property
    def quality(self) -> str:
        """``"interactive"`` (coarse, while the scene is being dragged) or ``"still"``."""
        return str(self.header.get("quality", "still"))

    @property
    def subscription(self) -> str | None:
        return self.header.get("subscription")

    @property
    def dropped(self) -> int:
        """Frames of this subscription superseded before they were sent (cumulative)."""
        return int(self.header.get("dropped", 0))

    def array(self) -> np.ndarray:
        """Pixels as an (H, W, C) float32 array of the values the frame stores.

        ``raw`` frames are little-endian float32 premultiplied linear RGBA, rows top to
        bottom, returned as is (numpy only). JPEG and PNG are decoded with Pillow (the
        ``images`` extra): sRGB values scaled to [0, 1], PNG with its straight alpha, no
        colour conversion. EXR (linear half floats) needs OpenImageIO, i.e. the server
        package's decoder; a thin client asks for ``raw`` instead.

        Raises:
            RuntimeError: the decoder this format needs is not installed.
            ValueError: the payload does not match the header.
        """
        if self.format == "raw":
            c = int(self.header.get("channels", 4))
            expected = self.width * self.height * c * 4
            if len(self.data) != expected:
                raise ValueError(f"raw frame {self.width}x{self.height}x{c} needs {expected} bytes, got {len(self.data)}")
            return np.frombuffer(self.data, dtype="<f4").reshape(self.height, self.width, c).astype(np.float32)
        if self.format in ("jpeg", "png"):
            return decode_image(self.data)
        if self.format == "exr":
            try:
                from volserve.render.encode import decode_image as decode_exr
            except ImportError as e:
                raise RuntimeError(f"decoding exr frames needs OpenImageIO and the volserve server package ({e}); "
                                   "ask for format='raw' for exact float pixels") from None
            return decode_exr(self.data)
        raise ValueError(f"unknown frame format {self.format!r}")

    def save(self, path: str | Path) -> Path:
        """Write the payload as received (``.jpg``/``.png``/``.exr``; ``raw`` bytes as they are)."""
        p = Path(path)
        p.write_bytes(self.data)
        return p


def decode_image(data: bytes) -> np.ndarray:
    """Decode JPEG or PNG bytes with Pillow to (H, W, C) float32 stored values in [0, 1].

    C is what the file holds: 3 for JPEG, 4 for RGBA PNG (straight alpha), 1 or 2 for grey.

    Raises:
        RuntimeError: Pillow is not installed (``pip install 'volserve-client[images]'``).
        ValueError: the bytes are no image Pillow can read.
    """
    try:
        from PIL import Image, UnidentifiedImageError
    except ImportError:
        raise RuntimeError("decoding JPEG/PNG frames needs Pillow: pip install 'volserve-client[images]' "
                           "(or ask for format='raw', which needs numpy only)") from None
    try:
        with Image.open(io.BytesIO(data)) as im:
            if im.mode == "P":     # palette: expand, keeping transparency
                im = im.convert("RGBA" if "transparency" in im.info else "RGB")
            elif im.mode in ("I;16", "I;16B", "I;16L"):
                im = im.convert("I")
            pixels = np.asarray(im)
            bits = 16 if im.mode == "I" else 8
    except (UnidentifiedImageError, OSError) as e:
        raise ValueError(f"not a readable JPEG/PNG image ({len(data)} bytes): {e}") from None
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if pixels.dtype == np.bool_:
        return pixels.astype(np.float32)
    if pixels.dtype.kind in "ui":
        return (pixels.astype(np.float32) / np.float32(2 ** bits - 1))
    return pixels.astype(np.float32)
