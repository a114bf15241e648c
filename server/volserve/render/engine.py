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
from .encode import encode_frame, encode_srgb8
from .readback import FrameBytes, RowReader
from .renderer import Renderer
from .resources import DEFAULT_GPU_BYTES, DEFAULT_HOST_BYTES
from .scene import Scene
from .stills import StillJobs
from .workload import PREVIEW_RUNG, quality, rung_for, rung_of, samples_bound

#: Seconds per volume sample assumed before the first frame measured it (llvmpipe on 2 cores does
#: ~50-200 M samples/s, a GPU 10-100x more): decides whether a still needs a preview.
PRIOR_S_PER_SAMPLE = 1e-8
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
    op_lanes = {"describe": "io", "probe": "io"}

    def __init__(self, gpu_cache_bytes: int = DEFAULT_GPU_BYTES, host_cache_bytes: int = DEFAULT_HOST_BYTES) -> None:
        self.renderer = Renderer(gpu_cache_bytes=gpu_cache_bytes, host_cache_bytes=host_cache_bytes)
        self.volumes = LoadedVolumes(MAX_VOLUMES)
        self.stills = StillJobs()
        #: seconds per volume sample of recent frames (render/stills.py sizes bands with it)
        self.s_per_sample: float | None = None
        self._builds_seen = 0

    def info(self) -> dict:
        return gl_info()

    def volume(self, key: str, spec: dict) -> Volume:
        vol, evicted = self.volumes.get(key, lambda: load_volume(spec))
        for old in evicted:
            # A re-read volume gets a new version, so the old one's resources can never hit again.
            self.renderer.cache.drop_volume(old.version)
        return vol

    def warm(self) -> None:
        """Compile what every first frame needs, before any request: the OpenCL kernels (histogram,
        min-max bricks, empty-space map), the default ray-cast program and the JPEG encoder, on a
        tiny synthetic volume whose resources are dropped after. The child runs this on its main
        lane right after saying ready (proc/child.py), so requests queue behind it, and the first
        ``volume.open`` after a start or a restart does not pay for the compiles."""
        from ..volume.description import describe_volume
        from ..volume.synthetic import make_synthetic
        from .camera import framing_camera
        vol = make_synthetic({"kind": "sphere", "size": 8})
        tf = describe_volume(vol)["default_tf"]
        rgba = self.renderer.render(Scene.from_json({"tf": tf}, default_camera=framing_camera(vol.extent)), vol, 8, 8)
        encode_frame(rgba, "jpeg")
        self.renderer.cache.drop_volume(vol.version)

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
        """One frame, or one part of a progressive still when ``req`` has ``part = {job, budget_ms}``.

        The header carries ``render_ms`` (passes), ``readback_ms`` (display-encoding pass and
        read), ``encode_ms`` (codec), ``samples`` (the frame's samples bound, render/workload.py).
        A part that did not finish the frame answers ``part = {job, rows_done, rows, done: false}``
        and no payload (render/stills.py).
        """
        t0 = time.perf_counter()
        vol = self.volume(req["volume"]["key"], req["volume"]["spec"])
        scene = self.scene(req["scene"], req["versions"])
        fmt = req.get("format", "jpeg")
        width, height = int(req["width"]), int(req["height"])
        interactive = bool(req.get("interactive", False))
        part = req.get("part")
        if part is not None and not interactive:
            return self._render_part(req, part, vol, scene, fmt, width, height, t0)
        out = self.renderer.render(scene, vol, width, height, interactive=interactive,
                                   read=RowReader(self.renderer, fmt))
        step = scene.render.for_quality(interactive).step
        samples = samples_bound(out.width, out.height, vol.dims, vol.spacing, step)
        if not interactive:
            self._learn(samples, out.render_s)
        return self._encode(out, fmt, int(req.get("quality", 90)), samples, time.perf_counter() - t0 - out.render_s
                            - out.readback_s)

    def _render_part(self, req: dict, part: dict, vol: Volume, scene: Scene, fmt: str, width: int, height: int,
                     t0: float) -> tuple[dict, bytes]:
        budget = max(0.001, float(part.get("budget_ms", 50.0)) / 1e3)
        job = self.stills.get(str(part["job"]), fmt, width, height)
        job.parts += 1
        step = scene.render.step
        per_row = samples_bound(width, 1, vol.dims, vol.spacing, step)
        if part.get("preview") and job.next_row == 0 and job.parts == 1:
            full = (self.s_per_sample or PRIOR_S_PER_SAMPLE) * per_row * height
            if full > budget:
                return self._preview(req, job, vol, scene, fmt, width, height, budget, full, t0)
        while not job.done:
            elapsed = time.perf_counter() - t0
            rows = job.next_rows(budget - elapsed, self.s_per_sample, per_row)
            tb = time.perf_counter()
            built = sum(self.renderer.cache.builds.values())
            self.renderer.render(scene, vol, width, height, rows=rows, read=RowReader(self.renderer, fmt, rows, job.out))
            job.advance(rows, time.perf_counter() - tb)
            job.built = job.built or sum(self.renderer.cache.builds.values()) != built
            left = budget - (time.perf_counter() - t0)
            if job.done or job.row_s is None or left < job.row_s * max(1, job.last_rows) * 0.5:
                break
        if not job.done:
            return {"width": width, "height": height, "format": fmt,
                    "part": {"job": job.id, "rows_done": job.next_row, "rows": height, "done": False},
                    "render_ms": round(job.out.render_s * 1e3, 3), "readback_ms": round(job.out.readback_s * 1e3, 3),
                    "encode_ms": 0.0}, b""
        self.stills.drop(job.id)
        # A whole still's rate, not a band's: rows differ many times in cost (stills.py next_rows);
        # not one whose bands built resources (their time says nothing about the next still).
        if not job.built and job.out.render_s > 0:
            self._rate(job.out.render_s / (per_row * height))
        header, payload = self._encode(job.out, fmt, int(req.get("quality", 90)),
                                       samples_bound(width, height, vol.dims, vol.spacing, step), 0.0)
        header["part"] = {"job": job.id, "rows_done": height, "rows": height, "done": True, "parts": job.parts,
                          "bands": job.bands}
        return header, payload

    def _preview(self, req: dict, job, vol: Volume, scene: Scene, fmt: str, width: int, height: int,
                 budget: float, full: float | None, t0: float) -> tuple[dict, bytes]:
        """A still's first part when the still will not fit it: a coarse frame at once (render/stills.py)."""
        own = scene.render.interactive
        base = rung_of(own.scale, max(own.step, scene.render.step), scene.render.step)
        rung = max(base, PREVIEW_RUNG if self.s_per_sample is None else rung_for(0.5 * budget / full))
        parts = req["scene"]
        if rung > base:
            q = quality(rung)
            render = dict(parts.get("render", {}))
            render["interactive"] = {**render.get("interactive", {}), "scale": q.scale,
                                     "step": min(64.0, scene.render.step * q.step_ratio)}
            scene = self.scene({**parts, "render": render}, req["versions"])
        out = self.renderer.render(scene, vol, width, height, interactive=True, read=RowReader(self.renderer, fmt))
        samples = samples_bound(out.width, out.height, vol.dims, vol.spacing, scene.render.for_quality(True).step)
        header, payload = self._encode(out, fmt, int(req.get("quality", 90)), samples,
                                       time.perf_counter() - t0 - out.render_s - out.readback_s)
        header.update(preview=True, lod={"rung": rung},
                      part={"job": job.id, "rows_done": 0, "rows": height, "done": False})
        return header, payload

    def _encode(self, out: FrameBytes, fmt: str, quality: int, samples: int, other_s: float) -> tuple[dict, bytes]:
        t1 = time.perf_counter()
        if fmt in ("jpeg", "png"):
            payload = encode_srgb8(out.array(), fmt, quality=quality)
        else:
            payload = encode_frame(out.array(), fmt, quality=quality)
        t2 = time.perf_counter()
        header = {"width": out.width, "height": out.height, "format": fmt,
                  "channels": 3 if fmt == "jpeg" else 4,
                  "dtype": "float32" if fmt == "raw" else ("float16" if fmt == "exr" else "uint8"),
                  "render_ms": round((out.render_s + max(other_s, 0.0)) * 1e3, 3),
                  "readback_ms": round(out.readback_s * 1e3, 3), "encode_ms": round((t2 - t1) * 1e3, 3),
                  "samples": samples}
        return header, payload

    def _learn(self, samples: int, seconds: float) -> None:
        """Seconds per bound sample of still-quality work, a moving average over one-shot still frames
        and whole progressive stills (it floors a still's band sizes and decides on its preview).

        Interactive frames, previews and single bands are left out: adaptive steps and coarse scales
        make their samples cheaper than a still's, and a band's rows may be background, nearly free.
        Frames that built resources (a program compiled, a volume uploaded) are left out too: their
        time says nothing about the next frame's."""
        builds = sum(self.renderer.cache.builds.values())
        fresh, self._builds_seen = builds != self._builds_seen, builds
        if samples <= 0 or seconds <= 0 or fresh:
            return
        self._rate(seconds / samples)

    def _rate(self, rate: float) -> None:
        self.s_per_sample = rate if self.s_per_sample is None else 0.7 * self.s_per_sample + 0.3 * rate

    def drop_job(self, job_id: str) -> bool:
        """Forget a progressive still the gateway abandoned (new input, or its requester left)."""
        return self.stills.drop(job_id)

    def probe(self, req: dict) -> dict:
        """``volume.probe``: values under world points (volume/probe.py), io lane (numpy, no GL)."""
        from ..volume.description import read_errors
        from ..volume.probe import probe
        with read_errors():
            vol, _ = self.volumes.get(req["volume"]["key"], lambda: load_volume(req["volume"]["spec"]), evict=False)
        return probe(vol, req["points"], req.get("interpolation", "linear"))

    def drop_scene(self, scene_id: str) -> None:
        """Nothing is held per scene (resources are keyed by versions and age out by LRU)."""

    def drop_volume(self, key: str) -> None:
        vol = self.volumes.pop(key, None)
        if vol is not None:
            self.renderer.cache.drop_volume(vol.version)

    def stats(self) -> dict:
        return {**self.renderer.stats(), "stills": self.stills.stats()}
