"""Server limits: each a named field with the reason for its number.

Defaults suit one GPU serving a handful of people. Override them from a TOML or JSON
file (``[limits]`` table or top-level keys) and/or ``key=value`` strings from the
command line; :meth:`Limits.to_json` is what ``server.hello`` reports, so clients can
adapt instead of discovering limits by failing.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any, Iterable, Mapping

from ..render.resources import DEFAULT_GPU_BYTES, DEFAULT_HOST_BYTES
from .errors import LimitExceeded

MiB = 1 << 20
GiB = 1 << 30


@dataclass(frozen=True)
class Limits:
    # Largest incoming websocket message. Text requests are a few KiB; the big ones are
    # binary upload chunks (upload_chunk_bytes + header), so 16 MiB leaves wide margin while
    # bounding what one message can make the gateway buffer. Larger messages close the
    # connection with code 1009 (websockets enforces it before we see the bytes).
    max_message_bytes: int = 16 * MiB
    # Largest image side: the GL_MAX_TEXTURE_SIZE/viewport floor on the GPUs we target is
    # 16384, but 4096 is already a 4K screenshot and bounds worker memory per frame.
    max_image_side: int = 4096
    # Largest image area: a float32 RGBA raw frame of 4096^2 is 256 MiB, the most we let
    # one request make the worker allocate and ship.
    max_image_pixels: int = 4096 * 4096
    # Largest volume (voxels * bytes per voxel): 1 GiB is a 1024^3 u1 or 512^2x2048 u2,
    # about what fits as a 3D texture with derived fields beside it on a 8-16 GiB GPU.
    max_volume_bytes: int = 1 * GiB
    # Seconds the render worker may take to read and describe a volume (volume.open/commit)
    # before it is abandoned: the worker is killed and restarted, the open fails with -32002.
    # A max_volume_bytes volume reads in ~5 s from a local disk and decodes (gzip NRRD/NIfTI)
    # in ~20 s, its histogram takes ~1 s; 60 s leaves room for a slow disk, while a FIFO or a
    # stalled network mount cannot hold an open (or the worker's io lane) forever.
    load_timeout_s: int = 60
    # Scenes per connection: a viewer needs 1-4 (views, comparisons); 16 catches leaks in
    # scripts without getting in anyone's way.
    max_scenes_per_connection: int = 16
    # Volumes per connection: each may hold up to max_volume_bytes in gateway and worker
    # memory, so this caps one connection's footprint at 8 GiB in the worst case.
    max_volumes_per_connection: int = 8
    # Frame streams per connection: a quad view is 4; more streams share the same worker
    # and would just slow each other down.
    max_subscriptions_per_connection: int = 4
    # Unacknowledged frames per subscription: 2 keeps one frame on the wire while the next
    # is rendered (pipelining) but never lets a slow reader queue stale frames
    # (latest wins beyond it).
    frames_in_flight: int = 2
    # Upload chunk payload: 1 MiB keeps each binary message far below max_message_bytes and
    # lets the connection interleave requests (scene edits) between chunks.
    upload_chunk_bytes: int = 1 * MiB
    # Files in one upload (volume.upload {files}): a DICOM series comes one file per slice;
    # 4096 holds a 0.5 mm whole-body CT (about 3600 slices) and bounds the bookkeeping per upload.
    max_upload_files: int = 4096
    # Bytes one connection keeps in uploads on the server's disk (uploads in progress plus the
    # volumes committed from them, until closed): two max_volume_bytes volumes stored as files.
    # Past it a person closes an uploaded volume before sending the next. More -> -32002.
    max_upload_bytes_per_connection: int = 2 * GiB
    # Bytes all connections together keep in uploads (the state dir's disk): four connections at
    # their per-connection maximum. Past it, or when the disk has less free space than the upload
    # plus upload_free_reserve_bytes, volume.upload answers -32009 (storage full) before any byte
    # is written (issue 12, hole 8: 64 connections x 8 x 1 GiB had no bound).
    max_upload_bytes_total: int = 8 * GiB
    # Free space the uploads must leave on the state dir's disk (logs, the job store, the OS).
    upload_free_reserve_bytes: int = 1 * GiB
    # Concurrent websocket connections. Measured (docs/BENCHMARKS.md, "Robustness"): 100 mixed clients
    # (70 viewers dragging now and then, still loops, upload cycles, reconnect loops, a non-reader)
    # ran 10 minutes against one worker with 0 errors for the well-behaved ones; with the default 64
    # the same mix had 36 refused (issue 12, hole 10). 128 leaves that mix room; past it each drag
    # gets too small a share of the one worker, so refuse (HTTP 503, Retry-After) rather than degrade all.
    max_connections: int = 128
    # Slow calls (render, volume.open/commit/list) running at once per connection: each
    # holds a queued still or a loading volume; 32 is far beyond what a viewer needs and
    # stops a script from queueing unbounded work on the shared worker.
    max_pending_requests: int = 32
    # Bytes queued for one connection before the gateway stops reading its requests and rendering
    # its stills (back-pressure; both resume below half). 32 MiB holds two 1024^2 raw float frames or
    # hundreds of JPEG frames, far more than a viewer keeps in flight, and a reader on a 100 Mbit/s
    # link drains it in under 3 s; max_connections (128) at the bound are 4 GiB. A client that never
    # reads cannot grow the server past it plus the one frame rendering for it.
    max_outbox_bytes: int = 32 * MiB
    # Seconds a connection may make no send progress (nothing drained while data waits)
    # before it is dropped and its buffers freed. Longer than a phone's or a wifi roam's
    # typical stall (a few seconds) and than websockets' 20 s keepalive, short enough that a
    # non-reading client holds its memory for under a minute.
    send_stall_timeout_s: int = 30
    # Samples one frame may take at most: pixels x (volume diagonal / world step + 2), the bound
    # the renderers' loops run to (render/workload.py). 2^35 (3.4e10) holds a 4096^2 screenshot
    # of a 512^3 volume at the default step 0.5 (3.0e10); one 2048^2 frame at step 1e-4 (1.8e13,
    # issue 12 hole 4: 464 s of a shared worker) or step 1e-9 (which overflowed the shader's step
    # count) is refused with -32002 at the field that asked for it. Stills run in parts
    # (net/scheduler.py), so even a frame at the bound shares the worker fairly.
    max_samples_per_frame: int = 2**35
    # Samples along one ray at most (the same diagonal / world step): 2^20 is a ray through a
    # 1024^3 volume at step 0.0017, far finer than any converged reference needs, and keeps the
    # shader's step count (an int) far from overflowing. -32002 at /params/render/step.
    max_samples_per_ray: int = 2**20
    # Frame-time target of interactive frames (ms): their image scale and step adapt to it
    # (ParaView's LOD, render/workload.py), and each part of a still takes about this long, so a
    # drag that starts while a still renders waits at most one part. 50 ms is 20 frames/s, the
    # usual floor for a drag to feel direct.
    frame_time_target_ms: int = 50
    # Lights per scene: Blinn-Phong sums over every light per shaded sample, so each costs
    # a few percent of a shaded frame; 8 is what the fixed-function era and VTK offer and
    # more than lighting design needs. More -> -32002 at /params/lights.
    max_lights: int = 8
    # Render worker's resource cache budgets (render/resources.py, LRU by bytes): GPU
    # textures/programs/targets and host-side tables. Defaults and their reasons are the
    # resource cache's; the gateway passes these to the engine (ServerConfig.engine_kwargs).
    gpu_cache_bytes: int = DEFAULT_GPU_BYTES
    host_cache_bytes: int = DEFAULT_HOST_BYTES

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"limit {f.name} must be a positive integer, got {v!r}")
        if self.upload_chunk_bytes + 64 * 1024 > self.max_message_bytes:
            raise ValueError("upload_chunk_bytes must leave room for the header below max_message_bytes")

    # -- construction ---------------------------------------------------------------
    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], base: "Limits | None" = None) -> "Limits":
        """A copy of ``base`` (default: the defaults) with the given fields replaced; unknown keys raise."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown limit {unknown[0]!r}; known: {', '.join(sorted(known))}")
        return replace(base or cls(), **{k: int(v) for k, v in values.items()})

    @classmethod
    def from_file(cls, path: str | Path, base: "Limits | None" = None) -> "Limits":
        """Read limits from a ``.toml`` or ``.json`` file: a ``limits`` table, or top-level keys."""
        p = Path(path)
        text = p.read_text()
        data = tomllib.loads(text) if p.suffix.lower() == ".toml" else json.loads(text)
        if not isinstance(data, dict):
            raise ValueError(f"{p}: expected a table of limits")
        if isinstance(data.get("limits"), dict):
            data = data["limits"]
        else:
            # A server config file may hold other tables ([server], [jobs]); top-level scalars
            # are limits, tables are someone else's.
            data = {k: v for k, v in data.items() if not isinstance(v, dict)}
        return cls.from_mapping(data, base)

    @classmethod
    def load(cls, config: str | Path | None = None, overrides: Iterable[str] | Mapping[str, Any] = ()) -> "Limits":
        """Defaults, then the config file, then CLI overrides (``"key=value"`` strings or a mapping)."""
        limits = cls.from_file(config) if config else cls()
        if isinstance(overrides, Mapping):
            return cls.from_mapping(overrides, limits)
        parsed: dict[str, Any] = {}
        for item in overrides:
            key, sep, value = item.partition("=")
            if not sep:
                raise ValueError(f"limit override {item!r} must be key=value")
            parsed[key.strip()] = int(value.strip().replace("_", ""))
        return cls.from_mapping(parsed, limits)

    def to_json(self) -> dict[str, int]:
        """The limits as reported by ``server.hello``."""
        return asdict(self)

    # -- checks ---------------------------------------------------------------------
    def check_image(self, width: int, height: int, prefix: str = "/params") -> None:
        """Raise :class:`LimitExceeded` (pointing at the field) if an image is too large."""
        for name, v in (("width", width), ("height", height)):
            if v > self.max_image_side:
                raise LimitExceeded("max_image_side", v, self.max_image_side, path=f"{prefix}/{name}")
        if width * height > self.max_image_pixels:
            raise LimitExceeded("max_image_pixels", width * height, self.max_image_pixels, path=f"{prefix}/width")

    def check_volume_bytes(self, nbytes: int, path: str | None = None) -> None:
        if nbytes > self.max_volume_bytes:
            raise LimitExceeded("max_volume_bytes", nbytes, self.max_volume_bytes, path=path)

    def check_upload_files(self, count: int, nbytes: int, path: str | None = None) -> None:
        """A file upload: at most max_upload_files files holding at most twice max_volume_bytes
        (stored data may shrink 2x on load, as volume.open assumes)."""
        if count > self.max_upload_files:
            raise LimitExceeded("max_upload_files", count, self.max_upload_files, path=path)
        if nbytes > 2 * self.max_volume_bytes:
            raise LimitExceeded("max_volume_bytes", nbytes, self.max_volume_bytes, path=path, message=(
                f"the files hold {nbytes} bytes, more than twice max_volume_bytes={self.max_volume_bytes}: "
                "too big to fit once read (server.hello lists the limits)"))

    def check_count(self, limit: str, current: int, path: str | None = None) -> None:
        """Raise if adding one more object would exceed the named per-connection limit."""
        maximum = getattr(self, limit)
        if current + 1 > maximum:
            raise LimitExceeded(limit, current + 1, maximum, path=path)
