"""The render worker's engine: protocol-level render requests → encoded frames.

Lives in the worker process that owns the GL context. The gateway sends the full scene
state with every request (so a restarted worker needs nothing else); the engine keeps one
:class:`Scene` per scene id and applies only the parts whose gateway version moved, so
the resource cache sees the same versions and rebuilds only what an edit invalidates.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from pathlib import Path

from ..volume import Volume
from .context import gl_info
from .encode import encode_frame
from .renderer import Renderer
from .scene import PARTS, Scene

#: Volumes kept loaded in the worker; older ones are re-read from their spec on demand.
MAX_VOLUMES = 4


def load_volume(spec: dict) -> Volume:
    """Open a volume from a gateway spec: {path}, {synthetic: {...}} or {raw: {...}}."""
    if "path" in spec:
        from ..volume.readers import open_volume
        return open_volume(Path(spec["path"]))
    if "synthetic" in spec:
        from ..volume.synthetic import make_synthetic
        return make_synthetic(spec["synthetic"])
    if "raw" in spec:
        from ..volume.readers import read_raw
        r = spec["raw"]
        return read_raw(Path(r["path"]), dims=tuple(r["dims"]), dtype=r["dtype"],
                        endian=r.get("endian", "little"), spacing=tuple(r.get("spacing", (1, 1, 1))))
    raise ValueError(f"volume spec needs path, synthetic or raw: {sorted(spec)}")


class Engine:
    def __init__(self) -> None:
        self.renderer = Renderer()
        self.volumes: OrderedDict[str, Volume] = OrderedDict()
        self.scenes: dict[str, tuple[Scene, dict[str, int]]] = {}

    def info(self) -> dict:
        return gl_info()

    def volume(self, key: str, spec: dict) -> Volume:
        vol = self.volumes.get(key)
        if vol is None:
            vol = self.volumes[key] = load_volume(spec)
            while len(self.volumes) > MAX_VOLUMES:
                self.volumes.popitem(last=False)
        self.volumes.move_to_end(key)
        return vol

    def scene(self, scene_id: str, parts: dict, versions: dict[str, int]) -> Scene:
        entry = self.scenes.get(scene_id)
        if entry is None:
            scene = Scene.from_json(parts)
            self.scenes[scene_id] = (scene, dict(versions))
            return scene
        scene, seen = entry
        changed = {p: parts[p] for p in PARTS if p in parts and versions.get(p) != seen.get(p)}
        if changed:
            scene.update(changed)
            seen.update({p: versions.get(p) for p in changed})
        return scene

    def render(self, req: dict) -> tuple[dict, bytes]:
        t0 = time.perf_counter()
        vol = self.volume(req["volume"]["key"], req["volume"]["spec"])
        scene = self.scene(req["scene_id"], req["scene"], req.get("versions", {}))
        img = self.renderer.render(scene, vol, int(req["width"]), int(req["height"]),
                                   interactive=bool(req.get("interactive", False)))
        t1 = time.perf_counter()
        fmt = req.get("format", "jpeg")
        payload = encode_frame(img, fmt, quality=int(req.get("quality", 90)))
        t2 = time.perf_counter()
        header = {"width": img.shape[1], "height": img.shape[0], "format": fmt,
                  "channels": 3 if fmt == "jpeg" else 4,
                  "dtype": "float32" if fmt == "raw" else ("float16" if fmt == "exr" else "uint8"),
                  "render_ms": round((t1 - t0) * 1e3, 3), "encode_ms": round((t2 - t1) * 1e3, 3)}
        return header, payload

    def drop_scene(self, scene_id: str) -> None:
        self.scenes.pop(scene_id, None)

    def drop_volume(self, key: str) -> None:
        vol = self.volumes.pop(key, None)
        if vol is not None:
            v = vol.version  # unique among all versions in the process (versions.py)
            self.renderer.cache.drop(lambda kind, k: k == v or (isinstance(k, tuple) and v in k))

    def stats(self) -> dict:
        return self.renderer.stats()
