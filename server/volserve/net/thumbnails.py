"""Preset thumbnails: each preset rendered small on the volume a person has open, cached per volume and preset.

``tf.thumbnail {volume, preset, size?, format?}`` renders the preset (its TF and render
options, step 1 voxel) from a camera that frames the volume a little closer than a new
scene does, through the connection's still lane of the shared scheduler (so thumbnails
queue behind, never ahead of, other people's frames). The encoded image is kept in a
server-wide LRU keyed by (volume key, preset, size, format): a volume opened by two people,
or reopened, renders each thumbnail once. The volume key is the upload id for uploads, so
an upload's thumbnails are only ever served to its connection.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..render.camera import framing_camera
from ..render.scene import Scene

if TYPE_CHECKING:
    from .session import OpenVolume, Services

#: Thumbnails kept (about 30 presets × 16 volumes) and their bytes at most.
MAX_ENTRIES = 512
MAX_BYTES = 32 << 20
#: How much closer than a new scene's camera the thumbnail camera sits (the volume fills more of it).
ZOOM = 0.72
#: Sample step of thumbnails in voxels: at 96 pixels a coarser step is invisible and twice as fast.
STEP = 1.0


@dataclass
class Thumbnail:
    header: dict
    payload: bytes


class ThumbnailCache:
    """An LRU of encoded thumbnails, bounded by count and bytes; counts hits and renders (for tests)."""

    def __init__(self, max_entries: int = MAX_ENTRIES, max_bytes: int = MAX_BYTES) -> None:
        self.max_entries, self.max_bytes = max_entries, max_bytes
        self._items: OrderedDict[tuple, Thumbnail] = OrderedDict()
        self.bytes = 0
        self.hits = 0
        self.renders = 0

    def get(self, key: tuple) -> Thumbnail | None:
        item = self._items.get(key)
        if item is not None:
            self._items.move_to_end(key)
            self.hits += 1
        return item

    def put(self, key: tuple, item: Thumbnail) -> None:
        old = self._items.pop(key, None)
        if old is not None:
            self.bytes -= len(old.payload)
        self._items[key] = item
        self.bytes += len(item.payload)
        while self._items and (len(self._items) > self.max_entries or self.bytes > self.max_bytes):
            _, gone = self._items.popitem(last=False)
            self.bytes -= len(gone.payload)


def cache_of(services: "Services") -> ThumbnailCache:
    """The server's thumbnail cache (``Services.thumbnails``)."""
    return services.thumbnails


def thumbnail_request(vol: "OpenVolume", preset: str, size: int, fmt: str, quality: int = 85) -> dict:
    """The render request of one thumbnail: the preset's scene on the volume, framed closer, step 1."""
    base = framing_camera(np.asarray(vol.loaded.extent))
    camera = {"position": [c * ZOOM for c in base.position], "height": base.height * ZOOM}
    scene = Scene.from_json({"preset": preset, "camera": camera, "render": {"step": STEP}},
                            default_camera=base, max_lights=None)
    return {"scene_id": f"thumbnail:{preset}", "volume": {"key": vol.key, "spec": dict(vol.spec)},
            "scene": scene.to_json(), "versions": scene.versions_json(), "width": size, "height": size,
            "format": fmt, "quality": quality, "interactive": False}
