"""One connection's state and the RPC handlers that act on it — no sockets here.

A :class:`Session` holds the connection's volumes, scenes, subscriptions and uploads.
It receives text and binary messages (:meth:`Session.handle_text`,
:meth:`Session.handle_binary`) and sends through an ``emit`` callback that only
enqueues; the gateway pumps that queue into the websocket. Tests drive a Session
directly, without a socket.

What it shares with other sessions lives in :class:`Services`: the limits, the data
and state directories, the render backend, the frame scheduler and the
:class:`VolumeCache` (a file opened by two people is read once).

Scenes are JSON plus per-part versions, bumped in one place (:meth:`SceneState.apply`);
every render request carries the full scene, so a restarted worker loses nothing.
"""

from __future__ import annotations

import asyncio
import copy
import itertools
import json
import logging
import math
import os
import re
import secrets
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Awaitable, Callable, Protocol

import numpy as np
from jsonschema.exceptions import best_match

from .. import PROTOCOL_VERSION, __version__
from ..render.camera import framing_camera
from ..render.scene import Scene, SceneError
from ..render.worker import EngineFailure, EngineValueError, WorkerCrashed, WorkerUnavailable
from ..tf import PRESETS
from ..volume import Volume, VolumeError
from ..volume.readers import list_datasets, open_volume, read_raw
from ..volume.synthetic import SYNTHETIC, describe_synthetic, make_synthetic
from . import schemas
from .errors import (BadVolume, FileNotFound, InternalError, InvalidParams, LimitExceeded, RenderFailed, RpcError,
                     UnknownId, UploadError)
from .framing import pack_binary, unpack_binary
from .limits import Limits
from .protocol import (ITEMSIZE, NOTIFICATIONS, Dispatcher, Request, current_request, dumps, error_message,
                       notification_message, pointer)
from .scheduler import FrameScheduler, FrameStream, StillLane
from .volumes import LoadedVolume, Upload, VolumeCache, resolve_data_path

log = logging.getLogger("volserve.net.session")

PARTS = ("camera", "tf", "lights", "render")
FORMATS = ("jpeg", "png", "exr", "raw")
#: Methods that may take long (disk, worker); they run as tasks so the connection keeps
#: reading (acks, scene edits) meanwhile. Everything else runs in arrival order.
SLOW_METHODS = frozenset({"render", "volume.open", "volume.commit", "volume.list"})

_versions = itertools.count(1)  # one process-wide counter: a version names one state of one part
_session_ids = itertools.count(1)


class RenderBackend(Protocol):
    """What sessions need from the render worker (:class:`~volserve.render.worker.RenderWorker`)."""

    info: dict

    async def render(self, request: dict) -> tuple[dict, bytes]: ...
    async def drop_scene(self, scene_id: str) -> None: ...
    async def drop_volume(self, key: str) -> None: ...


def new_id(prefix: str) -> str:
    """Unguessable ids: one connection cannot address another's objects by counting."""
    return f"{prefix}-{secrets.token_hex(6)}"


@dataclass
class OpenVolume:
    id: str
    key: str
    spec: dict
    loaded: LoadedVolume


# -- scenes ----------------------------------------------------------------------------

@dataclass
class SceneState:
    """A scene as the gateway holds it: JSON parts and one version per part."""

    id: str
    volume_id: str
    parts: dict[str, Any]
    versions: dict[str, int] = field(default_factory=lambda: {p: next(_versions) for p in PARTS})
    interacting: bool = False
    last_camera_change: float = -math.inf

    @property
    def version(self) -> int:
        """The scene's version: the newest of its parts' (versions come from one counter)."""
        return max(self.versions.values())

    def merged(self, update: dict[str, Any]) -> dict[str, Any]:
        """The parts after a partial update, without changing anything.

        camera and render merge field by field (render.interactive and render.material
        one level deeper); tf and lights are replaced whole — the same rules as
        :meth:`volserve.render.scene.Scene.update`.
        """
        new = dict(self.parts)
        if "camera" in update:
            new["camera"] = {**self.parts.get("camera", {}), **update["camera"]}
        if "render" in update:
            base = dict(self.parts.get("render", {}))
            for k, v in update["render"].items():
                if k in ("interactive", "material") and isinstance(v, dict) and isinstance(base.get(k), dict):
                    base[k] = {**base[k], **v}
                else:
                    base[k] = v
            new["render"] = base
        for part in ("tf", "lights"):
            if part in update:
                new[part] = update[part]
        return new

    def apply(self, new_parts: dict[str, Any]) -> list[str]:
        """Adopt new parts; bump the version of each part that changed. The one place versions move."""
        changed = [p for p in PARTS if new_parts.get(p) != self.parts.get(p)]
        for p in changed:
            self.versions[p] = next(_versions)
        self.parts = new_parts
        return changed

    def to_json(self) -> dict[str, Any]:
        return {"volume": self.volume_id, **copy.deepcopy(self.parts)}


def check_scene(parts: dict[str, Any], prefix: str = "/params") -> dict[str, Any]:
    """Semantic checks the schema cannot express (camera up parallel to the view, unknown
    preset, bad basis parameters), by building the renderer's own Scene from the JSON.

    Returns:
        The normalised parts (defaults filled in, presets expanded), so scene.get shows
        what is rendered and an update equal in substance changes no version.

    Raises:
        InvalidParams: with the path of the offending field.
    """
    try:
        return Scene.from_json(parts).to_json()
    except SceneError as e:
        # The scene model's messages may start with their own relative pointer; we give the full one.
        text = re.sub(r"^/[^\s:]*: ", "", str(e))
        raise InvalidParams(f"{prefix}{e.path}: {text}", path=f"{prefix}{e.path}", reason="scene") from None


# -- services --------------------------------------------------------------------------

@dataclass
class Services:
    """What every session of one server shares."""

    limits: Limits
    data_dir: Path
    state_dir: Path
    backend: RenderBackend
    scheduler: FrameScheduler
    volumes: VolumeCache = field(default_factory=VolumeCache)
    #: seconds without interactive updates before a still follows (adaptive quality)
    still_delay: float = 0.3
    #: camera changes closer than this (seconds) count as interaction even without the flag
    interactive_interval: float = 0.25
    #: validate every result against its schema (tests: a handler drifting from the contract fails)
    check_results: bool = False
    dispatcher: Dispatcher | None = None
    _background: set[asyncio.Task] = field(default_factory=set)

    def __post_init__(self) -> None:
        self.data_dir = Path(self.data_dir).resolve()
        self.state_dir = Path(self.state_dir).resolve()
        if self.dispatcher is None:
            self.dispatcher = build_dispatcher(self.limits, self.check_results)

    @property
    def uploads_dir(self) -> Path:
        return self.state_dir / "uploads"

    def background(self, coro: Awaitable[Any]) -> None:
        """Run housekeeping (worker drops) without making a client wait for it."""
        task = asyncio.ensure_future(coro)
        self._background.add(task)
        task.add_done_callback(self._background.discard)

    def capabilities(self) -> dict:
        from ..render.options import COMPOSITING, RENDERERS
        return {
            "renderers": list(RENDERERS),
            "compositing": list(COMPOSITING),
            "formats": list(FORMATS),
            "presets": list(PRESETS),
            "synthetic": list(SYNTHETIC),
            "limits": self.limits.to_json(),
            "gl": dict(getattr(self.backend, "info", {}) or {}),
            "notifications": list(NOTIFICATIONS),
            "batches": False,
        }


def render_error(exc: BaseException, scene_id: str | None = None) -> RpcError:
    """Map a worker/engine failure to the wire error a client can act on."""
    if isinstance(exc, RpcError):
        return exc
    data = {"scene": scene_id} if scene_id else {}
    if isinstance(exc, EngineValueError):
        # Content the engine refused at render time; path points into the scene (as scene.get returns it).
        return RenderFailed(f"render refused the scene: {exc}", path=exc.path or None, reason=exc.kind, data=data)
    if isinstance(exc, WorkerCrashed):
        return RenderFailed(f"the render worker crashed on this frame twice and was restarted ({exc}); "
                            "the scene may trigger a driver bug — try a smaller image or simpler options",
                            reason="worker crashed", data=data)
    if isinstance(exc, WorkerUnavailable):
        return RenderFailed(f"no render worker is available: {exc}", reason="worker unavailable", data=data)
    error_id = uuid.uuid4().hex[:12]
    if isinstance(exc, EngineFailure):
        log.error("internal error %s in the render engine: %s\n%s", error_id, exc, exc.child_traceback)
    else:
        log.error("internal error %s while rendering", error_id, exc_info=exc)
    return InternalError(error_id)


# -- the session -----------------------------------------------------------------------

class Session:
    """One connection: its objects, its lanes in the scheduler, and the RPC handlers.

    Args:
        services: shared server state.
        emit: enqueue one outgoing websocket message (str: text, bytes: binary). Must not block.
    """

    def __init__(self, services: Services, emit: Callable[[str | bytes], None], peer: str = "") -> None:
        self.services = services
        self.limits = services.limits
        self.emit = emit
        self.peer = peer
        self.id = f"c{next(_session_ids)}"
        self.volumes: dict[str, OpenVolume] = {}
        self.scenes: dict[str, SceneState] = {}
        self.subscriptions: dict[str, tuple[FrameStream, str]] = {}
        self.uploads: dict[str, Upload] = {}
        self.stills = StillLane(self.id, services.scheduler)
        services.scheduler.add_lane(self.stills)
        self._tasks: set[asyncio.Task] = set()
        self._render_seq = itertools.count(1)
        self.closed = False

    # -- message pumping -----------------------------------------------------------
    async def handle_text(self, text: str) -> None:
        """Handle one text message; replies go out through ``emit`` (slow methods finish later)."""
        dispatcher = self.services.dispatcher
        assert dispatcher is not None
        parsed = dispatcher.parse(text)
        if isinstance(parsed, dict):
            if parsed:
                self._send_json(parsed)
            return
        if parsed.method in SLOW_METHODS:
            if len(self._tasks) >= self.limits.max_pending_requests:
                err = LimitExceeded("max_pending_requests", len(self._tasks) + 1, self.limits.max_pending_requests)
                if not parsed.notification:
                    self._send_json(error_message(parsed.id, err))
                return
            task = asyncio.ensure_future(self._call(parsed))
            self._tasks.add(task)
            task.add_done_callback(self._tasks.discard)
            # Let the task run up to its first real wait, so it snapshots the state as of its
            # arrival (a render followed by a scene.update shows the scene before the update).
            await asyncio.sleep(0)
            return
        await self._call(parsed)

    async def _call(self, req: Request) -> None:
        reply = await self.services.dispatcher.call(req, self)  # type: ignore[union-attr]
        if reply is not None and not self.closed:
            self._send_json(reply)

    async def handle_binary(self, data: bytes) -> None:
        """A binary message: an upload chunk. Problems are answered as errors with id null."""
        try:
            header, payload = unpack_binary(data)
            first = best_match(schemas.validator("binary.json#/$defs/upload").iter_errors(header))
            if first is not None:
                # The path points into the binary header (there is no params object).
                raise InvalidParams(f"binary upload header: {first.message}", path=pointer(first, ""))
            await self._upload_chunk(header, payload)
        except RpcError as e:
            self._send_json(error_message(None, e))
        except Exception:  # e.g. the disk filled up: report it, keep the connection
            error_id = uuid.uuid4().hex[:12]
            log.error("internal error %s handling a binary message", error_id, exc_info=True)
            self._send_json(error_message(None, InternalError(error_id)))

    def _send_json(self, msg: dict) -> None:
        self.emit(dumps(msg))

    def _send_frame(self, header: dict, payload: bytes) -> None:
        if not self.closed:
            self.emit(pack_binary(header, payload))

    async def close(self) -> None:
        """The connection ended: cancel work, free volumes, forget scenes in the worker."""
        if self.closed:
            return
        self.closed = True
        for task in list(self._tasks):
            task.cancel()
        self.stills.cancel_all()
        self.services.scheduler.remove_lane(self.stills)
        for stream, _ in self.subscriptions.values():
            stream.close()
        self.subscriptions.clear()
        for sid in list(self.scenes):
            self.services.background(self.services.backend.drop_scene(sid))
        self.scenes.clear()
        for vid in list(self.volumes):
            self._release_volume(vid)
        for up in self.uploads.values():
            self._remove_file(up.path)
        self.uploads.clear()

    # -- lookups -------------------------------------------------------------------
    def _scene(self, sid: str, path: str) -> SceneState:
        scene = self.scenes.get(sid)
        if scene is None:
            raise UnknownId("scene", sid, path=path)
        return scene

    def _volume(self, vid: str, path: str) -> OpenVolume:
        vol = self.volumes.get(vid)
        if vol is None:
            raise UnknownId("volume", vid, path=path)
        return vol

    def _stream(self, sub: str, path: str = "/params/subscription") -> FrameStream:
        entry = self.subscriptions.get(sub)
        if entry is None:
            raise UnknownId("subscription", sub, path=path)
        return entry[0]

    # -- server ----------------------------------------------------------------------
    async def hello(self, params: dict) -> dict:
        if params.get("client"):
            log.info("session %s (%s): client %s", self.id, self.peer, params["client"])
        return {"protocol": PROTOCOL_VERSION, "server": f"volserve {__version__}",
                "capabilities": self.services.capabilities()}

    # -- volumes ---------------------------------------------------------------------
    async def volume_list(self, params: dict) -> dict:
        try:
            datasets = await asyncio.to_thread(list_datasets, self.services.data_dir)
        except VolumeError as e:
            log.warning("volume.list: %s", e)
            datasets = []
        return {"datasets": datasets, "synthetic": describe_synthetic()}

    def _check_volume_count(self) -> None:
        self.limits.check_count("max_volumes_per_connection", len(self.volumes) + len(self.uploads), path="/params")

    async def volume_open(self, params: dict) -> dict:
        self._check_volume_count()
        if "path" in params:
            rel = params["path"]
            target = resolve_data_path(self.services.data_dir, rel)
            st = target.stat()
            # Refuse before reading what cannot fit: stored data may shrink at most 2x on load
            # (float64 -> float32), so a file above twice the limit never makes it.
            if target.is_file() and st.st_size > 2 * self.limits.max_volume_bytes:
                raise LimitExceeded("max_volume_bytes", st.st_size, self.limits.max_volume_bytes, path="/params/path",
                                    message=f"{rel!r} is {st.st_size} bytes, too big for max_volume_bytes="
                                            f"{self.limits.max_volume_bytes}")
            key = f"file:{target}:{st.st_mtime_ns}:{st.st_size}"
            spec: dict = {"path": str(target)}
            where = "/params/path"

            def load() -> Volume:
                return open_volume(target)
        else:
            synth = params["synthetic"]
            key = "synthetic:" + json.dumps(synth, sort_keys=True, separators=(",", ":"))
            spec = {"synthetic": synth}
            where = "/params/synthetic"

            def load() -> Volume:
                return make_synthetic(synth)
        loaded = await self._acquire(key, load, where, is_file="path" in params)
        return self._add_volume(key, spec, loaded)

    async def _acquire(self, key: str, load: Callable[[], Volume], where: str, is_file: bool,
                       on_free: Callable[[], None] | None = None) -> LoadedVolume:
        try:
            loaded = await self.services.volumes.acquire(key, load, on_free)
        except VolumeError as e:
            if is_file:
                # Name the file as the client knows it, not by the server's directory layout.
                text = str(e).replace(str(self.services.data_dir) + os.sep, "")
                raise BadVolume(text, path=where) from None
            raise InvalidParams(f"{where}: {e}", path=where, reason="synthetic") from None
        except FileNotFoundError as e:
            raise FileNotFound(f"{e.filename or key}: no such file", path=where) from None
        except (OSError, MemoryError) as e:
            raise BadVolume(f"cannot read the volume: {type(e).__name__}: {e}", path=where) from None
        try:
            self.limits.check_volume_bytes(loaded.nbytes, path=where)
        except LimitExceeded:
            self._free_key(key)
            raise
        return loaded

    def _add_volume(self, key: str, spec: dict, loaded: LoadedVolume) -> dict:
        if self.closed:  # the connection went away while the file loaded
            self._free_key(key)
            raise UnknownId("volume", key)
        try:  # again: concurrent opens all passed the check before their loads
            self._check_volume_count()
        except LimitExceeded:
            self._free_key(key)
            raise
        vid = new_id("v")
        self.volumes[vid] = OpenVolume(vid, key, spec, loaded)
        return {"id": vid, "info": loaded.info}

    def _free_key(self, key: str) -> None:
        if self.services.volumes.release(key):
            self.services.background(self.services.backend.drop_volume(key))

    def _release_volume(self, vid: str) -> None:
        vol = self.volumes.pop(vid)
        self._free_key(vol.key)

    async def volume_info(self, params: dict) -> dict:
        return self._volume(params["id"], "/params/id").loaded.info

    async def volume_close(self, params: dict) -> dict:
        vid = params["id"]
        self._volume(vid, "/params/id")
        # Scenes cannot outlive their volume: closing it deletes them (and their streams).
        for sid in [s.id for s in self.scenes.values() if s.volume_id == vid]:
            self._delete_scene(sid)
        self._release_volume(vid)
        return {}

    async def volume_upload(self, params: dict) -> dict:
        self._check_volume_count()
        x, y, z = (int(d) for d in params["dims"])
        dtype = params["dtype"]
        nbytes = x * y * z * ITEMSIZE[dtype]
        self.limits.check_volume_bytes(nbytes, path="/params/dims")  # also in the core; kept for direct callers
        uid = new_id("u")
        path = self.services.uploads_dir / f"{uid}.raw"

        def create() -> None:
            path.parent.mkdir(parents=True, exist_ok=True)
            with open(path, "wb") as fh:
                fh.truncate(nbytes)  # sparse: chunks land at their offsets in any order

        await asyncio.to_thread(create)
        self.uploads[uid] = Upload(uid, params["name"], (x, y, z), dtype,
                                   tuple(float(s) for s in params.get("spacing", (1.0, 1.0, 1.0))),  # type: ignore[arg-type]
                                   params.get("endian", "little"), nbytes, self.limits.upload_chunk_bytes, path)
        return {"upload": uid, "bytes": nbytes, "chunk_bytes": self.limits.upload_chunk_bytes}

    async def _upload_chunk(self, header: dict, payload: bytes) -> None:
        up = self.uploads.get(header["upload"])
        if up is None:
            raise UnknownId("upload", header["upload"], path="/upload")
        offset = int(header["offset"])
        if offset % up.chunk or offset >= up.nbytes:
            raise UploadError(f"upload {up.id}: offset {offset} must be a multiple of chunk_bytes={up.chunk} "
                              f"below {up.nbytes}", path="/offset", data={"upload": up.id})
        expected = min(up.chunk, up.nbytes - offset)
        if len(payload) != expected:
            raise UploadError(f"upload {up.id}: chunk at offset {offset} has {len(payload)} bytes, "
                              f"expected {expected}", data={"upload": up.id, "offset": offset})

        def write() -> None:
            fd = os.open(up.path, os.O_WRONLY)
            try:
                os.pwrite(fd, payload, offset)
            finally:
                os.close(fd)

        await asyncio.to_thread(write)
        up.received.add(offset // up.chunk)

    async def volume_commit(self, params: dict) -> dict:
        uid = params["upload"]
        up = self.uploads.get(uid)
        if up is None:
            raise UnknownId("upload", uid, path="/params/upload")
        missing = sorted(set(range(up.n_chunks)) - up.received)
        if missing:
            raise UploadError(f"upload {uid}: {len(missing)} of {up.n_chunks} chunks missing "
                              f"(first at offset {missing[0] * up.chunk}); send them, then commit again",
                              path="/params/upload", data={"missing": len(missing)})
        del self.uploads[uid]  # it counted against max_volumes_per_connection already
        key = f"upload:{uid}"
        spec = {"raw": {"path": str(up.path), "dims": list(up.dims), "dtype": up.dtype,
                        "spacing": list(up.spacing), "endian": up.endian}}

        def load() -> Volume:
            vol = read_raw(up.path, dims=up.dims, dtype=up.dtype, endian=up.endian, spacing=up.spacing)
            vol.name = up.name
            return vol

        try:
            loaded = await self._acquire(key, load, "/params/upload", is_file=True,
                                         on_free=lambda: self._remove_file(up.path))
        except BadVolume as e:
            self._remove_file(up.path)
            text = e.message.replace(str(up.path), repr(up.name))
            raise UploadError(f"upload {uid} is not a valid volume: {text}", path="/params/upload") from None
        return self._add_volume(key, spec, loaded)

    def _remove_file(self, path: Path) -> None:
        def rm() -> None:
            try:
                path.unlink()
            except FileNotFoundError:
                pass
        self.services.background(asyncio.to_thread(rm))

    async def tf_presets(self, params: dict) -> dict:
        return {"presets": [p.to_json() for p in PRESETS.values()]}

    # -- scenes ----------------------------------------------------------------------
    async def scene_create(self, params: dict) -> dict:
        self.limits.check_count("max_scenes_per_connection", len(self.scenes), path="/params")
        vol = self._volume(params["volume"], "/params/volume")
        camera = framing_camera(np.asarray(vol.loaded.extent)).to_json()
        parts: dict[str, Any] = {"camera": {**camera, **params.get("camera", {})}}
        for p in ("tf", "lights", "render"):
            if p in params:
                parts[p] = params[p]
        if "tf" not in parts and vol.loaded.default_tf is not None:
            parts["tf"] = copy.deepcopy(vol.loaded.default_tf)
        parts = check_scene(parts)
        scene = SceneState(new_id("s"), vol.id, copy.deepcopy(parts))
        self.scenes[scene.id] = scene
        return self._scene_result(scene)

    def _scene_result(self, scene: SceneState) -> dict:
        return {"id": scene.id, "scene": scene.to_json(), "version": scene.version, "versions": dict(scene.versions)}

    async def scene_update(self, params: dict) -> dict:
        scene = self._scene(params["id"], "/params/id")
        update = {p: copy.deepcopy(params[p]) for p in PARTS if p in params}
        new_parts = scene.merged(update)
        new_parts = check_scene(new_parts)
        changed = scene.apply(new_parts)
        now = time.monotonic()
        if "interacting" in params:
            scene.interacting = bool(params["interacting"])
        # Camera edits arriving faster than interactive_interval are a drag even when the
        # client does not say so (scripts, simple viewers).
        interactive = scene.interacting or (
            "camera" in changed and now - scene.last_camera_change < self.services.interactive_interval)
        if "camera" in changed:
            scene.last_camera_change = now
        for stream, sid in self.subscriptions.values():
            if sid != scene.id:
                continue
            if changed:
                stream.mark_dirty(interactive)
            elif params.get("interacting") is False:
                stream.request_still()
        return {"id": scene.id, "version": scene.version, "changed": changed}

    async def scene_get(self, params: dict) -> dict:
        return self._scene_result(self._scene(params["id"], "/params/id"))

    async def scene_delete(self, params: dict) -> dict:
        self._scene(params["id"], "/params/id")
        self._delete_scene(params["id"])
        return {}

    def _delete_scene(self, sid: str) -> None:
        for sub in [k for k, (_, s) in self.subscriptions.items() if s == sid]:
            self.subscriptions.pop(sub)[0].close()
        del self.scenes[sid]
        self.services.background(self.services.backend.drop_scene(sid))

    # -- rendering -------------------------------------------------------------------
    def engine_request(self, scene_id: str, width: int, height: int, fmt: str, quality: int,
                       interactive: bool) -> dict:
        """The full request the worker needs: nothing refers to state it might have lost."""
        scene = self.scenes.get(scene_id)
        if scene is None:
            raise UnknownId("scene", scene_id, message=f"scene {scene_id!r} was deleted")
        vol = self.volumes[scene.volume_id]
        return {"scene_id": scene.id, "volume": {"key": vol.key, "spec": copy.deepcopy(vol.spec)},
                "scene": copy.deepcopy(scene.parts), "versions": dict(scene.versions),
                "width": width, "height": height, "format": fmt, "quality": quality,
                "interactive": interactive}

    async def render(self, params: dict) -> dict:
        scene = self._scene(params["scene"], "/params/scene")
        fmt = params.get("format", "jpeg")
        request = self.engine_request(scene.id, int(params["width"]), int(params["height"]), fmt,
                                      int(params.get("quality", 90)), interactive=False)
        version = scene.version
        try:
            header, payload = await self.stills.submit(request)
        except asyncio.CancelledError:
            raise
        except BaseException as e:  # noqa: BLE001 - mapped to a wire error
            raise render_error(e, scene.id) from None
        seq = next(self._render_seq)
        req = current_request.get(None)
        if req is not None and not req.notification:
            self._send_frame({"type": "frame", "request": req.id, "scene": scene.id, "seq": seq,
                              "version": version, "quality": "still", **header}, payload)
        return {"seq": seq, "width": header["width"], "height": header["height"], "format": header["format"],
                "bytes": len(payload), "render_ms": header["render_ms"], "encode_ms": header["encode_ms"],
                "version": version}

    async def frames_subscribe(self, params: dict) -> dict:
        self.limits.check_count("max_subscriptions_per_connection", len(self.subscriptions), path="/params")
        scene = self._scene(params["scene"], "/params/scene")
        sub = new_id("f")
        width, height = int(params["width"]), int(params["height"])
        fmt, quality = params.get("format", "jpeg"), int(params.get("quality", 90))
        scene_id = scene.id

        def build(interactive: bool) -> tuple[dict, dict]:
            request = self.engine_request(scene_id, width, height, fmt, quality, interactive)
            return request, {"scene": scene_id, "version": self.scenes[scene_id].version}

        def on_error(exc: BaseException, fields: dict) -> None:
            err = render_error(exc, scene_id)
            self._send_json(notification_message("frames.error", {
                "subscription": sub, "scene": scene_id, **({"version": fields["version"]} if "version" in fields else {}),
                "error": err.to_wire()}))

        stream = FrameStream(self.id, sub, self.services.scheduler, build=build, send=self._send_frame,
                             on_error=on_error, window=self.limits.frames_in_flight,
                             still_delay=self.services.still_delay)
        self.subscriptions[sub] = (stream, scene_id)
        self.services.scheduler.add_lane(stream)
        return {"subscription": sub}

    async def frames_ack(self, params: dict) -> dict:
        self._stream(params["subscription"]).ack(int(params["seq"]))
        return {}

    async def frames_unsubscribe(self, params: dict) -> dict:
        self._stream(params["subscription"])
        self.subscriptions.pop(params["subscription"])[0].close()
        return {}


def build_dispatcher(limits: Limits, check_results: bool = False) -> Dispatcher:
    """The method table bound to Session handlers; every protocol method must have one."""
    d = Dispatcher(limits, check_results=check_results)
    for method, handler in {
        "server.hello": Session.hello,
        "volume.list": Session.volume_list,
        "volume.open": Session.volume_open,
        "volume.upload": Session.volume_upload,
        "volume.commit": Session.volume_commit,
        "volume.info": Session.volume_info,
        "volume.close": Session.volume_close,
        "tf.presets": Session.tf_presets,
        "scene.create": Session.scene_create,
        "scene.update": Session.scene_update,
        "scene.get": Session.scene_get,
        "scene.delete": Session.scene_delete,
        "render": Session.render,
        "frames.subscribe": Session.frames_subscribe,
        "frames.ack": Session.frames_ack,
        "frames.unsubscribe": Session.frames_unsubscribe,
    }.items():
        d.register(method, handler)
    return d


__all__ = ["RenderBackend", "SceneState", "Services", "Session", "build_dispatcher", "check_scene", "render_error"]
