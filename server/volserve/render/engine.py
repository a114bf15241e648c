"""The render worker's engine: protocol-level render requests → encoded frames.

Lives in the worker process that owns the GL context. The gateway sends the full scene
state with every request (so a restarted worker needs nothing else); the engine rebuilds
the :class:`Scene` from it with the gateway's versions and keeps no copy, so those
versions are the resource cache's keys and an edit rebuilds only what it invalidates.
"""

from __future__ import annotations

import time
from pathlib import Path

from ..volume import Volume
from ..volume.loaded import LoadedVolumes
from .context import gl_info
from .encode import encode_frame
from .renderer import Renderer
from .resources import DEFAULT_GPU_BYTES, DEFAULT_HOST_BYTES
from .scene import Scene

#: Volumes kept loaded in the worker; older ones are re-read from their spec on demand.
MAX_VOLUMES = 4


def load_volume(spec: dict) -> Volume:
    """Open a volume from a gateway spec: {path}, {synthetic: {...}} or {raw: {...}}."""
    if "path" in spec:
        from ..volume.readers import open_volume
        from ..volume.specs import open_options
        return open_volume(Path(spec["path"]), **open_options(spec))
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
    """Args: the resource cache budgets in bytes (render/resources.py has the defaults)."""

    # Served by volserve.proc: GL ops on the main thread (where the context was made);
    # describe (a file read and a histogram, no GL) in a lane of its own, so a slow or
    # stuck read does not hold up frames of volumes already loaded.
    concurrency = {"main": 1, "io": 1}
    op_lanes = {"describe": "io"}

    def __init__(self, gpu_cache_bytes: int = DEFAULT_GPU_BYTES, host_cache_bytes: int = DEFAULT_HOST_BYTES) -> None:
        self.renderer = Renderer(gpu_cache_bytes=gpu_cache_bytes, host_cache_bytes=host_cache_bytes)
        self.volumes = LoadedVolumes(MAX_VOLUMES)

    def info(self) -> dict:
        return gl_info()

    def volume(self, key: str, spec: dict) -> Volume:
        vol, evicted = self.volumes.get(key, lambda: load_volume(spec))
        for old in evicted:
            # A re-read volume gets a new version, so the old one's resources can never hit again.
            self.renderer.cache.drop_volume(old.version)
        return vol

    def describe(self, volume: dict) -> dict:
        """``{info, extent, nbytes, default_tf}`` of ``{key, spec}`` (io lane); the volume stays
        loaded for the renders that follow, so the gateway never reads voxels."""
        from ..volume.description import describe_volume, read_errors
        with read_errors():
            # evict=False: freeing an evicted volume's GL resources is the main lane's job.
            vol, _ = self.volumes.get(volume["key"], lambda: load_volume(volume["spec"]), evict=False)
        return describe_volume(vol)

    def scene(self, parts: dict, versions: dict) -> Scene:
        """The request's scene. Its versions must be the gateway's: a fresh local one could
        equal another scene's gateway version and hit that scene's cached TF table."""
        # No light bound here: the gateway checked limits.max_lights before sending.
        return Scene.from_json(parts, versions=versions, max_lights=None)

    def render(self, req: dict) -> tuple[dict, bytes]:
        t0 = time.perf_counter()
        vol = self.volume(req["volume"]["key"], req["volume"]["spec"])
        scene = self.scene(req["scene"], req["versions"])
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
        """Nothing is held per scene (resources are keyed by versions and age out by LRU)."""

    def drop_volume(self, key: str) -> None:
        vol = self.volumes.pop(key, None)
        if vol is not None:
            self.renderer.cache.drop_volume(vol.version)

    def stats(self) -> dict:
        return self.renderer.stats()
