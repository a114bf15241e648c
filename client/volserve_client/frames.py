"""Frames received from the server: the binary header plus the encoded or raw pixels."""

from __future__ import annotations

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
        """Pixels as an (H, W, C) float32 array.

        ``raw`` frames are little-endian float32 premultiplied linear RGBA, rows top to
        bottom, returned as is. Encoded frames are decoded with OpenImageIO through
        ``volserve.render.encode.decode_image`` (stored values: sRGB for JPEG/PNG, linear
        for EXR), which needs the server package and OpenImageIO installed.
        """
        if self.format == "raw":
            c = int(self.header.get("channels", 4))
            expected = self.width * self.height * c * 4
            if len(self.data) != expected:
                raise ValueError(f"raw frame {self.width}x{self.height}x{c} needs {expected} bytes, got {len(self.data)}")
            return np.frombuffer(self.data, dtype="<f4").reshape(self.height, self.width, c).astype(np.float32)
        try:
            from volserve.render.encode import decode_image
        except ImportError as e:  # the client can be installed without the server's imaging stack
            raise RuntimeError(f"decoding {self.format} frames needs volserve.render.encode and OpenImageIO: {e}") from e
        return decode_image(self.data)

    def save(self, path: str | Path) -> Path:
        """Write the payload as received (``.jpg``/``.png``/``.exr``; ``raw`` bytes as they are)."""
        p = Path(path)
        p.write_bytes(self.data)
        return p
