"""One connection's state and the message pump that feeds it to the handlers — no sockets here.

A :class:`Session` holds the connection's volumes, scenes, subscriptions and uploads.
It receives text and binary messages (:meth:`Session.handle_text`,
:meth:`Session.handle_binary`) and sends through an ``emit`` callback that only
enqueues; the gateway pumps that queue into the websocket. The RPC handlers live in
:mod:`volserve.net.handlers`, one module per noun, and act on a Session. Tests drive a
Session directly, without a socket (:meth:`Session.request`).

What it shares with other sessions lives in :class:`Services`: the limits, the data
and state directories, the render backend, the frame scheduler, the notification
:class:`~.bus.Bus` and the :class:`VolumeCache` (a file opened by two people is read once).

Each scene is one :class:`volserve.render.scene.Scene` (the model the engine uses too);
its versions move only inside the Scene. Every render request carries the full scene and
its versions, so a restarted worker loses nothing.
"""

from __future__ import annotations

import asyncio
import copy
import itertools
import logging
import math
import secrets
import uuid
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Awaitable, Callable, Protocol

from jsonschema.exceptions import best_match

from ..render.scene import Scene
from ..render.workload import samples_bound
from ..render.worker import EngineFailure, EngineValueError, RequestTimeout, WorkerCrashed, WorkerUnavailable
from . import schemas
from .bus import Bus
from .errors import InternalError, InvalidParams, LimitExceeded, RenderFailed, RpcError, UnknownId, from_wire
from .framing import pack_binary, unpack_binary
from .limits import Limits
from .protocol import (MAX_JSON_DEPTH, Dispatcher, MethodSpec, Request, dumps, error_message, json_depth,
                       notification_message, pointer)
from .scheduler import FrameScheduler, FrameStream, StillLane
from .thumbnails import ThumbnailCache
from .volumes import LoadedVolume, Upload, VolumeCache

log = logging.getLogger("volserve.net.session")

_session_ids = itertools.count(1)


class RenderBackend(Protocol):
    """What sessions need from the render worker (:class:`~volserve.render.worker.RenderWorker`)."""

    info: dict

    async def render(self, request: dict) -> tuple[dict, bytes]: ...
    async def drop_scene(self, scene_id: str) -> None: ...
    async def drop_volume(self, key: str) -> None: ...


#: Threads of Services.files: listings and upload chunks of a few connections at once.
FILE_THREADS = 4


def new_id(prefix: str) -> str:
    """Unguessable ids: one connection cannot address another's objects by counting."""
    return f"{prefix}-{secrets.token_hex(6)}"


@dataclass
class OpenVolume:
    id: str
    key: str
    spec: dict
    loaded: LoadedVolume


@dataclass
class HeldScene:
    """A scene as one connection holds it: the scene model and the connection's interaction state."""

    id: str
    volume_id: str
    scene: Scene
    interacting: bool = False
    last_camera_change: float = -math.inf

    def versions_json(self) -> dict:
        """``{camera, tf, lights, render, light: {id: version}}`` as the wire and the engine carry them."""
        return self.scene.versions_json()

    @property
    def version(self) -> int:
        """The scene's version: the newest of its parts' and lights' versions (one counter)."""
        return self.scene.version

    def to_json(self) -> dict[str, Any]:
        return {"volume": self.volume_id, **self.scene.to_json()}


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
    #: server-wide notifications (topics that outlive a connection)
    bus: Bus = field(default_factory=Bus)
    #: the job service (volserve.jobs.service.JobService); None: net/handlers/jobs.py opens a queue-only
    #: one in state_dir on first use (protocol tests, servers without job workers)
    jobs: Any = None
    #: preset thumbnails rendered per (volume, preset, size, format), shared by every connection
    thumbnails: ThumbnailCache = field(default_factory=ThumbnailCache)
    dispatcher: Dispatcher | None = None
    _background: set[asyncio.Task] = field(default_factory=set)
    #: the open connections (server-wide upload quota)
    sessions: set = field(default_factory=set)
    #: threads for data-dir listings and upload files, apart from static files (the gateway's own
    #: pool) and from asyncio's default executor: a stalled disk fills this one only (issue 12, hole 7)
    files: ThreadPoolExecutor = field(default_factory=lambda: ThreadPoolExecutor(FILE_THREADS,
                                                                                 thread_name_prefix="volserve-files"))

    def __post_init__(self) -> None:
        self.data_dir = Path(self.data_dir).resolve()
        self.state_dir = Path(self.state_dir).resolve()
        if self.dispatcher is None:
            # Imported here: the handler modules import this one.
            from .handlers import METHODS
            self.dispatcher = Dispatcher(METHODS, self.limits, check_results=self.check_results)

    @property
    def uploads_dir(self) -> Path:
        return self.state_dir / "uploads"

    async def in_files(self, fn: Callable[..., Any], *args: Any, timeout: float | None = None,
                       what: str = "file access") -> Any:
        """Run blocking file I/O in the ``files`` pool; past ``timeout`` the call answers -32002
        (``load_timeout_s``) and its thread is left to finish (the pool is bounded)."""
        fut = asyncio.get_running_loop().run_in_executor(self.files, fn, *args)
        if timeout is None:
            return await fut
        try:
            return await asyncio.wait_for(asyncio.shield(fut), timeout)
        except asyncio.TimeoutError:
            fut.add_done_callback(lambda f: f.cancelled() or f.exception())
            raise LimitExceeded("load_timeout_s", timeout, self.limits.load_timeout_s, message=(
                f"{what} took longer than load_timeout_s={self.limits.load_timeout_s} s (a stalled disk or network "
                "mount?)")) from None

    def upload_bytes_total(self) -> int:
        """Bytes all connections keep in uploads (in progress and committed)."""
        from .uploads import upload_bytes
        return sum(upload_bytes(s) for s in self.sessions)

    def background(self, coro: Awaitable[Any]) -> None:
        """Run housekeeping (worker drops) without making a client wait for it."""
        task = asyncio.ensure_future(coro)
        self._background.add(task)
        task.add_done_callback(self._background.discard)


def render_error(exc: BaseException, scene_id: str | None = None) -> RpcError:
    """Map a worker/engine failure to the wire error a client can act on."""
    if isinstance(exc, RpcError):
        return exc
    data = {"scene": scene_id} if scene_id else {}
    if isinstance(exc, EngineValueError):
        # Content the engine refused at render time; path points into the scene (as scene.get returns it).
        return RenderFailed(f"render refused the scene: {exc}", path=exc.path or None, reason=exc.kind, data=data)
    if isinstance(exc, RequestTimeout):
        return RenderFailed(f"the frame ran past the render worker's request timeout and the worker was restarted "
                            f"({exc}); try a smaller image or a coarser step", reason="timeout", data=data)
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
    """One connection: its objects, its lanes in the scheduler, and the pump into the handlers.

    Args:
        services: shared server state.
        emit: enqueue one outgoing websocket message (str: text, bytes: binary). Must not block.
        wait_writable: returns once the connection's outbox has room (the gateway's
            ``Outbox.wait_writable``); bus notifications wait for it, so a slow reader's
            notifications collapse to the latest per topic in its mailbox, not in its outbox.
        writable: whether the outbox is below its bound now; while it is not, the connection's
            stills wait (net/scheduler.py StillLane): a client that does not read gets no worker time.
    """

    def __init__(self, services: Services, emit: Callable[[str | bytes], None], peer: str = "",
                 wait_writable: Callable[[], Awaitable[None]] | None = None,
                 writable: Callable[[], bool] | None = None) -> None:
        self.services = services
        self.limits = services.limits
        self.emit = emit
        self.peer = peer
        self.id = f"c{next(_session_ids)}"
        self.volumes: dict[str, OpenVolume] = {}
        self.scenes: dict[str, HeldScene] = {}
        self.subscriptions: dict[str, tuple[FrameStream, str]] = {}
        self.uploads: dict[str, Upload] = {}
        services.sessions.add(self)
        self.stills = StillLane(self.id, services.scheduler, writable=writable, wait_writable=wait_writable)
        services.scheduler.add_lane(self.stills)
        self._tasks: set[asyncio.Task] = set()
        self.render_seq = itertools.count(1)
        self.closed = False
        self.subscriber = services.bus.subscriber()
        self._wait_writable = wait_writable
        self._notifier = asyncio.get_running_loop().create_task(self._deliver_notifications(),
                                                                name=f"notifications-{self.id}")

    @property
    def dispatcher(self) -> Dispatcher:
        assert self.services.dispatcher is not None
        return self.services.dispatcher

    # -- message pumping -----------------------------------------------------------
    async def handle_text(self, text: str) -> None:
        """Handle one text message; replies go out through ``emit`` (concurrent methods finish later)."""
        parsed = self.dispatcher.parse(text)
        if isinstance(parsed, dict):
            if parsed:
                self._send_json(parsed)
            return
        spec: MethodSpec | None = self.dispatcher.table.get(parsed.method)
        if spec is not None and spec.concurrent:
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
        reply = await self.dispatcher.call(req, self)
        if reply is None or self.closed:
            return
        try:
            text = dumps(reply)
        except ValueError:  # a result the wire cannot carry (NaN): a bug, answered, never silence
            error_id = uuid.uuid4().hex[:12]
            log.error("internal error %s: %s returned a non-finite number", error_id, req.method)
            text = dumps(error_message(req.id, InternalError(error_id)))
        self.emit(text)

    async def request(self, method: str, params: dict | None = None, request_id: str | int = "direct") -> Any:
        """Call one method as if it arrived as a message, and return its result.

        For tests and in-process callers: the params go through the same validation and
        the handler through the same dispatcher (results are checked when
        ``check_results``), but the result comes back here instead of through ``emit``.

        Raises:
            RpcError: the error the client would have received.
        """
        msg = {"jsonrpc": "2.0", "id": request_id, "method": method, "params": {} if params is None else params}
        parsed = self.dispatcher.parse(dumps(msg))
        reply = parsed if isinstance(parsed, dict) else await self.dispatcher.call(parsed, self)
        assert reply is not None
        if "error" in reply:
            raise from_wire(reply["error"])
        return reply["result"]

    async def handle_binary(self, data: bytes) -> None:
        """A binary message: an upload chunk. Problems are answered as errors with id null."""
        from .handlers.volumes import upload_chunk  # the handler modules import this one
        try:
            try:
                header, payload = unpack_binary(data)
            except RpcError as e:
                if e.data.get("reason") != "depth":
                    raise
                # Too deep for the parser (~1000 levels): answered as the shallower depth error below.
                raise InvalidParams(f"binary upload header nests deeper than {MAX_JSON_DEPTH} levels",
                                    path="", reason="depth") from None
            if json_depth(header) > MAX_JSON_DEPTH:  # before the validator recurses into it (issue 12)
                raise InvalidParams(f"binary upload header nests deeper than {MAX_JSON_DEPTH} levels",
                                    path="", reason="depth")
            first = best_match(schemas.validator("binary.json#/$defs/upload").iter_errors(header))
            if first is not None:
                # The path points into the binary header (there is no params object).
                raise InvalidParams(f"binary upload header: {first.message}", path=pointer(first, ""))
            await upload_chunk(self, header, payload)
        except RpcError as e:
            self._send_json(error_message(None, e))
        except Exception:  # e.g. the disk filled up: report it, keep the connection
            error_id = uuid.uuid4().hex[:12]
            log.error("internal error %s handling a binary message", error_id, exc_info=True)
            self._send_json(error_message(None, InternalError(error_id)))

    def _send_json(self, msg: dict) -> None:
        self.emit(dumps(msg))

    def notify(self, method: str, params: dict) -> None:
        """Send a server -> client notification."""
        if not self.closed:
            self._send_json(notification_message(method, params))

    async def _deliver_notifications(self) -> None:
        """Move bus notifications into the outbox while it has room (latest per topic wins meanwhile)."""
        while await self.subscriber.wait():
            if self._wait_writable is not None:
                await self._wait_writable()
            note = self.subscriber.take()   # taken only now: anything newer that came meanwhile wins
            if note is not None:
                self.notify(note.method, note.params)

    def send_frame(self, header: dict, payload: bytes) -> None:
        if not self.closed:
            self.emit(pack_binary(header, payload))

    async def close(self) -> None:
        """The connection ended: cancel work, free volumes, forget scenes in the worker."""
        if self.closed:
            return
        self.closed = True
        self.services.sessions.discard(self)
        self.subscriber.close()
        self._notifier.cancel()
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
            self.release_volume(vid)
        for up in self.uploads.values():
            self.remove_file(up.path)
        self.uploads.clear()

    # -- lookups -------------------------------------------------------------------
    def scene(self, sid: str, path: str) -> HeldScene:
        scene = self.scenes.get(sid)
        if scene is None:
            raise UnknownId("scene", sid, path=path)
        return scene

    def volume(self, vid: str, path: str) -> OpenVolume:
        vol = self.volumes.get(vid)
        if vol is None:
            raise UnknownId("volume", vid, path=path)
        return vol

    def stream(self, sub: str, path: str = "/params/subscription") -> FrameStream:
        entry = self.subscriptions.get(sub)
        if entry is None:
            raise UnknownId("subscription", sub, path=path)
        return entry[0]

    # -- object lifecycles shared by several handlers --------------------------------
    def check_volume_count(self) -> None:
        self.limits.check_count("max_volumes_per_connection", len(self.volumes) + len(self.uploads), path="/params")

    def free_key(self, key: str) -> None:
        """Drop this connection's reference to a loaded volume; the last one frees it in the worker."""
        if self.services.volumes.release(key):
            self.services.background(self.services.backend.drop_volume(key))

    def release_volume(self, vid: str) -> None:
        vol = self.volumes.pop(vid)
        self.free_key(vol.key)

    def remove_file(self, path: Path) -> None:
        """Delete an upload's file, or its folder of files (net/uploads.py), in the background."""
        from .uploads import remove_tree
        self.services.background(self.services.in_files(remove_tree, path))

    def delete_scene(self, sid: str) -> None:
        """Forget a scene: its subscriptions end and the worker drops its state."""
        for sub in [k for k, (_, s) in self.subscriptions.items() if s == sid]:
            self.subscriptions.pop(sub)[0].close()
        del self.scenes[sid]
        self.services.background(self.services.backend.drop_scene(sid))

    def frame_samples(self, scene_id: str, width: int, height: int, step: float | None = None) -> int:
        """The samples bound of a full-quality frame of a scene (render/workload.py)."""
        held = self.scenes[scene_id]
        info = self.volumes[held.volume_id].loaded.info
        return samples_bound(width, height, info["dims"], info["spacing"],
                             held.scene.render.step if step is None else step)

    def check_samples(self, scene_id: str, width: int, height: int, path: str, step: float | None = None) -> None:
        """Refuse a frame above ``limits.max_samples_per_frame`` (-32002 at ``path``; issue 12, hole 4)."""
        per_ray = self.frame_samples(scene_id, 1, 1, step)
        if per_ray > self.limits.max_samples_per_ray:
            st = self.scenes[scene_id].scene.render.step if step is None else step
            raise LimitExceeded("max_samples_per_ray", per_ray, self.limits.max_samples_per_ray,
                                path="/params/render/step" if path.endswith("/step") else path, message=(
                                    f"render.step {st:g} takes {per_ray} samples along a ray through this volume, "
                                    f"more than max_samples_per_ray={self.limits.max_samples_per_ray}: use a "
                                    "coarser step"))
        n = self.frame_samples(scene_id, width, height, step)
        limit = self.limits.max_samples_per_frame
        if n > limit:
            st = self.scenes[scene_id].scene.render.step if step is None else step
            raise LimitExceeded("max_samples_per_frame", n, limit, path=path, message=(
                f"a {width}x{height} frame at render.step {st:g} takes up to {n} samples, more than "
                f"max_samples_per_frame={limit}: use a coarser step or a smaller image"))

    def engine_request(self, scene_id: str, width: int, height: int, fmt: str, quality: int,
                       interactive: bool) -> dict:
        """The full request the worker needs: nothing refers to state it might have lost."""
        held = self.scenes.get(scene_id)
        if held is None:
            raise UnknownId("scene", scene_id, message=f"scene {scene_id!r} was deleted")
        vol = self.volumes[held.volume_id]
        return {"scene_id": held.id, "volume": {"key": vol.key, "spec": copy.deepcopy(vol.spec)},
                "scene": held.scene.to_json(), "versions": held.versions_json(),
                "width": width, "height": height, "format": fmt, "quality": quality,
                "interactive": interactive}


__all__ = ["HeldScene", "OpenVolume", "RenderBackend", "Services", "Session", "new_id", "render_error"]
