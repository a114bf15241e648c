"""The asyncio gateway: HTTP (static page, /healthz) and the /ws websocket on one port.

A thin pump (STYLE.md: keep I/O out of the core): websockets does the framing, the
:class:`~.session.Session` holds state and handlers, :mod:`.protocol` parses and
validates. Per connection there is one reader loop (messages -> session) and one
writer task (session's :class:`~.outbox.Outbox` -> socket), so a slow client
back-pressures only its own connection, never the render scheduler shared by everyone:
above ``limits.max_outbox_bytes`` queued its requests are not read, and after
``limits.send_stall_timeout_s`` without send progress it is dropped.

The handshake checks, in order: the token (401), the ``Origin`` header against the
allow-list (403; see :class:`OriginPolicy`), the connection limit (503). TLS is the
stdlib's (``certfile``/``keyfile``); deploy/SECURITY.md says when to use it and when a
reverse proxy.

Start from Python::

    from volserve.net.gateway import run_server
    run_server("127.0.0.1", 8765, data_dir="data", state_dir="state", token=None, config="volserve.toml")

or, inside an event loop, ``async with Gateway(ServerConfig(...)) as gw: ...``.
"""

from __future__ import annotations

import asyncio
import ctypes
import hmac
import http
import ipaddress
import json
import logging
import mimetypes
import os
import shutil
import signal
import socket
import ssl
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable
from urllib.parse import parse_qs, unquote, urlsplit

from websockets.asyncio.server import Server, ServerConnection, serve as ws_serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request as HttpRequest, Response

from ..jobs.config import JobsConfig
from ..jobs.service import JobService
from ..render.worker import DEFAULT_ENGINE, RenderWorker, WorkerError
from ..volume.paths import PathError, resolve_inside
from .bus import SERVER_TOPIC
from .limits import Limits
from .outbox import Outbox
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
#: Longest URL path a static request may have. The page's longest path is under 40
#: characters; 2048 is what browsers and proxies commonly allow. Longer gets 414.
MAX_STATIC_PATH = 2048
#: Seconds the server waits for a peer's answer to its closing handshake (websockets' default: 10).
CLOSE_TIMEOUT_S = 2.0
#: Seconds a client refused for max_connections is told to wait (Retry-After): about how long a
#: viewer session's slot takes to free up is unknowable, so a short, jittered retry is the norm.
RETRY_AFTER_S = 5
#: Threads serving static files (the page is ~30 small files; a browser opens 6 connections).
STATIC_THREADS = 4
#: Host names that are this machine whatever the DNS says (RFC 6761 ``localhost``).
LOOPBACK_NAMES = frozenset({"localhost", "localhost.localdomain"})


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
    #: origins allowed to open /ws besides the server's own and loopback ones ("https://viz.example.org")
    allow_origins: tuple[str, ...] = ()
    #: PEM certificate chain and key: serve https:// and wss:// (stdlib ssl); both or neither
    certfile: Path | None = None
    keyfile: Path | None = None
    #: job workers and leases (the config file's [jobs] table, deploy/CONFIG.md)
    jobs: JobsConfig = field(default_factory=JobsConfig)
    #: job worker engine arguments (tests: {"evaluator": "module:function"} instead of the GL search)
    job_engine_kwargs: dict = field(default_factory=dict)


def _origin_key(scheme: str, host: str, port: int | None) -> tuple[str, str, int] | None:
    scheme, host = scheme.lower(), host.lower().strip("[]").rstrip(".")
    if scheme not in ("http", "https") or not host:
        return None
    return scheme, host, port if port is not None else (443 if scheme == "https" else 80)


def parse_origin(origin: str) -> tuple[str, str, int] | None:
    """``scheme://host[:port]`` as (scheme, host, port) with the default port filled in; None if not an origin."""
    try:
        parts = urlsplit(origin.strip())
        port = parts.port
    except ValueError:
        return None
    if parts.path not in ("", "/") or parts.query or parts.fragment or parts.username or not parts.hostname:
        return None
    return _origin_key(parts.scheme, parts.hostname, port)


def _is_ip(host: str) -> bool:
    try:
        ipaddress.ip_address(host)
        return True
    except ValueError:
        return False


def _is_loopback(host: str) -> bool:
    if host in LOOPBACK_NAMES or host.endswith(".localhost"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class OriginPolicy:
    """Which browser pages may open the websocket (issue 12, hole 2).

    Without this, any page the user opens in a browser can connect to a server without a
    token (a workstation's default) and list, open and render its data: browsers let
    pages open websockets to any origin and only tell the server who they are in
    ``Origin``. Allowed:

    * no ``Origin`` header: not a browser (scripts, the Python client);
    * an origin given with ``--allow-origin`` (exact ``scheme://host[:port]``);
    * a loopback origin (``localhost``, ``127.0.0.0/8``, ``[::1]``, any port): a page
      served by this machine;
    * the server's own origin: the page it served, whose ``Origin`` equals the request's
      ``Host`` - but only when that host is an IP literal or one of this machine's own
      names. A ``Host`` naming some other domain is what a DNS-rebinding page sends
      (``evil.example`` re-pointed at this address), so it must be listed explicitly.

    Everything else, ``Origin: null`` included, gets HTTP 403.
    """

    def __init__(self, allowed: tuple[str, ...] | list[str] = (), own_names: tuple[str, ...] = ()) -> None:
        self.allowed: set[tuple[str, str, int]] = set()
        self.allow_null = False
        for origin in allowed:
            if origin.strip() == "null":
                self.allow_null = True   # sandboxed iframes and file:// pages, only on request
                continue
            key = parse_origin(origin)
            if key is None:
                raise ValueError(f"--allow-origin {origin!r} is not an origin like https://host[:port]")
            self.allowed.add(key)
        names = {n.lower().rstrip(".") for n in own_names if n and n not in ("0.0.0.0", "::")}
        try:
            names |= {socket.gethostname().lower(), socket.getfqdn().lower()}
        except OSError:
            pass
        self.own_names = frozenset(n for n in names if n)

    def allows(self, origin: str | None, host_header: str | None) -> bool:
        if origin is None:
            return True
        if origin.strip() == "null":
            return self.allow_null
        key = parse_origin(origin)
        if key is None:
            return False
        if key in self.allowed or _is_loopback(key[1]):
            return True
        if not host_header:
            return False
        own = parse_origin(f"{key[0]}://{host_header}")
        return own == key and (_is_ip(key[1]) or key[1] in self.own_names)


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
        target_s = config.limits.frame_time_target_ms / 1e3
        self.scheduler = FrameScheduler(self.worker.render, part_s=target_s, target_s=target_s,
                                        drop_job=self.worker.drop_job)
        self.services = Services(limits=config.limits, data_dir=Path(config.data_dir).resolve(),
                                 state_dir=Path(config.state_dir).resolve(), backend=self.worker,
                                 scheduler=self.scheduler, still_delay=config.still_delay,
                                 check_results=config.check_results)
        self.jobs = JobService(self.services.state_dir, self.services.bus, self.services.data_dir, config.jobs,
                               engine_kwargs=config.job_engine_kwargs)
        self.services.jobs = self.jobs
        self.sessions: set[Session] = set()
        self.outboxes: dict[Session, Outbox] = {}
        self.origins = OriginPolicy(config.allow_origins, own_names=(config.host,))
        self.ssl_context = _ssl_context(config.certfile, config.keyfile)
        self._server: Server | None = None
        self._worker_start: asyncio.Task | None = None
        self._static_pool = ThreadPoolExecutor(STATIC_THREADS, thread_name_prefix="volserve-static")

    # -- lifecycle -----------------------------------------------------------------
    async def start(self) -> None:
        self.services.state_dir.mkdir(parents=True, exist_ok=True)
        # Uploads belong to connections and none survives a restart: what a kill -9 left is garbage.
        await asyncio.get_running_loop().run_in_executor(self.services.files, clean_uploads,
                                                         self.services.uploads_dir)
        if not self.services.data_dir.is_dir():
            raise FileNotFoundError(f"data directory {self.services.data_dir} does not exist")
        # The worker starts in the background: the page and /healthz answer while EGL comes
        # up, and a machine without GL still serves everything but frames.
        self._worker_start = asyncio.ensure_future(self._start_worker())
        self.scheduler.start()
        # Reaps what a previous run left (a kill -9 mid-job), then runs queued jobs in worker processes.
        await self.jobs.start()
        self._server = await ws_serve(
            self._handler, self.config.host, self.config.port,
            process_request=self._process_request,
            max_size=self.limits.max_message_bytes,
            ssl=self.ssl_context,
            # Frames are JPEG/PNG (already compressed) or raw floats for scripts on fast links;
            # deflate would cost gateway CPU on every frame for little gain.
            compression=None,
            # A peer that does not answer the closing handshake holds a stop (SIGTERM) this long, not 10 s.
            close_timeout=CLOSE_TIMEOUT_S,
        )
        log.info("volserve listening on %s://%s:%s/ (data %s, state %s)", "https" if self.ssl_context else "http",
                 self.config.host, self.port, self.services.data_dir, self.services.state_dir)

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
        """ws:// (wss:// with TLS) URL of the websocket endpoint."""
        host = self.config.host if self.config.host not in ("0.0.0.0", "::", "") else "127.0.0.1"
        return f"{'wss' if self.ssl_context else 'ws'}://{host}:{self.port}{WS_PATH}"

    async def stop(self) -> None:
        if self._server is not None:
            await self._announce_shutdown()
            self._server.close()
            await self._server.wait_closed()
            self._server = None
        for s in list(self.sessions):
            await s.close()
        await self.scheduler.stop()
        if self.services._background:   # the sessions' upload removals: a clean stop leaves no upload behind
            await asyncio.wait(set(self.services._background), timeout=SHUTDOWN_NOTICE_S * 2)
        self._static_pool.shutdown(wait=False, cancel_futures=True)
        self.services.files.shutdown(wait=False, cancel_futures=True)
        if self._worker_start is not None and not self._worker_start.done():
            self._worker_start.cancel()
        await self.jobs.close()
        await self.worker.close()

    async def _announce_shutdown(self) -> None:
        """``server.shutdown`` to every connection, and a short wait for it to leave the outboxes."""
        self.services.bus.publish(SERVER_TOPIC, "server.shutdown", {"reason": "the server is stopping"})
        deadline = time.monotonic() + SHUTDOWN_NOTICE_S
        while time.monotonic() < deadline and any(len(s.subscriber) or o.nbytes for s, o in self.outboxes.items()):
            await asyncio.sleep(0.01)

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
            origin = request.headers.get("Origin")
            if not self.origins.allows(origin, request.headers.get("Host")):
                log.warning("refused a websocket from origin %r (peer %s): not in the allow-list",
                            origin, _peer(connection))
                return _response(http.HTTPStatus.FORBIDDEN,
                                 b"this page's origin may not use this server; its operator can allow it with "
                                 b"volserve serve --allow-origin ORIGIN\n", "text/plain; charset=utf-8")
            if len(self.sessions) >= self.limits.max_connections:
                # Retry-After: when to try again (RFC 9110 10.2.3); the page and the Python client honour it.
                return _response(http.HTTPStatus.SERVICE_UNAVAILABLE,
                                 f"server full: {self.limits.max_connections} connections; retry in "
                                 f"{RETRY_AFTER_S} s\n".encode(), "text/plain; charset=utf-8",
                                 {"Retry-After": str(RETRY_AFTER_S)})
            return None  # go on with the websocket handshake
        if path == "/healthz":
            return self._health(self._authorized(request, parse_qs(parts.query)))
        if len(path) > MAX_STATIC_PATH:
            return _response(http.HTTPStatus.REQUEST_URI_TOO_LONG, b"path too long\n", "text/plain; charset=utf-8")
        # Its own threads: a stalled data disk (volume.list, uploads: Services.files) never holds the page.
        return await asyncio.get_running_loop().run_in_executor(self._static_pool, self._static, path)

    def _health(self, details: bool = False) -> Response:
        """``{ok}`` for anyone (a load balancer needs no more); the rest only with the token.

        Worker pid, GL strings and the last error help an attacker more than a probe, so
        they need what ``/ws`` needs (the token, when the server has one).
        ``worker_alive`` is the same bit as ``ok``, kept for older scripts.
        """
        alive = self.worker.alive
        body: dict[str, Any] = {"ok": alive, "worker_alive": alive}
        if details:
            body.update({"worker": {"pid": self.worker.pid, "restarts": self.worker.restarts,
                                    "error": self.worker.last_error, "gl": self.worker.info},
                         "connections": len(self.sessions), "volumes_loaded": len(self.services.volumes),
                         "outbox_bytes": sum(o.nbytes for o in self.outboxes.values()),
                         "scheduler": self.scheduler.stats()})
        # 503 while frames cannot be made, so a load balancer or compose healthcheck sees it.
        status = http.HTTPStatus.OK if alive else http.HTTPStatus.SERVICE_UNAVAILABLE
        return _response(status, json.dumps(body).encode(), "application/json", {"Cache-Control": "no-store"})

    def _static(self, url_path: str) -> Response:
        # One containment check (volume/paths.py), as for data files: ../, encoded %2e%2e,
        # absolute paths, symlinks leading out, NUL, overlong or undecodable names -> 404.
        try:
            rel = unquote(url_path, errors="strict").lstrip("/")
            target = resolve_inside(self.web_root, rel or "index.html")
            if target.is_dir():
                target = target / "index.html"
            if not target.is_file():
                return _not_found()
            body = target.read_bytes()
        except (PathError, OSError, ValueError):
            return _not_found()
        ctype = CONTENT_TYPES.get(target.suffix.lower()) or mimetypes.guess_type(target.name)[0] \
            or "application/octet-stream"
        return _response(http.HTTPStatus.OK, body, ctype, {"Cache-Control": "no-cache"})

    # -- websocket -----------------------------------------------------------------
    async def _handler(self, ws: ServerConnection) -> None:
        outbox = Outbox(self.limits.max_outbox_bytes)
        session = Session(self.services, outbox.put, peer=_peer(ws), wait_writable=outbox.wait_writable,
                          writable=lambda: outbox.writable)
        self.sessions.add(session)
        self.outboxes[session] = outbox
        writer = asyncio.ensure_future(self._pump_out(ws, outbox, session.id))
        log.info("session %s opened from %s", session.id, session.peer)
        try:
            async for message in ws:
                if not outbox.writable:
                    # Back-pressure: the client is not reading what we send; start no new work
                    # for it until it does (its next messages wait in websockets' bounded
                    # queue and then in TCP). The writer drops it if it never does.
                    log.info("session %s: %d bytes unsent, reading paused", session.id, outbox.nbytes)
                    await outbox.wait_writable()
                    if outbox.closed:
                        break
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
            outbox.close()          # frees every queued frame now, not when the tasks get collected
            self.outboxes.pop(session, None)
            writer.cancel()
            try:
                await writer
            except (asyncio.CancelledError, ConnectionClosed):
                pass
            log.info("session %s ended", session.id)

    async def _pump_out(self, ws: ServerConnection, outbox: Outbox, sid: str) -> None:
        """Send the outbox in order; drop the connection after ``send_stall_timeout_s`` without progress.

        Progress is a message handed to the socket or the transport's write buffer
        shrinking (a big frame draining slowly is progress; a peer that reads nothing is not).
        """
        stall = float(self.limits.send_stall_timeout_s)
        tick = min(1.0, stall / 4)
        transport = ws.transport
        while True:
            item = await outbox.get()
            if item is None:
                return
            message, n = item
            send = asyncio.ensure_future(ws.send(message))  # waits while above websockets' write limit
            try:
                buffered = None
                while not send.done():
                    await asyncio.wait({send}, timeout=tick)
                    if send.done():
                        break
                    now_buffered = transport.get_write_buffer_size()
                    if buffered is None or now_buffered < buffered:
                        outbox.last_progress = time.monotonic()
                    buffered = now_buffered
                    if time.monotonic() - outbox.last_progress >= stall:
                        log.warning("session %s dropped: nothing sent for %.0f s with %d bytes waiting "
                                    "(limits.send_stall_timeout_s)", sid, stall, outbox.nbytes + buffered)
                        outbox.close()
                        transport.abort()  # a close handshake would queue behind the same stuck bytes
                        return
                send.result()
            except ConnectionClosed:
                outbox.close()
                return
            finally:
                if not send.done():
                    send.cancel()
                elif not send.cancelled():
                    send.exception()   # retrieved: a send that failed as the writer was cancelled logs nothing
            outbox.done(n)


def clean_uploads(uploads_dir: Path) -> int:
    """Remove every upload left in ``uploads_dir`` (a kill -9 skips the per-connection cleanup); bytes freed."""
    freed = 0
    try:
        entries = list(os.scandir(uploads_dir))
    except FileNotFoundError:
        return 0
    for entry in entries:
        try:
            if entry.is_dir(follow_symlinks=False):
                for root, _, files in os.walk(entry.path):
                    freed += sum(os.lstat(os.path.join(root, f)).st_blocks * 512 for f in files)
                shutil.rmtree(entry.path)
            else:
                freed += entry.stat(follow_symlinks=False).st_blocks * 512
                os.unlink(entry.path)
        except OSError as e:
            log.warning("could not remove the stale upload %s: %s", entry.path, e)
    if entries:
        log.info("removed %d stale upload(s) (%d bytes) left in %s by an earlier run", len(entries), freed,
                 uploads_dir)
    return freed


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


def _ssl_context(certfile: Path | str | None, keyfile: Path | str | None) -> ssl.SSLContext | None:
    """A TLS server context from PEM files (stdlib defaults: TLS 1.2+, no compression); None without a cert."""
    if certfile is None and keyfile is None:
        return None
    if certfile is None:
        raise ValueError("--keyfile needs --certfile")
    ctx = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
    ctx.minimum_version = ssl.TLSVersion.TLSv1_2
    ctx.load_cert_chain(str(certfile), str(keyfile) if keyfile else None)
    return ctx


async def serve(config: ServerConfig, started: Callable[[Gateway], None] | None = None) -> None:
    """Run a server until cancelled (or SIGINT/SIGTERM when run by :func:`run_server`)."""
    async with Gateway(config) as gateway:
        if started is not None:
            started(gateway)
        await asyncio.Future()  # forever; cancellation unwinds through Gateway.stop


def release_big_buffers_to_os(threshold: int = 1 << 20) -> bool:
    """glibc: serve every allocation of ``threshold`` bytes or more from its own mmap, always.

    Why: glibc raises its mmap threshold after the first large free (up to 32 MiB), so later
    frames come from the heap, and a heap freed in the middle is not given back: on issue 12's
    probe the gateway kept 4.6 GiB after the client that caused it had gone. With a fixed
    threshold each freed frame returns to the OS at once (the outbox bound keeps the peak
    small; this keeps the valley low). A ``MALLOC_MMAP_THRESHOLD_`` in the environment wins.
    Returns whether it was applied.
    """
    if "MALLOC_MMAP_THRESHOLD_" in os.environ:
        return False
    try:
        libc = ctypes.CDLL(None)
        return bool(libc.mallopt(-3, threshold))   # -3: M_MMAP_THRESHOLD (malloc.h)
    except (OSError, AttributeError):              # not glibc (musl, macOS): nothing to tune
        return False


def run_server(host: str = "127.0.0.1", port: int = 8765, data_dir: str | Path | None = None,
               state_dir: str | Path = "state", token: str | None = None, limits: Limits | None = None,
               web_root: str | Path | None = None, *, config: str | Path | None = None,
               limit_overrides: Iterable[str] = (), engine_factory: str = DEFAULT_ENGINE,
               engine_kwargs: dict | None = None, worker_env: dict | None = None,
               allow_origins: Iterable[str] = (), certfile: str | Path | None = None,
               keyfile: str | Path | None = None, job_overrides: dict | None = None,
               job_engine_kwargs: dict | None = None) -> None:
    """Serve until SIGINT or SIGTERM (blocking). The entry point ``volserve serve`` calls.

    Args:
        host, port: where to listen (port 0: any free port, logged).
        data_dir: the folder ``volume.list``/``volume.open`` see; nothing outside it is
            readable. None: an empty ``STATE_DIR/data`` (synthetic volumes and uploads only).
        state_dir: uploads (and later the job store) live here; created if missing.
        token: if set, websocket clients must send ``?token=`` or ``Authorization: Bearer``
            (and ``/healthz`` shows details only with it).
        limits: server limits; default :meth:`Limits.load` of ``config`` and ``limit_overrides``.
        web_root: folder served over HTTP (default: the repository's client/web).
        config: TOML/JSON file with a ``[limits]`` table (used when ``limits`` is None).
        limit_overrides: ``"name=value"`` strings applied over the config file.
        engine_factory, engine_kwargs, worker_env: the render engine to run in the worker.
        allow_origins: browser origins allowed on ``/ws`` besides the server's own and loopback.
        certfile, keyfile: PEM files: serve https/wss (stdlib ssl).
        job_overrides: settings over the config file's ``[jobs]`` table (``{"workers": 2}``).
        job_engine_kwargs: job worker engine arguments (tests inject a synthetic evaluator).
    """
    release_big_buffers_to_os()
    state = Path(state_dir)
    if data_dir is None:
        data_dir = state / "data"
        data_dir.mkdir(parents=True, exist_ok=True)
    server_config = ServerConfig(host=host, port=port, data_dir=Path(data_dir), state_dir=state,
                          token=token, limits=limits or Limits.load(config, limit_overrides),
                          web_root=Path(web_root) if web_root else None, engine_factory=engine_factory,
                          engine_kwargs=dict(engine_kwargs or {}), worker_env=dict(worker_env or {}),
                          allow_origins=tuple(allow_origins), certfile=Path(certfile) if certfile else None,
                          keyfile=Path(keyfile) if keyfile else None,
                          jobs=JobsConfig.load(config, job_overrides), job_engine_kwargs=dict(job_engine_kwargs or {}))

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
