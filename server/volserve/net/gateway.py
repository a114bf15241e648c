"""The asyncio gateway: HTTP (static page, /healthz) and the /ws websocket on one port.

A thin pump (STYLE.md: keep I/O out of the core): websockets does the framing, the
:class:`~.session.Session` holds state and handlers, :mod:`.protocol` parses and
validates. Per connection there is one reader loop (messages -> session) and one
writer task (session's outbox -> socket), so a slow client back-pressures only its
own writer, never the render scheduler shared by everyone.

Start from Python::

    from volserve.net.gateway import run_server
    run_server("127.0.0.1", 8765, data_dir="data", state_dir="state", token=None, config="volserve.toml")

or, inside an event loop, ``async with Gateway(ServerConfig(...)) as gw: ...``.
"""

from __future__ import annotations

import asyncio
import hmac
import http
import json
import logging
import mimetypes
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable
from urllib.parse import parse_qs, unquote, urlsplit

from websockets.asyncio.server import Server, ServerConnection, serve as ws_serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request as HttpRequest, Response

from ..render.worker import DEFAULT_ENGINE, RenderWorker, WorkerError
from .bus import SERVER_TOPIC
from .limits import Limits
from .scheduler import FrameScheduler
from .session import Services, Session

log = logging.getLogger("volserve.net.gateway")

#: The page and its modules; ES modules are refused by browsers unless served as JavaScript.
CONTENT_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".mjs": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".json": "application/json",
    ".png": "image/png",
    ".svg": "image/svg+xml",
    ".jpg": "image/jpeg",
    ".ico": "image/x-icon",
    ".wasm": "application/wasm",
    ".map": "application/json",
}
DEFAULT_WEB_ROOT = Path(__file__).resolve().parents[3] / "client" / "web"
WS_PATH = "/ws"
#: Seconds stop() gives server.shutdown to reach the clients before it closes their sockets:
#: enough to drain a small message on any live link, short enough for a service manager.
SHUTDOWN_NOTICE_S = 1.0


@dataclass
class ServerConfig:
    """Everything a server needs; the CLI fills it from flags and the config file."""

    host: str = "127.0.0.1"
    port: int = 8765                 # 0 picks a free port (tests); Gateway.port tells which
    data_dir: Path = Path(".")
    state_dir: Path = Path("state")
    token: str | None = None
    limits: Limits = field(default_factory=Limits)
    web_root: Path | None = None     # None: the repository's client/web
    engine_factory: str = DEFAULT_ENGINE
    engine_kwargs: dict = field(default_factory=dict)
    worker_env: dict = field(default_factory=dict)
    still_delay: float = 0.3
    check_results: bool = False      # validate results against the schemas (tests)


def engine_kwargs(config: ServerConfig) -> dict:
    """The render engine's keyword arguments: the product engine's cache budgets come from
    ``limits.gpu_cache_bytes``/``host_cache_bytes`` (what server.hello reports); explicit
    ``engine_kwargs`` win, and other engines (test fakes) get only those."""
    if config.engine_factory != DEFAULT_ENGINE:
        return dict(config.engine_kwargs)
    return {"gpu_cache_bytes": config.limits.gpu_cache_bytes, "host_cache_bytes": config.limits.host_cache_bytes,
            **config.engine_kwargs}


class Gateway:
    """One server: the render worker, the scheduler, the websocket server and its sessions."""

    def __init__(self, config: ServerConfig) -> None:
        self.config = config
        self.limits = config.limits
        self.web_root = Path(config.web_root or DEFAULT_WEB_ROOT).resolve()
        self.worker = RenderWorker(config.engine_factory, engine_kwargs(config), env=config.worker_env)
        self.scheduler = FrameScheduler(self.worker.render)
        self.services = Services(limits=config.limits, data_dir=Path(config.data_dir).resolve(),
                                 state_dir=Path(config.state_dir).resolve(), backend=self.worker,
                                 scheduler=self.scheduler, still_delay=config.still_delay,
                                 check_results=config.check_results)
        self.sessions: set[Session] = set()
        self._server: Server | None = None
        self._worker_start: asyncio.Task | None = None

    # -- lifecycle -----------------------------------------------------------------
    async def start(self) -> None:
        self.services.state_dir.mkdir(parents=True, exist_ok=True)
        if not self.services.data_dir.is_dir():
            raise FileNotFoundError(f"data directory {self.services.data_dir} does not exist")
        # The worker starts in the background: the page and /healthz answer while EGL comes
        # up, and a machine without GL still serves everything but frames.
        self._worker_start = asyncio.ensure_future(self._start_worker())
        self.scheduler.start()
        self._server = await ws_serve(
            self._handler, self.config.host, self.config.port,
            process_request=self._process_request,
            max_size=self.limits.max_message_bytes,
            # Frames are JPEG/PNG (already compressed) or raw floats for scripts on fast links;
            # deflate would cost gateway CPU on every frame for little gain.
            compression=None,
        )
        log.info("volserve listening on http://%s:%s/ (data %s, state %s)", self.config.host, self.port,
                 self.services.data_dir, self.services.state_dir)

    async def _start_worker(self) -> None:
        try:
            await self.worker.start()
        except WorkerError as e:
            log.error("render worker unavailable: %s (frames will fail until it starts)", e)

    async def wait_worker(self) -> None:
        """Wait until the worker's first start attempt finished (tests, CLI readiness)."""
        if self._worker_start is not None:
            await asyncio.shield(self._worker_start)

    @property
    def port(self) -> int:
        assert self._server is not None, "not started"
        return self._server.sockets[0].getsockname()[1]

    @property
    def url(self) -> str:
        """ws:// URL of the websocket endpoint."""
        host = self.config.host if self.config.host not in ("0.0.0.0", "::", "") else "127.0.0.1"
        return f"ws://{host}:{self.port}{WS_PATH}"

    async def stop(self) -> None:
        if self._server is not None:
            await self._announce_shutdown()
            self._server.close()
            await self._server.wait_closed()
            self._server = None
        for s in list(self.sessions):
            await s.close()
        await self.scheduler.stop()
        if self._worker_start is not None and not self._worker_start.done():
            self._worker_start.cancel()
        await self.worker.close()

    async def _announce_shutdown(self) -> None:
        """``server.shutdown`` to every connection, and a short wait for it to leave the mailboxes."""
        self.services.bus.publish(SERVER_TOPIC, "server.shutdown", {"reason": "the server is stopping"})
        deadline = time.monotonic() + SHUTDOWN_NOTICE_S
        while time.monotonic() < deadline and any(len(s.subscriber) for s in self.sessions):
            await asyncio.sleep(0.01)
        await asyncio.sleep(0.05)  # the writers take it from the outboxes

    async def __aenter__(self) -> "Gateway":
        await self.start()
        return self

    async def __aexit__(self, *exc: Any) -> None:
        await self.stop()

    # -- HTTP ----------------------------------------------------------------------
    def _authorized(self, request: HttpRequest, query: dict[str, list[str]]) -> bool:
        token = self.config.token
        if not token:
            return True
        given = query.get("token", [""])[0]
        auth = request.headers.get("Authorization", "")
        if auth.lower().startswith("bearer "):
            given = given or auth[7:].strip()
        # Constant-time comparison: the token is the only secret between a client and the GPU.
        return bool(given) and hmac.compare_digest(given.encode(), token.encode())

    async def _process_request(self, connection: ServerConnection, request: HttpRequest) -> Response | None:
        parts = urlsplit(request.path)
        path = parts.path
        if path == WS_PATH:
            if not self._authorized(request, parse_qs(parts.query)):
                return _response(http.HTTPStatus.UNAUTHORIZED, b"missing or wrong token: add ?token=... to the "
                                 b"URL or send Authorization: Bearer ...\n", "text/plain; charset=utf-8",
                                 {"WWW-Authenticate": 'Bearer realm="volserve"'})
            if len(self.sessions) >= self.limits.max_connections:
                return _response(http.HTTPStatus.SERVICE_UNAVAILABLE,
                                 f"server full: {self.limits.max_connections} connections\n".encode(),
                                 "text/plain; charset=utf-8")
            return None  # go on with the websocket handshake
        if path == "/healthz":
            return self._health()
        return await asyncio.to_thread(self._static, path)

    def _health(self) -> Response:
        alive = self.worker.alive
        body = {"ok": alive, "worker_alive": alive,
                "worker": {"pid": self.worker.pid, "restarts": self.worker.restarts,
                           "error": self.worker.last_error, "gl": self.worker.info},
                "connections": len(self.sessions), "volumes_loaded": len(self.services.volumes)}
        # 503 while frames cannot be made, so a load balancer or compose healthcheck sees it.
        status = http.HTTPStatus.OK if alive else http.HTTPStatus.SERVICE_UNAVAILABLE
        return _response(status, json.dumps(body).encode(), "application/json", {"Cache-Control": "no-store"})

    def _static(self, url_path: str) -> Response:
        rel = unquote(url_path).lstrip("/") or "index.html"
        try:
            target = (self.web_root / rel).resolve()
        except (OSError, ValueError):
            target = None
        # Resolve first, then require the result under the web root: refuses ../, encoded
        # %2e%2e, absolute paths and symlinks leading out, all in one check.
        if (target is None or (target != self.web_root and self.web_root not in target.parents)
                or "\x00" in rel):
            return _not_found()
        if target.is_dir():
            target = target / "index.html"
        if not target.is_file():
            return _not_found()
        ctype = CONTENT_TYPES.get(target.suffix.lower()) or mimetypes.guess_type(target.name)[0] \
            or "application/octet-stream"
        return _response(http.HTTPStatus.OK, target.read_bytes(), ctype, {"Cache-Control": "no-cache"})

    # -- websocket -----------------------------------------------------------------
    async def _handler(self, ws: ServerConnection) -> None:
        outbox: asyncio.Queue[str | bytes | None] = asyncio.Queue()
        session = Session(self.services, outbox.put_nowait, peer=_peer(ws))
        self.sessions.add(session)
        writer = asyncio.ensure_future(self._pump_out(ws, outbox))
        log.info("session %s opened from %s", session.id, session.peer)
        try:
            async for message in ws:
                if isinstance(message, str):
                    await session.handle_text(message)
                else:
                    await session.handle_binary(message)
        except ConnectionClosed as e:
            # 1009: a message above limits.max_message_bytes (websockets closes before we see it).
            log.info("session %s closed: %s", session.id, e)
        finally:
            self.sessions.discard(session)
            await session.close()
            writer.cancel()
            try:
                await writer
            except (asyncio.CancelledError, ConnectionClosed):
                pass
            log.info("session %s ended", session.id)

    @staticmethod
    async def _pump_out(ws: ServerConnection, outbox: asyncio.Queue) -> None:
        while True:
            message = await outbox.get()
            try:
                await ws.send(message)  # waits while the socket's write buffer is above its high-water mark
            except ConnectionClosed:
                return


def _peer(ws: ServerConnection) -> str:
    try:
        host, port = ws.remote_address[:2]
        return f"{host}:{port}"
    except (TypeError, ValueError, AttributeError):
        return "?"


def _response(status: http.HTTPStatus, body: bytes, content_type: str,
              extra: dict[str, str] | None = None) -> Response:
    headers = Headers([("Content-Type", content_type), ("Content-Length", str(len(body))),
                       ("Connection", "close"), ("X-Content-Type-Options", "nosniff")])
    for k, v in (extra or {}).items():
        headers[k] = v
    return Response(status.value, status.phrase, headers, body)


def _not_found() -> Response:
    return _response(http.HTTPStatus.NOT_FOUND, b"not found\n", "text/plain; charset=utf-8")


async def serve(config: ServerConfig, started: Callable[[Gateway], None] | None = None) -> None:
    """Run a server until cancelled (or SIGINT/SIGTERM when run by :func:`run_server`)."""
    async with Gateway(config) as gateway:
        if started is not None:
            started(gateway)
        await asyncio.Future()  # forever; cancellation unwinds through Gateway.stop


def run_server(host: str = "127.0.0.1", port: int = 8765, data_dir: str | Path | None = None,
               state_dir: str | Path = "state", token: str | None = None, limits: Limits | None = None,
               web_root: str | Path | None = None, *, config: str | Path | None = None,
               limit_overrides: Iterable[str] = (), engine_factory: str = DEFAULT_ENGINE,
               engine_kwargs: dict | None = None, worker_env: dict | None = None) -> None:
    """Serve until SIGINT or SIGTERM (blocking). The entry point ``volserve serve`` calls.

    Args:
        host, port: where to listen (port 0: any free port, logged).
        data_dir: the folder ``volume.list``/``volume.open`` see; nothing outside it is
            readable. None: an empty ``STATE_DIR/data`` (synthetic volumes and uploads only).
        state_dir: uploads (and later the job store) live here; created if missing.
        token: if set, websocket clients must send ``?token=`` or ``Authorization: Bearer``.
        limits: server limits; default :meth:`Limits.load` of ``config`` and ``limit_overrides``.
        web_root: folder served over HTTP (default: the repository's client/web).
        config: TOML/JSON file with a ``[limits]`` table (used when ``limits`` is None).
        limit_overrides: ``"name=value"`` strings applied over the config file.
        engine_factory, engine_kwargs, worker_env: the render engine to run in the worker.
    """
    state = Path(state_dir)
    if data_dir is None:
        data_dir = state / "data"
        data_dir.mkdir(parents=True, exist_ok=True)
    server_config = ServerConfig(host=host, port=port, data_dir=Path(data_dir), state_dir=state,
                          token=token, limits=limits or Limits.load(config, limit_overrides),
                          web_root=Path(web_root) if web_root else None, engine_factory=engine_factory,
                          engine_kwargs=dict(engine_kwargs or {}), worker_env=dict(worker_env or {}))

    async def main() -> None:
        task = asyncio.ensure_future(serve(server_config))
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                loop.add_signal_handler(sig, task.cancel)
            except (NotImplementedError, RuntimeError):
                pass
        try:
            await task
        except asyncio.CancelledError:
            log.info("volserve stopped")

    asyncio.run(main())
