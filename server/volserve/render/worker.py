"""The render worker: a child process that owns the GL context, and its asyncio proxy.

DESIGN.md: the asyncio gateway never touches GL and never blocks; GL contexts are
owned by one thread of one process. So the engine lives in a child started with the
``spawn`` context (nothing GL-related is inherited), serving one request at a time
from a pipe. The parent side, :class:`RenderWorker`, sends a request, waits for the
reply in a dedicated thread, and hands it back to the event loop.

If the child dies (a driver crash, kill -9, the OOM killer) the proxy notices —
either because the pipe hits EOF during a request or because the process sentinel
fires while idle — starts a new child, and retries the in-flight render once. The
engine's caches die with the child, which is fine: every request carries the full
scene state (the gateway re-sends it), so a fresh engine renders the same image.

Wire format on the pipe (pickled tuples, parent -> child): ``(op, rid, arg)`` with op
in ``render, drop_scene, drop_volume, stats, info, stop``. Child -> parent:
``("ready", info)`` or ``("failed", message)`` once at start; then per request
``("frame", rid, header)`` followed by the payload via ``send_bytes`` (no pickling of
big buffers), ``("ok", rid, value)``, ``("value_error", rid, (message, path, type))``
or ``("error", rid, (message, traceback))``.
"""

from __future__ import annotations

import asyncio
import importlib
import itertools
import logging
import multiprocessing as mp
import os
import signal
import time
import traceback
from concurrent.futures import ThreadPoolExecutor
from multiprocessing.connection import Connection
from typing import Any

log = logging.getLogger("volserve.render.worker")

#: The product engine; tests inject a fake with ``engine_factory="module:Class"``.
DEFAULT_ENGINE = "volserve.render.engine:Engine"


class WorkerError(RuntimeError):
    """Base of the proxy's failures."""


class WorkerUnavailable(WorkerError):
    """The child could not be started (no GL, engine import failed, start timed out)."""


class WorkerCrashed(WorkerError):
    """The child died (or hung past the timeout) while serving a request."""


class EngineValueError(ValueError):
    """The engine refused the request's content (a ValueError in the child).

    ``path`` is the JSON pointer the engine gave (relative to the scene), if any.
    """

    def __init__(self, message: str, path: str | None = None, kind: str = "ValueError") -> None:
        super().__init__(message)
        self.path = path
        self.kind = kind


class EngineFailure(WorkerError):
    """An unexpected exception in the engine; ``child_traceback`` is for the log only."""

    def __init__(self, message: str, child_traceback: str) -> None:
        super().__init__(message)
        self.child_traceback = child_traceback


# -- child side --------------------------------------------------------------------------

def load_factory(spec: str) -> Any:
    """``"package.module:Name"`` -> the object (a class or a callable returning an engine)."""
    module, sep, name = spec.partition(":")
    if not sep or not module or not name:
        raise ValueError(f"engine factory must look like 'module:Class', got {spec!r}")
    obj: Any = importlib.import_module(module)
    for part in name.split("."):
        obj = getattr(obj, part)
    return obj


def _as_bytes(payload: Any) -> memoryview:
    mv = memoryview(payload)
    return mv if mv.format == "B" and mv.ndim == 1 else mv.cast("B")


def _child_main(conn: Connection, factory_spec: str, factory_kwargs: dict, env: dict[str, str]) -> None:
    """Entry point of the child process: build the engine, then serve requests until EOF or stop."""
    # Ctrl-C in a terminal signals the whole process group; the parent decides when we stop.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ.update(env)
    try:
        engine = load_factory(factory_spec)(**factory_kwargs)
        info = dict(engine.info())
    except BaseException as e:  # noqa: BLE001 - report anything, the parent logs it
        conn.send(("failed", f"{type(e).__name__}: {e}\n{traceback.format_exc()}"))
        return
    conn.send(("ready", info))
    while True:
        try:
            op, rid, arg = conn.recv()
        except (EOFError, OSError):
            return  # the parent is gone: nobody to render for
        if op == "stop":
            return
        try:
            if op == "render":
                header, payload = engine.render(arg)
                conn.send(("frame", rid, dict(header)))
                conn.send_bytes(_as_bytes(payload))
                continue
            if op == "drop_scene":
                value = engine.drop_scene(arg)
            elif op == "drop_volume":
                value = engine.drop_volume(arg)
            elif op == "stats":
                value = engine.stats()
            elif op == "info":
                value = engine.info()
            else:
                raise RuntimeError(f"unknown worker op {op!r}")
            conn.send(("ok", rid, value))
        except ValueError as e:
            conn.send(("value_error", rid, (str(e), getattr(e, "path", None), type(e).__name__)))
        except Exception as e:  # noqa: BLE001 - the parent turns it into an internal error
            conn.send(("error", rid, (f"{type(e).__name__}: {e}", traceback.format_exc())))


# -- parent side -------------------------------------------------------------------------

class RenderWorker:
    """Asyncio proxy of one render child process.

    Args:
        engine_factory: ``"module:Class"`` of the engine built in the child.
        engine_kwargs: keyword arguments for the factory (picklable).
        env: environment variables set in the child before the engine is built
            (``VOLSERVE_EGL_DEVICE``, ``LP_NUM_THREADS``...).
        start_timeout: seconds the child may take to build its engine (EGL start-up and
            imports take a few seconds on a cold machine).
        request_timeout: seconds one request may take before the child is considered
            hung, killed and restarted; a 4096² still on llvmpipe takes tens of seconds.

    Requests are served one at a time (the child has one GL thread); callers queue on
    an asyncio lock, and fairness between sessions is the gateway's scheduler's job.
    """

    def __init__(self, engine_factory: str = DEFAULT_ENGINE, engine_kwargs: dict | None = None, *,
                 env: dict[str, str] | None = None, start_timeout: float = 120.0,
                 request_timeout: float = 600.0) -> None:
        self.engine_factory = engine_factory
        self.engine_kwargs = dict(engine_kwargs or {})
        self.env = dict(env or {})
        self.start_timeout = start_timeout
        self.request_timeout = request_timeout
        #: GL strings of the running engine ({} until started).
        self.info: dict[str, Any] = {}
        #: how many times a child died and was replaced
        self.restarts = 0
        #: message of the last failed start, if the worker is unavailable
        self.last_error: str | None = None
        self._ctx = mp.get_context("spawn")
        self._proc: Any = None
        self._conn: Connection | None = None
        self._rids = itertools.count(1)
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="render-worker")
        self._lock: asyncio.Lock | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._closing = False
        self._watched: Any = None
        #: after a failed start, requests fail fast until this time (monotonic seconds)
        self._retry_after = 0.0

    # -- state -------------------------------------------------------------------
    @property
    def pid(self) -> int | None:
        """Process id of the current child (None when none runs)."""
        return self._proc.pid if self._proc is not None else None

    @property
    def alive(self) -> bool:
        return self._proc is not None and self._proc.is_alive()

    def _get_lock(self) -> asyncio.Lock:
        if self._lock is None:
            self._lock = asyncio.Lock()
            self._loop = asyncio.get_running_loop()
        return self._lock

    # -- lifecycle ---------------------------------------------------------------
    async def start(self) -> None:
        """Start the child (if not running) and wait until its engine is ready.

        Raises:
            WorkerUnavailable: the engine could not be built; the message says why.
        """
        async with self._get_lock():
            await self._ensure_started()

    #: seconds a failed start is remembered: on a machine without GL every frame would
    #: otherwise pay a full start attempt before failing
    START_BACKOFF_S = 5.0

    async def _ensure_started(self) -> None:
        if self._closing:
            raise WorkerUnavailable("render worker is shutting down")
        if self.alive:
            return
        if time.monotonic() < self._retry_after:
            raise WorkerUnavailable(f"render engine could not start: {self.last_error}")
        self._reap()
        loop = asyncio.get_running_loop()
        try:
            proc, conn, info = await loop.run_in_executor(self._executor, self._spawn)
        except WorkerUnavailable as e:
            self.last_error = self.last_error or str(e)
            self._retry_after = time.monotonic() + self.START_BACKOFF_S
            raise
        self._proc, self._conn, self.info = proc, conn, info
        self.last_error = None
        self._watch(proc)

    def _spawn(self) -> tuple[Any, Connection, dict]:
        """Blocking: start a child and wait for its ready message (runs in the executor)."""
        parent, child = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(target=_child_main, name="volserve-render",
                                 args=(child, self.engine_factory, self.engine_kwargs, self.env), daemon=True)
        proc.start()
        child.close()  # so that the child's death reads as EOF on our end
        deadline = time.monotonic() + self.start_timeout
        try:
            while not parent.poll(0.1):
                if not proc.is_alive():
                    raise WorkerUnavailable(f"render worker exited during start-up (code {proc.exitcode})")
                if time.monotonic() > deadline:
                    raise WorkerUnavailable(f"render worker did not start within {self.start_timeout:.0f} s")
            msg = parent.recv()
        except (EOFError, OSError) as e:
            self._kill(proc)
            parent.close()
            raise WorkerUnavailable(f"render worker exited during start-up: {e}") from None
        except WorkerUnavailable as e:
            self._kill(proc)
            parent.close()
            self.last_error = str(e)
            raise
        if msg[0] != "ready":
            self._kill(proc)
            parent.close()
            self.last_error = str(msg[1]).splitlines()[0]
            log.error("render engine %s failed to start:\n%s", self.engine_factory, msg[1])
            raise WorkerUnavailable(f"render engine could not start: {self.last_error}")
        log.info("render worker pid %s ready: %s", proc.pid, msg[1])
        return proc, parent, msg[1]

    def _watch(self, proc: Any) -> None:
        """Notice a child that dies while idle, so it is replaced before the next request needs it."""
        loop = self._loop or asyncio.get_running_loop()
        try:
            loop.add_reader(proc.sentinel, self._on_exit, proc)
            self._watched = proc
        except (NotImplementedError, RuntimeError):  # loops without add_reader: the next request notices
            self._watched = None

    def _unwatch(self, proc: Any) -> None:
        if self._watched is proc and self._loop is not None:
            try:
                self._loop.remove_reader(proc.sentinel)
            except (ValueError, OSError, RuntimeError):
                pass
            self._watched = None

    def _on_exit(self, proc: Any) -> None:
        self._unwatch(proc)
        if self._closing or proc is not self._proc:
            return
        if self._lock is not None and self._lock.locked():
            return  # a request (or a start) is under way: it sees the death and restarts the child itself
        log.warning("render worker pid %s exited (code %s) while idle; restarting", proc.pid, proc.exitcode)
        self._revive_task = asyncio.ensure_future(self._revive())

    async def _revive(self) -> None:
        try:
            async with self._get_lock():
                if not self.alive and not self._closing:
                    self.restarts += 1
                    await self._ensure_started()
        except WorkerError as e:
            log.error("render worker restart failed: %s", e)

    def _reap(self) -> None:
        """Forget the current child, killing it if it still runs."""
        proc, conn = self._proc, self._conn
        self._proc, self._conn = None, None
        if proc is not None:
            self._unwatch(proc)
            self._kill(proc)
        if conn is not None:
            conn.close()

    @staticmethod
    def _kill(proc: Any) -> None:
        if proc.is_alive():
            proc.kill()
        proc.join(timeout=5)

    async def close(self) -> None:
        """Stop the child (politely, then by force) and release the thread."""
        self._closing = True
        proc, conn = self._proc, self._conn
        self._proc, self._conn = None, None
        if proc is not None:
            self._unwatch(proc)

            def stop() -> None:
                try:
                    conn.send(("stop", 0, None))  # type: ignore[union-attr]
                except (OSError, ValueError):
                    pass
                proc.join(timeout=2)
                if proc.is_alive():
                    proc.kill()
                    proc.join(timeout=5)
                conn.close()  # type: ignore[union-attr]

            # Not the worker's own executor: it may still be busy with a hung request.
            await asyncio.get_running_loop().run_in_executor(None, stop)
        self._executor.shutdown(wait=False, cancel_futures=True)

    # -- requests ----------------------------------------------------------------
    async def render(self, request: dict) -> tuple[dict, bytes]:
        """Render one frame: (engine header, payload bytes).

        Raises:
            EngineValueError: the engine refused the scene content (message, path).
            EngineFailure: the engine raised something else (a bug; traceback logged).
            WorkerCrashed: the child died on this request and on its one retry.
            WorkerUnavailable: no child could be started.
        """
        return await self._call("render", request, retry=True)

    async def drop_scene(self, scene_id: str) -> None:
        """Let the engine free what it cached for a scene (best effort: a dead child has nothing cached)."""
        await self._best_effort("drop_scene", scene_id)

    async def drop_volume(self, key: str) -> None:
        await self._best_effort("drop_volume", key)

    async def stats(self) -> dict:
        return await self._call("stats", None, retry=False)

    async def _best_effort(self, op: str, arg: Any) -> None:
        if not self.alive:
            return  # a restarted engine starts empty: nothing to drop
        try:
            await self._call(op, arg, retry=False)
        except WorkerError as e:
            log.info("%s %r skipped: %s", op, arg, e)

    async def _call(self, op: str, arg: Any, retry: bool) -> Any:
        # Shielded so that a caller giving up (client gone) does not release the lock while
        # the pipe still carries its request: the next caller would read the stale reply.
        inner = asyncio.ensure_future(self._call_locked(op, arg, retry))
        inner.add_done_callback(lambda f: f.cancelled() or f.exception())
        return await asyncio.shield(inner)

    async def _call_locked(self, op: str, arg: Any, retry: bool) -> Any:
        loop = asyncio.get_running_loop()
        async with self._get_lock():
            attempts = 2 if retry else 1
            for attempt in range(1, attempts + 1):
                await self._ensure_started()
                proc, conn = self._proc, self._conn
                try:
                    reply, payload = await loop.run_in_executor(
                        self._executor, self._roundtrip, proc, conn, (op, next(self._rids), arg))
                except WorkerCrashed as e:
                    log.warning("render worker pid %s lost during %s (attempt %d/%d): %s",
                                proc.pid, op, attempt, attempts, e)
                    self._reap()
                    self.restarts += 1
                    if attempt == attempts:
                        # Leave a fresh child behind so the *next* request does not pay the start-up.
                        try:
                            await self._ensure_started()
                        except WorkerError as e2:
                            log.error("render worker restart failed: %s", e2)
                        raise
                    continue
                return self._unwrap(reply, payload)
        raise AssertionError("unreachable")

    def _roundtrip(self, proc: Any, conn: Connection, msg: tuple) -> tuple[tuple, bytes | None]:
        """Blocking: send one request and wait for its reply (runs in the executor)."""
        try:
            conn.send(msg)
            deadline = time.monotonic() + self.request_timeout
            while not conn.poll(0.2):
                if not proc.is_alive():
                    raise WorkerCrashed(f"render worker died (exit code {proc.exitcode})")
                if time.monotonic() > deadline:
                    raise WorkerCrashed(f"render worker hung for more than {self.request_timeout:.0f} s")
            reply = conn.recv()
            payload = conn.recv_bytes() if reply[0] == "frame" else None
        except (EOFError, OSError) as e:
            raise WorkerCrashed(f"render worker died ({type(e).__name__}; exit code {proc.exitcode})") from None
        if reply[1] != msg[1]:
            raise WorkerCrashed(f"render worker answered request {reply[1]} to request {msg[1]}")
        return reply, payload

    @staticmethod
    def _unwrap(reply: tuple, payload: bytes | None) -> Any:
        kind = reply[0]
        if kind == "frame":
            return reply[2], payload
        if kind == "ok":
            return reply[2]
        if kind == "value_error":
            message, path, typ = reply[2]
            raise EngineValueError(message, path, typ)
        if kind == "error":
            message, tb = reply[2]
            raise EngineFailure(message, tb)
        raise WorkerCrashed(f"render worker sent an unknown reply {kind!r}")
