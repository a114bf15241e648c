"""Asyncio client of the volserve protocol: one method per RPC, typed results, frame streams.

Depends on :mod:`volserve_proto` only (never on the server package): the error classes
(a server error is raised as the same class, e.g. :class:`~volserve_proto.errors.UnknownId`),
strict JSON and the message builders, the binary framing, and — where jsonschema and the
schema files are present — params validation before sending. Enumerations and defaults
(renderers, compositing forms, colormaps, presets, the default render options) come from
:meth:`AsyncClient.hello`, never from copies in this package. Usage::

    async with AsyncClient.connect("ws://localhost:8765/ws", token=None) as c:
        vol = await c.open_volume(synthetic={"kind": "sphere", "size": 64})
        scene = await c.create_scene(vol, render={"compositing": "mip"})
        frame = await c.render(scene, 256, 256)            # scene.render; raw float32 by default
        img = frame.array()                                  # (256, 256, 4)
        async with await c.subscribe(scene, 512, 512, "jpeg") as frames:
            async for f in frames:                           # acked automatically
                ...
"""

from __future__ import annotations

import asyncio
import itertools
import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
from websockets.asyncio.client import ClientConnection, connect as ws_connect
from websockets.exceptions import ConnectionClosed, InvalidStatus

from volserve_proto import validation
from volserve_proto.errors import RpcError, from_wire
from volserve_proto.framing import pack_binary, unpack_binary
from volserve_proto.jsonrpc import dumps, request_message
from volserve_proto.jsonrpc import loads as strict_loads

from .frames import Frame

log = logging.getLogger("volserve_client")

_CLOSED = object()
DTYPES = {np.dtype("u1"): "u1", np.dtype("u2"): "u2", np.dtype("i2"): "i2", np.dtype("f4"): "f4"}


class ConnectError(ConnectionError):
    """The websocket handshake was refused; ``status`` is the HTTP status (401: token)."""

    def __init__(self, message: str, status: int | None = None) -> None:
        super().__init__(message)
        self.status = status


# -- typed results ---------------------------------------------------------------------

@dataclass(frozen=True)
class Renderer:
    """An entry of the server's renderer table (``server.hello`` ``capabilities.renderers``)."""

    name: str
    description: str = ""
    compositing: tuple[str, ...] = ()


@dataclass(frozen=True)
class Hello:
    """``server.hello``: the protocol version and the capabilities, the clients' only source of
    enumerations and defaults (proto/README.md, server.hello)."""

    protocol: str
    server: str
    capabilities: dict[str, Any]

    @property
    def limits(self) -> dict[str, int]:
        return self.capabilities["limits"]

    @property
    def renderers(self) -> list[Renderer]:
        """The renderer table. A server that lists bare names gets each renderer all compositing forms."""
        out = []
        for r in self.capabilities.get("renderers", []):
            if isinstance(r, str):
                out.append(Renderer(r, "", tuple(self.compositing)))
            else:
                out.append(Renderer(str(r["name"]), str(r.get("description", "")),
                                    tuple(r.get("compositing", self.compositing))))
        return out

    def renderer(self, name: str) -> Renderer:
        for r in self.renderers:
            if r.name == name:
                return r
        raise KeyError(f"the server has no renderer {name!r}; it offers {[r.name for r in self.renderers]}")

    @property
    def compositing(self) -> list[str]:
        return list(self.capabilities.get("compositing", []))

    @property
    def colormaps(self) -> list[str]:
        return list(self.capabilities.get("colormaps", []))

    @property
    def presets(self) -> list[str]:
        return list(self.capabilities.get("presets", []))

    @property
    def synthetic(self) -> list[str]:
        return list(self.capabilities.get("synthetic", []))

    @property
    def formats(self) -> list[str]:
        return list(self.capabilities.get("formats", []))

    @property
    def light_types(self) -> list[str]:
        return list(self.capabilities.get("light_types", []))

    @property
    def light_spaces(self) -> list[str]:
        return list(self.capabilities.get("light_spaces", []))

    @property
    def defaults(self) -> dict[str, Any]:
        """``{render, light, lights, tf}``: what the server fills in for parts a scene leaves out
        (empty when the server predates ``defaults``)."""
        return dict(self.capabilities.get("defaults", {}))

    @property
    def gl_renderer(self) -> str:
        return str(self.capabilities.get("gl", {}).get("renderer", ""))


@dataclass(frozen=True)
class Histogram:
    bins: list[int]
    range: tuple[float, float]
    log: list[float]


@dataclass(frozen=True)
class VolumeInfo:
    name: str
    dims: tuple[int, int, int]
    dtype: str
    spacing: tuple[float, float, float]
    value_range: tuple[float, float]
    bytes: int
    histogram: Histogram
    nonfinite_replaced: int = 0

    @classmethod
    def from_json(cls, d: dict) -> "VolumeInfo":
        h = d["histogram"]
        return cls(d["name"], tuple(d["dims"]), d["dtype"], tuple(d["spacing"]),  # type: ignore[arg-type]
                   tuple(d["value_range"]), int(d["bytes"]),  # type: ignore[arg-type]
                   Histogram(list(h["bins"]), tuple(h["range"]), list(h["log"])),  # type: ignore[arg-type]
                   int(d.get("nonfinite_replaced", 0)))


@dataclass(frozen=True)
class Volume:
    """An opened volume: pass it (or its ``id``) to :meth:`AsyncClient.create_scene`."""

    id: str
    info: VolumeInfo


@dataclass(frozen=True)
class Datasets:
    datasets: list[dict[str, Any]]
    synthetic: list[dict[str, Any]]


@dataclass(frozen=True)
class Preset:
    name: str
    description: str
    tf: dict[str, Any]
    render: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class TfSample:
    """``tf.sample``: the TF evaluated at ``n`` data values across ``domain`` (for drawing its curve).

    ``opacity`` is per reference step (one voxel), as the renderer uses it. ``gradient_*`` is the
    TF's gradient-opacity curve (factor on tau by |grad v|, data units per world length; factor 1
    without one), ``gradient_enabled`` whether renderers apply it.
    """

    domain: tuple[float, float]
    values: np.ndarray        # (n,) data values
    color: np.ndarray         # (n, 3) linear RGB in [0, 1]
    opacity: np.ndarray       # (n,)
    gradient_domain: tuple[float, float] | None = None
    gradient_values: np.ndarray | None = None   # (m,) gradient magnitudes
    gradient_factor: np.ndarray | None = None   # (m,) in [0, 1]
    gradient_enabled: bool = False

    @property
    def n(self) -> int:
        return len(self.values)

    @classmethod
    def from_json(cls, d: dict) -> "TfSample":
        g = d.get("gradient_opacity") or {}
        return cls((float(d["domain"][0]), float(d["domain"][1])), np.asarray(d["values"], dtype=np.float64),
                   np.asarray(d["color"], dtype=np.float32).reshape(-1, 3),
                   np.asarray(d["opacity"], dtype=np.float32),
                   (float(g["domain"][0]), float(g["domain"][1])) if g else None,
                   np.asarray(g["values"], dtype=np.float64) if g else None,
                   np.asarray(g["factor"], dtype=np.float32) if g else None, bool(g.get("enabled", False)))


@dataclass(frozen=True)
class Scene:
    """A scene as the server holds it (``scene`` is the JSON of scene.get)."""

    id: str
    scene: dict[str, Any]
    version: int | None = None
    versions: dict[str, int] = field(default_factory=dict)

    @classmethod
    def from_json(cls, d: dict) -> "Scene":
        return cls(d["id"], d["scene"], d.get("version"), dict(d.get("versions", {})))


@dataclass(frozen=True)
class SceneVersion:
    """Result of scene.update: frames showing this state carry ``version``; ``scene`` holds the
    changed parts as the server normalised them (defaults filled in, presets expanded)."""

    id: str
    version: int
    changed: list[str] = field(default_factory=list)
    versions: dict[str, Any] = field(default_factory=dict)
    scene: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_json(cls, d: dict) -> "SceneVersion":
        return cls(d["id"], int(d["version"]), list(d.get("changed", [])), dict(d.get("versions", {})),
                   dict(d.get("scene", {})))


@dataclass(frozen=True)
class JobProgress:
    """How far a job is: ``fraction`` and ``best_score`` never fall (also not across a server restart)."""

    fraction: float = 0.0
    evaluations: int = 0
    best_score: float | None = None
    eta_s: float | None = None
    budget_exhausted: bool = False
    phase: str | None = None

    @classmethod
    def from_json(cls, d: dict | None) -> "JobProgress":
        d = d or {}
        return cls(float(d.get("fraction", 0.0)), int(d.get("evaluations", 0)), d.get("best_score"),
                   d.get("eta_s"), bool(d.get("budget_exhausted", False)), d.get("phase"))


@dataclass(frozen=True)
class Job:
    """A TF-search job as ``jobs.get`` returns it (ids are server-wide and durable)."""

    id: str
    state: str
    params: dict[str, Any]
    progress: JobProgress
    priority: int = 0
    created: float | None = None
    started: float | None = None
    finished: float | None = None
    attempts: int = 0
    error: str | None = None

    @property
    def done(self) -> bool:
        return self.state in ("finished", "failed", "cancelled")

    @classmethod
    def from_json(cls, d: dict) -> "Job":
        return cls(d["id"], d["state"], dict(d.get("params", {})), JobProgress.from_json(d.get("progress")),
                   int(d.get("priority", 0)), d.get("created"), d.get("started"), d.get("finished"),
                   int(d.get("attempts", 0)), d.get("error"))


@dataclass(frozen=True)
class JobResult:
    """One ranked result: ``tf`` is what :meth:`AsyncClient.update_scene` accepts as ``tf``."""

    rank: int
    score: float
    params: dict[str, float]
    group: int | None
    tf: dict[str, Any]
    domain: tuple[float, float]
    opacity: np.ndarray          # (256,) opacity per reference step over ``domain``
    similarity: float | None = None

    @classmethod
    def from_json(cls, d: dict) -> "JobResult":
        o = d["opacity"]
        return cls(int(d["rank"]), float(d["score"]), dict(d["params"]), d.get("group"), dict(d["tf"]),
                   (float(o["domain"][0]), float(o["domain"][1])), np.asarray(o["values"], dtype=np.float32),
                   d.get("similarity"))


@dataclass(frozen=True)
class JobEvent:
    """A ``job.progress`` or ``job.finished`` notification."""

    method: str
    id: str
    state: str
    progress: JobProgress
    error: str | None = None

    @property
    def finished(self) -> bool:
        return self.method == "job.finished"


#: Params fields that hold object ids (mapped to the current connection's after a reconnection).
_ID_FIELDS = frozenset({"id", "volume", "scene", "subscription"})


def _id(obj: Any) -> str:
    return obj if isinstance(obj, str) else obj.id


# -- the client ------------------------------------------------------------------------

class _Connect:
    """``AsyncClient.connect(...)``: awaitable, or an async context manager that closes on exit."""

    def __init__(self, url: str, token: str | None, kwargs: dict) -> None:
        self._args = (url, token, kwargs)
        self._client: AsyncClient | None = None

    def __await__(self):
        return AsyncClient._open(*self._args).__await__()

    async def __aenter__(self) -> "AsyncClient":
        self._client = await AsyncClient._open(*self._args)
        return self._client

    async def __aexit__(self, *exc: Any) -> None:
        if self._client is not None:
            await self._client.close()


class AsyncClient:
    """A connection to one volserve server (create with :meth:`connect`).

    Args (of :meth:`connect`):
        url: ``ws://host:port/ws``.
        token: sent as ``Authorization: Bearer``.
        validate: check params against the protocol schemas before sending, so a typo
            fails at once with the same :class:`InvalidParams` the server would send.
            ``None`` (default): wherever :func:`volserve_proto.validation.available` (jsonschema
            and the schema files present); the thin install leaves the check to the server.
        timeout: seconds to wait for each reply (renders of big stills can be slow).
    """

    def __init__(self, ws: ClientConnection, validate: bool | None = None, timeout: float = 120.0) -> None:
        self._ws = ws
        if validate is None:
            validate = validation.available()
        elif validate and not validation.available():
            raise RuntimeError("validate=True needs jsonschema and the protocol's schema files "
                               "(a source checkout, or VOLSERVE_PROTO_DIR); use validate=None or False")
        self.validate = validate
        self.timeout = timeout
        #: method -> params schema reference, from ``server.hello`` (the server's table: the
        #: client keeps no copy of it); fetched on the first validated call.
        self._params_schemas: dict[str, str] | None = None
        self._ids = itertools.count(1)
        self._pending: dict[Any, asyncio.Future] = {}
        self._request_frames: dict[Any, Frame] = {}
        self._streams: dict[str, asyncio.Queue] = {}
        # Frames still in flight when a stream is unsubscribed must not re-create its queue.
        self._closed_streams: set[str] = set()
        #: replies that match no pending request (errors with id null: garbage, bad chunks)
        self.orphans: asyncio.Queue[dict] = asyncio.Queue()
        #: server notifications other than frames.error (and job.* of jobs a JobWatch follows)
        self.notifications: asyncio.Queue[dict] = asyncio.Queue()
        self._job_watches: dict[str, list[asyncio.Queue]] = {}
        self.closed_reason: str | None = None
        # Reconnection (connect(reconnect=True)): what to restore, and ids as the caller knows them
        # (the first connection's) -> ids on the current connection, and back.
        self._redial: tuple | None = None
        self._reconnecting: asyncio.Task | None = None
        self._connected = asyncio.Event()
        self._connected.set()
        self._now: dict[str, str] = {}
        self._orig: dict[str, str] = {}
        self._held: dict[str, dict] = {"volumes": {}, "scenes": {}, "subscriptions": {}}
        #: times the connection was restored
        self.reconnects = 0
        self._reader = asyncio.ensure_future(self._read())

    @classmethod
    def connect(cls, url: str, token: str | None = None, *, validate: bool | None = None, timeout: float = 120.0,
                open_timeout: float = 10.0, reconnect: bool = False) -> _Connect:
        """``reconnect``: when the connection drops, connect again (backoff, honouring a 503's
        Retry-After) and restore what this client opened: volumes by path or synthetic spec,
        scenes as the server last described them, frame streams (the page does the same). Ids
        the caller holds keep working; calls made meanwhile wait for the new connection, calls in
        flight when it dropped raise ConnectionError. Uploaded volumes are not restored."""
        return _Connect(url, token, {"validate": validate, "timeout": timeout, "open_timeout": open_timeout,
                                     "reconnect": reconnect})

    @classmethod
    async def _dial(cls, url: str, token: str | None, open_timeout: float) -> ClientConnection:
        headers = {"Authorization": f"Bearer {token}"} if token else None
        try:
            return await ws_connect(url, additional_headers=headers, max_size=None, compression=None,
                                    open_timeout=open_timeout)
        except InvalidStatus as e:
            status = e.response.status_code
            err = ConnectError(f"{url}: server refused the connection with HTTP {status}"
                               + (" (missing or wrong token)" if status == 401 else ""), status)
            try:
                err.retry_after = float(e.response.headers.get("Retry-After", ""))
            except ValueError:
                pass
            raise err from None

    @classmethod
    async def _open(cls, url: str, token: str | None, kwargs: dict) -> "AsyncClient":
        ws = await cls._dial(url, token, kwargs["open_timeout"])
        client = cls(ws, validate=kwargs["validate"], timeout=kwargs["timeout"])
        if kwargs.get("reconnect"):
            client._redial = (url, token, kwargs["open_timeout"])
        return client

    async def close(self) -> None:
        self._redial = None   # closing on purpose: no reconnection
        if self._reconnecting is not None:
            self._reconnecting.cancel()
        await self._ws.close()
        try:
            await self._reader
        except asyncio.CancelledError:
            pass

    async def __aenter__(self) -> "AsyncClient":
        return self

    async def __aexit__(self, *exc: Any) -> None:
        await self.close()

    # -- reading -------------------------------------------------------------------
    async def _read(self) -> None:
        try:
            async for message in self._ws:
                try:
                    if isinstance(message, str):
                        self._on_text(message)
                    else:
                        self._on_binary(message)
                except Exception:  # a malformed server message must not kill the reader
                    log.exception("could not handle a server message")
        except ConnectionClosed as e:
            self.closed_reason = str(e)
        finally:
            if self.closed_reason is None:
                self.closed_reason = f"connection closed (code {self._ws.close_code})"
            err = ConnectionError(f"connection to the server closed: {self.closed_reason}")
            for fut in self._pending.values():
                if not fut.done():
                    fut.set_exception(err)
            self._pending.clear()
            if self._redial is not None:
                self._connected.clear()
                self._reconnecting = asyncio.ensure_future(self._reconnect())
            else:
                for q in self._streams.values():
                    q.put_nowait(_CLOSED)

    async def _reconnect(self, first_s: float = 0.5, max_s: float = 10.0) -> None:
        """Dial again until it works, then restore volumes, scenes and streams (see :meth:`connect`)."""
        assert self._redial is not None
        url, token, open_timeout = self._redial
        delay = first_s
        while self._redial is not None:
            try:
                ws = await self._dial(url, token, open_timeout)
            except (OSError, ConnectError, asyncio.TimeoutError) as e:
                wait = max(delay, float(getattr(e, "retry_after", 0.0) or 0.0))
                log.info("reconnecting to %s in %.1f s: %s", url, wait, e)
                await asyncio.sleep(wait)
                delay = min(max_s, delay * 2)
                continue
            self._ws = ws
            self.closed_reason = None
            self._reader = asyncio.ensure_future(self._read())
            try:
                await self._restore()
            except (ConnectionError, RpcError) as e:
                log.warning("restoring after a reconnection failed: %s", e)
                await ws.close()
                continue
            self.reconnects += 1
            self._connected.set()
            log.info("reconnected to %s (%d time(s))", url, self.reconnects)
            return

    async def _restore(self) -> None:
        held = self._held
        for orig, spec in list(held["volumes"].items()):
            if spec is None:
                continue   # an upload: its bytes are not kept here
            r = await self._call_now("volume.open", spec)
            self._alias(orig, r["id"])
        for orig, rec in list(held["scenes"].items()):
            volume = self._now.get(rec["volume"], rec["volume"])
            if held["volumes"].get(rec["volume"]) is None:
                continue
            parts = {k: v for k, v in rec["scene"].items() if k != "volume"}
            r = await self._call_now("scene.create", {"volume": volume, **parts})
            self._alias(orig, r["id"])
        for orig, params in list(held["subscriptions"].items()):
            if params["scene"] not in self._now and params["scene"] not in held["scenes"]:
                continue
            r = await self._call_now("frames.subscribe", {**params, "scene": self._now.get(params["scene"],
                                                                                            params["scene"])})
            self._alias(orig, r["subscription"])

    def _alias(self, orig: str, now: str) -> None:
        old = self._now.get(orig)
        if old is not None:
            self._orig.pop(old, None)
        self._now[orig] = now
        self._orig[now] = orig

    async def _call_now(self, method: str, params: dict) -> Any:
        """A call on the current connection, before it counts as restored (no waiting, no bookkeeping)."""
        rid = next(self._ids)
        fut: asyncio.Future = asyncio.get_running_loop().create_future()
        self._pending[rid] = fut
        try:
            await self._ws.send(dumps(request_message(rid, method, params)))
            reply = await asyncio.wait_for(fut, self.timeout)
        except ConnectionClosed as e:
            raise ConnectionError(f"connection to the server closed: {e}") from None
        finally:
            self._pending.pop(rid, None)
        if "error" in reply:
            raise from_wire(reply["error"])
        return reply["result"]

    def _to_now(self, params: dict) -> dict:
        if not self._now:
            return params
        return {k: (self._now.get(v, v) if k in _ID_FIELDS and isinstance(v, str) else v) for k, v in params.items()}

    def _keep(self, method: str, params: dict, result: Any) -> None:
        """What a reconnection restores, kept under the ids the caller knows."""
        if self._redial is None or not isinstance(result, dict):
            return
        held, orig = self._held, (lambda i: self._orig.get(i, i))
        if method == "volume.open":
            held["volumes"][orig(result["id"])] = {k: params[k] for k in ("path", "synthetic") if k in params}
        elif method == "volume.commit":
            held["volumes"][orig(result["id"])] = None
        elif method == "volume.close":
            held["volumes"].pop(orig(params["id"]), None)
        elif method in ("scene.create", "scene.get"):
            sid = orig(result["id"])
            held["scenes"][sid] = {"volume": orig(result["scene"].get("volume", params.get("volume", ""))),
                                   "scene": dict(result["scene"])}
        elif method == "scene.update":
            rec = held["scenes"].get(orig(result["id"]))
            if rec is not None:
                rec["scene"].update(result.get("scene", {}))
        elif method == "scene.delete":
            held["scenes"].pop(orig(params["id"]), None)
        elif method == "frames.subscribe":
            held["subscriptions"][orig(result["subscription"])] = {**params, "scene": orig(params["scene"])}
        elif method == "frames.unsubscribe":
            held["subscriptions"].pop(orig(params["subscription"]), None)

    def _stream_queue(self, sub: str) -> asyncio.Queue:
        q = self._streams.get(sub)
        if q is None:
            q = self._streams[sub] = asyncio.Queue()
        return q

    def _on_text(self, text: str) -> None:
        msg = json.loads(text)
        if isinstance(msg, dict) and "method" in msg and "id" not in msg:
            if msg["method"] == "frames.error":
                p = msg.get("params", {})
                sub = p.get("subscription", "")
                self._stream_queue(self._orig.get(sub, sub)).put_nowait(from_wire(p.get("error", {})))
            elif msg["method"].startswith("job.") and self._job_watches.get(msg.get("params", {}).get("id")):
                for q in self._job_watches[msg["params"]["id"]]:
                    q.put_nowait(msg)
            else:
                self.notifications.put_nowait(msg)
            return
        rid = msg.get("id") if isinstance(msg, dict) else None
        fut = self._pending.pop(rid, None) if rid is not None else None
        if fut is not None and not fut.done():
            fut.set_result(msg)
        else:
            if isinstance(msg, dict) and "error" in msg:
                log.warning("server error without a request: %s", msg["error"].get("message"))
            self.orphans.put_nowait(msg)

    def _on_binary(self, data: bytes) -> None:
        header, payload = unpack_binary(data)
        if header.get("type") == "thumbnail" and header.get("request") is not None:
            self._request_frames[header["request"]] = Frame(header, payload)   # PNG: Frame.array() decodes it
            return
        if header.get("type") != "frame":
            log.warning("ignoring binary message of type %r", header.get("type"))
            return
        if header.get("request") is not None:
            self._request_frames[header["request"]] = Frame(header, payload)
        elif header.get("subscription") is not None:
            sub = self._orig.get(header["subscription"], header["subscription"])
            if sub in self._closed_streams:
                return
            if self._orig:
                header = {**header, "subscription": sub, "scene": self._orig.get(header.get("scene"), header.get("scene"))}
            self._stream_queue(sub).put_nowait(Frame(header, payload))

    # -- calling -------------------------------------------------------------------
    async def _request(self, method: str, params: dict | None = None, timeout: float | None = None) -> tuple[int, Any]:
        params = {} if params is None else params
        if self.validate:
            await self._validate(method, params)
        if not self._connected.is_set():   # reconnecting: wait for the restored connection
            await asyncio.wait_for(self._connected.wait(), timeout or self.timeout)
        sent = self._to_now(params)
        rid = next(self._ids)
        fut: asyncio.Future = asyncio.get_running_loop().create_future()
        self._pending[rid] = fut
        try:
            await self._ws.send(dumps(request_message(rid, method, sent)))
            reply = await asyncio.wait_for(fut, timeout or self.timeout)
        except ConnectionClosed as e:
            raise ConnectionError(f"connection to the server closed: {e}") from None
        finally:
            self._pending.pop(rid, None)
        if "error" in reply:
            self._request_frames.pop(rid, None)
            raise from_wire(reply["error"])
        self._keep(method, params, reply["result"])
        return rid, reply["result"]

    async def call(self, method: str, params: dict | None = None, timeout: float | None = None) -> Any:
        """Call any method; the raw result, or the server's error raised as its RpcError class."""
        return (await self._request(method, params, timeout))[1]

    async def notify(self, method: str, params: dict) -> None:
        """Send a notification (no id): the server handles it and never answers."""
        if self.validate:
            await self._validate(method, params)
        if not self._connected.is_set():
            return   # reconnecting: an ack or the like for the old connection means nothing to the new one
        await self._ws.send(dumps(request_message(None, method, self._to_now(params))))

    async def _validate(self, method: str, params: dict) -> None:
        if self._params_schemas is None and method != "server.hello":
            await self.hello()
        if self._params_schemas is not None:
            validation.validate_params(method, params, self._params_schemas)

    async def send_raw(self, message: str | bytes, timeout: float = 10.0) -> dict | None:
        """Send a message as is and return the server's reply (tests of invalid input).

        The reply is matched by the message's id when it has a readable one, else it is
        the next reply with no matching request (id null). None if nothing came in time
        (a notification).
        """
        rid = None
        if isinstance(message, str):
            try:
                obj = strict_loads(message)  # the server's parser: if it cannot read the id, neither do we
                if isinstance(obj, dict) and isinstance(obj.get("id"), (str, int)) and not isinstance(obj["id"], bool):
                    rid = obj["id"]
            except RpcError:
                pass
        if rid is not None:
            fut: asyncio.Future = asyncio.get_running_loop().create_future()
            self._pending[rid] = fut
            await self._ws.send(message)
            try:
                return await asyncio.wait_for(fut, timeout)
            except asyncio.TimeoutError:
                return None
            finally:
                self._pending.pop(rid, None)
        await self._ws.send(message)
        try:
            return await asyncio.wait_for(self.orphans.get(), timeout)
        except asyncio.TimeoutError:
            return None

    # -- server ----------------------------------------------------------------------
    async def hello(self, client: str = "volserve_client") -> Hello:
        r = await self.call("server.hello", {"client": client})
        methods = r["capabilities"].get("methods", {})
        self._params_schemas = {name: m["params"] for name, m in methods.items()}
        return Hello(r["protocol"], r["server"], r["capabilities"])

    # -- volumes ---------------------------------------------------------------------
    async def list_volumes(self) -> Datasets:
        r = await self.call("volume.list")
        return Datasets(r["datasets"], r["synthetic"])

    async def open_volume(self, path: str | None = None, synthetic: dict | None = None) -> Volume:
        """Open a file or folder of the server's data directory, or a synthetic dataset."""
        if (path is None) == (synthetic is None):
            raise ValueError("give exactly one of path= or synthetic=")
        r = await self.call("volume.open", {"path": path} if path is not None else {"synthetic": synthetic})
        return Volume(r["id"], VolumeInfo.from_json(r["info"]))

    async def upload_volume(self, array: np.ndarray, spacing: Sequence[float] = (1.0, 1.0, 1.0),
                            name: str = "upload") -> Volume:
        """Upload a (Z, Y, X) array (u1, u2, i2 or f4; float64 is converted to f4)."""
        a = np.asarray(array)
        if a.dtype == np.float64:
            a = a.astype(np.float32)
        if a.ndim != 3:
            raise ValueError(f"expected a 3D (Z, Y, X) array, got shape {a.shape}")
        dtype = DTYPES.get(a.dtype.newbyteorder("="))
        if dtype is None:
            raise ValueError(f"unsupported dtype {a.dtype}; use uint8, uint16, int16 or float32")
        data = np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<")).tobytes()
        z, y, x = a.shape
        up = await self.call("volume.upload", {"name": name, "dims": [x, y, z], "dtype": dtype,
                                               "spacing": [float(s) for s in spacing], "endian": "little"})
        chunk = int(up["chunk_bytes"])
        view = memoryview(data)
        for offset in range(0, len(data), chunk):
            await self._ws.send(pack_binary({"type": "upload", "upload": up["upload"], "offset": offset},
                                            view[offset:offset + chunk]))
        r = await self.call("volume.commit", {"upload": up["upload"]})
        return Volume(r["id"], VolumeInfo.from_json(r["info"]))

    async def upload_files(self, paths: "str | os.PathLike | Sequence[str | os.PathLike]", name: str | None = None, *,
                           raw: dict[str, Any] | None = None, spacing: Sequence[float] | None = None,
                           progress: "Callable[[str, int, int], None] | None" = None) -> Volume:
        """Upload volume files for the server to read with its readers (``volume.upload {files}``).

        Args:
            paths: one file (NRRD, NIfTI, VTI, npy/npz, TIFF stack, raw), a folder (its DICOM
                or image slices, not recursive), or a list of files.
            name: the volume's name (default: the file or folder name without extension).
            raw: ``{dims, dtype, endian?, offset?}`` for a headerless raw file.
            spacing: overrides the file's voxel spacing.
            progress: called as ``progress(phase, done, total)``: ``"upload"`` with bytes sent,
                then ``"loading"`` (0, total) while the server reads the files.

        Cancelling the awaiting task sends ``volume.cancel`` (the upload and its files are dropped,
        or the server's read is stopped) before the CancelledError propagates.
        """
        files = upload_file_list(paths)
        if not files:
            raise ValueError(f"no files to upload in {paths!r}")
        if name is None:
            first = Path(paths) if isinstance(paths, (str, os.PathLike)) else files[0]
            name = _stem(first)
        params: dict[str, Any] = {"name": name[:128] or "upload",
                                  "files": [{"name": f.name, "bytes": f.stat().st_size} for f in files]}
        if raw is not None:
            params["raw"] = dict(raw)
        if spacing is not None:
            params["spacing"] = [float(s) for s in spacing]
        up = await self.call("volume.upload", params)
        uid, chunk, total = up["upload"], int(up["chunk_bytes"]), int(up["bytes"])
        try:
            sent = 0
            for offset, data in _stream_chunks(files, chunk):
                await self._ws.send(pack_binary({"type": "upload", "upload": uid, "offset": offset}, data))
                sent += len(data)
                if progress is not None:
                    progress("upload", sent, total)
            if progress is not None:
                progress("loading", 0, total)
            r = await self.call("volume.commit", {"upload": uid})
        except asyncio.CancelledError:
            try:
                await asyncio.shield(self.call("volume.cancel", {"upload": uid}, timeout=10))
            except (RpcError, asyncio.TimeoutError, ConnectionError):
                pass  # finished or gone meanwhile: nothing left to stop
            raise
        return Volume(r["id"], VolumeInfo.from_json(r["info"]))

    async def volume_info(self, volume: Volume | str) -> VolumeInfo:
        return VolumeInfo.from_json(await self.call("volume.info", {"id": _id(volume)}))

    async def close_volume(self, volume: Volume | str) -> None:
        await self.call("volume.close", {"id": _id(volume)})

    async def tf_presets(self) -> list[Preset]:
        r = await self.call("tf.presets")
        return [Preset(p["name"], p["description"], p["tf"], p.get("render", {})) for p in r["presets"]]

    async def tf_sample(self, tf: dict[str, Any], volume: Volume | str | None = None, n: int | None = None,
                        domain: Sequence[float] | None = None) -> TfSample:
        """Sample a TF's colour and opacity over its domain (the volume's value range, ``tf.domain``,
        ``domain`` or [0, 1]); the server evaluates the basis functions and colormaps, not us."""
        params: dict[str, Any] = {"tf": tf}
        if volume is not None:
            params["volume"] = _id(volume)
        if n is not None:
            params["n"] = int(n)
        if domain is not None:
            params["domain"] = [float(domain[0]), float(domain[1])]
        return TfSample.from_json(await self.call("tf.sample", params))

    # -- scenes ----------------------------------------------------------------------
    async def create_scene(self, volume: Volume | str, **parts: Any) -> Scene:
        """parts: camera, tf, lights, render, preset (proto/README.md, Scene JSON); the server fills in the rest."""
        return Scene.from_json(await self.call("scene.create", {"volume": _id(volume), **parts}))

    async def update_scene(self, scene: Scene | str, **parts: Any) -> SceneVersion:
        """Partial update: camera/render merge field by field, tf/lights replace; ``interacting=True`` while dragging."""
        return SceneVersion.from_json(await self.call("scene.update", {"id": _id(scene), **parts}))

    async def get_scene(self, scene: Scene | str) -> Scene:
        return Scene.from_json(await self.call("scene.get", {"id": _id(scene)}))

    async def delete_scene(self, scene: Scene | str) -> None:
        await self.call("scene.delete", {"id": _id(scene)})

    # -- frames ----------------------------------------------------------------------
    async def render(self, scene: Scene | str, width: int, height: int, format: str = "raw",
                     quality: int | None = None, timeout: float | None = None) -> Frame:
        """One still (``scene.render``). The binary frame arrives before the result; both end up in the Frame.

        ``format`` defaults to ``raw`` here (exact float pixels, no decoder needed); ``quality``
        (JPEG) left out takes the server's default.
        """
        params: dict[str, Any] = {"scene": _id(scene), "width": width, "height": height, "format": format}
        if quality is not None:
            params["quality"] = quality
        rid, result = await self._request("scene.render", params, timeout)
        frame = self._request_frames.pop(rid, None)
        if frame is None:
            raise RpcError(f"scene.render {rid}: result arrived without its frame")
        return Frame(frame.header, frame.data, result)

    async def subscribe(self, scene: Scene | str, width: int, height: int, format: str = "jpeg",
                        quality: int | None = None, auto_ack: bool = True) -> "Subscription":
        """Start a frame stream; iterate the returned :class:`Subscription` for frames."""
        params: dict[str, Any] = {"scene": _id(scene), "width": width, "height": height, "format": format}
        if quality is not None:
            params["quality"] = quality
        r = await self.call("frames.subscribe", params)
        return Subscription(self, r["subscription"], auto_ack)

    async def ack(self, subscription: "Subscription | str", seq: int, wait: bool = False) -> None:
        """Acknowledge frames up to ``seq`` (as a notification unless ``wait``)."""
        params = {"subscription": _id(subscription), "seq": int(seq)}
        if wait:
            await self.call("frames.ack", params)
        else:
            await self.notify("frames.ack", params)

    async def unsubscribe(self, subscription: "Subscription | str") -> None:
        sid = _id(subscription)
        self._closed_streams.add(sid)
        await self.call("frames.unsubscribe", {"subscription": sid})
        q = self._streams.pop(sid, None)
        if q is not None:
            q.put_nowait(_CLOSED)


    # -- jobs ------------------------------------------------------------------------
    async def submit_job(self, path: str | None = None, synthetic: dict | None = None, *, basis: str | None = None,
                         algorithm: str | None = None, seed: int | None = None, evaluations: int | None = None,
                         seconds: float | None = None, views: int | None = None, resolution: int | None = None,
                         priority: int | None = None, colormap: str | None = None,
                         color: Sequence[float] | None = None) -> Job:
        """Queue a TF search (``jobs.submit``) of a data-directory ``path`` or a ``synthetic`` volume.

        Left-out fields take the server's defaults (``hello().capabilities["jobs"]["defaults"]``).
        ``evaluations``/``seconds`` are the budget; the same ``seed`` and ``evaluations`` give the same results.
        """
        if (path is None) == (synthetic is None):
            raise ValueError("give exactly one of path= or synthetic=")
        params: dict[str, Any] = {"kind": "tf_search", **({"path": path} if path is not None else
                                                           {"synthetic": synthetic})}
        for key, value in (("basis", basis), ("algorithm", algorithm), ("seed", seed), ("views", views),
                           ("resolution", resolution), ("priority", priority), ("colormap", colormap)):
            if value is not None:
                params[key] = value
        if color is not None:
            params["color"] = [float(c) for c in color]
        budget = {k: v for k, v in (("evaluations", evaluations), ("seconds", seconds)) if v is not None}
        if budget:
            params["budget"] = budget
        return Job.from_json((await self.call("jobs.submit", params))["job"])

    async def get_job(self, job: Job | str) -> Job:
        return Job.from_json(await self.call("jobs.get", {"id": _id(job)}))

    async def list_jobs(self, state: str | None = None) -> list[Job]:
        r = await self.call("jobs.list", {} if state is None else {"state": state})
        return [Job.from_json(j) for j in r["jobs"]]

    async def cancel_job(self, job: Job | str) -> Job:
        """Cancel a queued or running job (it stops within 1 s; partial results stay)."""
        return Job.from_json(await self.call("jobs.cancel", {"id": _id(job)}))

    async def delete_job(self, job: Job | str) -> None:
        await self.call("jobs.delete", {"id": _id(job)})

    async def job_results(self, job: Job | str) -> list[JobResult]:
        """Ranked results (partial, without groups, while the job runs)."""
        r = await self.call("jobs.results", {"id": _id(job)})
        return [JobResult.from_json(row) for row in r["results"]]

    async def job_thumbnail(self, job: Job | str, rank: int) -> Frame:
        """A result's thumbnail: a PNG :class:`Frame` (``.data`` the PNG bytes, ``.array()`` its pixels)."""
        rid, result = await self._request("jobs.thumbnail", {"id": _id(job), "rank": int(rank)})
        frame = self._request_frames.pop(rid, None)
        if frame is None:
            raise RpcError(f"jobs.thumbnail {rid}: result arrived without its image")
        return Frame(frame.header, frame.data, result)

    async def watch_job(self, job: Job | str) -> "JobWatch":
        """Subscribe to a job; iterate the :class:`JobWatch` for its events (it ends after ``job.finished``)."""
        jid = _id(job)
        q: asyncio.Queue = asyncio.Queue()
        self._job_watches.setdefault(jid, []).append(q)
        try:
            r = await self.call("jobs.subscribe", {"id": jid})
        except BaseException:
            self._job_watches[jid].remove(q)
            raise
        return JobWatch(self, Job.from_json(r["job"]), q)

    async def unsubscribe_job(self, job: Job | str) -> None:
        jid = _id(job)
        self._job_watches.pop(jid, None)
        await self.call("jobs.unsubscribe", {"id": jid})


class JobWatch:
    """Notifications of one job (``async for event in watch``); ``job`` is its state when the watch began.

    Ends after ``job.finished``, or at once if the job had already ended.
    """

    def __init__(self, client: AsyncClient, job: Job, queue: asyncio.Queue) -> None:
        self.client = client
        self.job = job
        self._queue = queue
        self._done = False

    def __aiter__(self) -> "JobWatch":
        return self

    async def __anext__(self) -> JobEvent:
        if self._done:
            raise StopAsyncIteration
        msg = await self._queue.get()
        p = msg.get("params", {})
        event = JobEvent(msg["method"], p.get("id", self.job.id), p.get("state", ""),
                         JobProgress.from_json(p.get("progress")), p.get("error"))
        if event.finished:
            self._done = True
        return event

    async def next(self, timeout: float | None = None) -> JobEvent:
        return await asyncio.wait_for(self.__anext__(), timeout)

    async def close(self) -> None:
        try:
            await self.client.unsubscribe_job(self.job.id)
        except (ConnectionError, RpcError):
            pass

    async def __aenter__(self) -> "JobWatch":
        return self

    async def __aexit__(self, *exc: Any) -> None:
        await self.close()


class Subscription:
    """Frames of one ``frames.subscribe``, as an async iterator (``async with`` unsubscribes at exit).

    With ``auto_ack`` each frame is acknowledged when it is handed out, so the server
    sends the next one while this one is being used; without it call :meth:`ack`.
    A ``frames.error`` notification is raised from the iterator as its RpcError.
    """

    def __init__(self, client: AsyncClient, sub_id: str, auto_ack: bool) -> None:
        self.client = client
        self.id = sub_id
        self.auto_ack = auto_ack
        self._queue = client._stream_queue(sub_id)
        self._done = False

    def __aiter__(self) -> "Subscription":
        return self

    async def __anext__(self) -> Frame:
        if self._done:
            raise StopAsyncIteration
        item = await self._queue.get()
        if item is _CLOSED:
            self._done = True
            raise StopAsyncIteration
        if isinstance(item, BaseException):
            raise item
        if self.auto_ack:
            await self.client.ack(self.id, item.seq)
        return item

    async def next(self, timeout: float | None = None) -> Frame:
        """The next frame, waiting at most ``timeout`` seconds (asyncio.TimeoutError)."""
        return await asyncio.wait_for(self.__anext__(), timeout)

    def pending(self) -> int:
        """Frames received but not yet taken."""
        return self._queue.qsize()

    async def ack(self, seq: int) -> None:
        await self.client.ack(self.id, seq)

    async def close(self) -> None:
        if not self._done:
            self._done = True
            try:
                await self.client.unsubscribe(self.id)
            except (ConnectionError, RpcError):
                pass

    async def __aenter__(self) -> "Subscription":
        return self

    async def __aexit__(self, *exc: Any) -> None:
        await self.close()


__all__ = ["AsyncClient", "ConnectError", "Datasets", "Hello", "Histogram", "Job", "JobEvent", "JobProgress",
           "JobResult", "JobWatch", "Preset", "Renderer", "Scene", "SceneVersion", "Subscription", "TfSample", "Volume",
           "VolumeInfo"]


def upload_file_list(paths: "str | os.PathLike | Sequence[str | os.PathLike]") -> list[Path]:
    """The files an upload sends: a file, a folder's regular non-hidden files (sorted), or a list."""
    if isinstance(paths, (str, os.PathLike)):
        p = Path(paths)
        if p.is_dir():
            return sorted(f for f in p.iterdir() if f.is_file() and not f.name.startswith("."))
        return [p]
    return [Path(f) for f in paths]


def _stem(path: Path) -> str:
    name = path.name
    for ext in (".nii.gz", ".nrrd", ".nhdr", ".nii", ".vti", ".npy", ".npz", ".raw", ".tiff", ".tif"):
        if name.lower().endswith(ext) and len(name) > len(ext):
            return name[: -len(ext)]
    return name


def _stream_chunks(files: list[Path], chunk: int):
    """(offset, bytes) of the files' concatenation in ``chunk``-sized pieces, read as they are sent."""
    offset, buf = 0, bytearray()
    for f in files:
        with open(f, "rb") as fh:
            while True:
                piece = fh.read(chunk - len(buf))
                if not piece:
                    break
                buf += piece
                if len(buf) == chunk:
                    yield offset, bytes(buf)
                    offset += chunk
                    buf = bytearray()
    if buf:
        yield offset, bytes(buf)

