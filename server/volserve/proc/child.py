"""The child side of a supervised process: build an engine, then serve its operations.

Any engine works: an object whose public methods are the ops (``render``, ``describe``,
``search``...). Optional attributes declare how it wants to be served:

* ``concurrency``: ``int`` (threads of the main lane, default 1) or ``{lane: threads}``.
  The ``main`` lane always includes the thread that built the engine, so an engine that
  made a GL context in its constructor keeps it current for its main-lane ops.
* ``op_lanes``: ``{op: lane}`` for ops that run elsewhere (``{"describe": "io"}``: a slow
  file read does not hold up frames).
* ``warm()``: run on the main lane right after the child says ready, before its first request
  (which queues meanwhile): compiles and first-use costs paid at start.

An op that wants to report progress or check for cancellation is marked
:func:`with_request`; it then receives ``request=`` (a :class:`Request`)::

    @with_request
    def search(self, params, *, request):
        for i in range(steps):
            request.check_cancelled()          # raises Cancelled: answered as ("cancelled", rid)
            ...
            request.progress(i + 1, steps)     # ("event", rid, {...}) to the parent

A reader thread takes messages off the pipe, so a cancel reaches a running op's flag
at once; lane threads run the calls in arrival order per lane.
"""

from __future__ import annotations

import importlib
import logging
import os
import queue
import signal
import threading
import time
import traceback
from multiprocessing.connection import Connection
from typing import Any, Callable

from . import wire
from .errors import Cancelled

log = logging.getLogger("volserve.proc.child")


def with_request(fn: Callable) -> Callable:
    """Mark an engine op as taking ``request=`` (events and the cancel flag)."""
    fn.takes_request = True  # type: ignore[attr-defined]
    return fn


def load_factory(spec: str) -> Any:
    """``"package.module:Name"`` -> the object (a class or a callable returning an engine)."""
    module, sep, name = spec.partition(":")
    if not sep or not module or not name:
        raise ValueError(f"engine factory must look like 'module:Class', got {spec!r}")
    obj: Any = importlib.import_module(module)
    for part in name.split("."):
        obj = getattr(obj, part)
    return obj


def engine_lanes(engine: Any) -> tuple[dict[str, int], dict[str, str]]:
    """The lanes (name -> threads) and op -> lane map an engine declares; always a ``main`` lane."""
    conc = getattr(engine, "concurrency", 1)
    lanes = {wire.MAIN_LANE: int(conc)} if isinstance(conc, int) else {str(k): int(v) for k, v in dict(conc).items()}
    lanes.setdefault(wire.MAIN_LANE, 1)
    op_lanes = {str(k): str(v) for k, v in dict(getattr(engine, "op_lanes", {}) or {}).items()}
    bad = [lane for lane, n in lanes.items() if n < 1] + [lane for lane in op_lanes.values() if lane not in lanes]
    if bad:
        raise ValueError(f"engine lanes {lanes} / op_lanes {op_lanes}: unknown or empty lane {bad[0]!r}")
    return lanes, op_lanes


def _buffer(obj: Any) -> memoryview | None:
    """A byte view of ``obj`` when it is a buffer (bytes, bytearray, memoryview, numpy array)."""
    if isinstance(obj, (str, int, float, dict, list, tuple)) or obj is None:
        return None
    try:
        mv = memoryview(obj)
    except TypeError:
        return None
    return mv if mv.format == "B" and mv.ndim == 1 and mv.contiguous else mv.cast("B") if mv.contiguous else None


class Request:
    """One call as the op sees it: its id, its cancel flag, and a way to send events."""

    def __init__(self, server: "ChildServer", rid: int, op: str, args: tuple) -> None:
        self.rid = rid
        self.op = op
        self.args = args
        self._server = server
        self._cancel = threading.Event()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def check_cancelled(self) -> None:
        """Raise :class:`Cancelled` if the parent cancelled this request (call between steps)."""
        if self._cancel.is_set():
            raise Cancelled(f"request {self.rid} ({self.op}) cancelled")

    def emit(self, payload: Any) -> None:
        """Send ``("event", rid, payload)``; the parent hands it to the request's callback or iterator."""
        self._server.send((wire.EVENT, self.rid, payload))

    def progress(self, done: float, total: float | None = None, **fields: Any) -> None:
        self.emit({"kind": "progress", "done": done, "total": total, **fields})

    def log(self, message: str, level: str = "info") -> None:
        self.emit({"kind": "log", "level": level, "message": message})


class ChildServer:
    """Serves one engine's ops from one pipe until ``stop`` or EOF."""

    def __init__(self, conn: Connection, engine: Any, lanes: dict[str, int], op_lanes: dict[str, str]) -> None:
        self.conn = conn
        self.engine = engine
        self.lanes = lanes
        self.op_lanes = op_lanes
        self._send_lock = threading.Lock()
        self._queues: dict[str, queue.SimpleQueue] = {lane: queue.SimpleQueue() for lane in lanes}
        self._requests: dict[int, Request] = {}
        self._requests_lock = threading.Lock()

    # -- sending (any thread) ------------------------------------------------------------
    def send(self, msg: tuple, payload: memoryview | None = None) -> None:
        with self._send_lock:  # a message and its payload stay together
            self.conn.send(msg)
            if payload is not None:
                self.conn.send_bytes(payload)

    # -- the loop ----------------------------------------------------------------------------
    def serve(self) -> None:
        """Run the main lane on this thread, the other lanes on their own; return on stop."""
        threads = []
        for lane, n in self.lanes.items():
            for i in range(n - (1 if lane == wire.MAIN_LANE else 0)):
                t = threading.Thread(target=self._lane, args=(lane,), name=f"lane-{lane}-{i}", daemon=True)
                t.start()
                threads.append(t)
        threading.Thread(target=self._read, name="pipe-reader", daemon=True).start()
        self._warm()
        self._lane(wire.MAIN_LANE)
        for t in threads:  # stop: let the other lanes finish what they run (the parent kills if it hangs)
            t.join()

    def _warm(self) -> None:
        """The engine's optional ``warm()`` on the main lane before its first request (which queues
        meanwhile): compiles and first-use costs paid at start, not by the first person. A failure
        is logged, never fatal: the requests would pay the same costs themselves."""
        warm = getattr(self.engine, "warm", None)
        if not callable(warm):
            return
        try:
            warm()
        except Exception:  # noqa: BLE001 - the engine still serves; its first request redoes the work
            log.warning("engine warm-up failed:\n%s", traceback.format_exc())

    def _read(self) -> None:
        while True:
            try:
                msg = self.conn.recv()
            except (EOFError, OSError):
                # The parent is gone: there is nobody to answer, and an op may be stuck in a
                # system call, so leave now rather than wait for the lanes.
                os._exit(0)
            kind = msg[0]
            if kind == wire.CALL:
                _, rid, op, args = msg
                req = Request(self, rid, op, tuple(args))
                with self._requests_lock:
                    self._requests[rid] = req
                self._queues[self.op_lanes.get(op, wire.MAIN_LANE)].put(req)
            elif kind == wire.CANCEL:
                with self._requests_lock:
                    req = self._requests.get(msg[1])
                if req is not None:
                    req._cancel.set()
            elif kind == wire.STOP:
                for lane, n in self.lanes.items():
                    for _ in range(n):
                        self._queues[lane].put(None)
                return

    def _lane(self, lane: str) -> None:
        q = self._queues[lane]
        while True:
            req = q.get()
            if req is None:
                return
            try:
                self._run(req)
            finally:
                with self._requests_lock:
                    self._requests.pop(req.rid, None)

    def _run(self, req: Request) -> None:
        rid = req.rid
        if req.cancelled:  # cancelled while it queued here: never started
            self.send((wire.CANCELLED, rid))
            return
        try:
            if req.op == "ping":
                value: Any = {"pid": os.getpid(), "time": time.time()}
            else:
                fn = getattr(self.engine, req.op, None) if not req.op.startswith("_") else None
                if not callable(fn):
                    raise RuntimeError(f"unknown worker op {req.op!r}")
                value = fn(*req.args, request=req) if getattr(fn, "takes_request", False) else fn(*req.args)
            if isinstance(value, tuple) and len(value) == 2 and (buf := _buffer(value[1])) is not None:
                self.send((wire.OK_BYTES, rid, value[0]), buf)  # big buffers travel unpickled
            else:
                self.send((wire.OK, rid, value))
        except Cancelled:
            self.send((wire.CANCELLED, rid))
        except ValueError as e:
            self._send_error(wire.VALUE_ERROR, rid, (str(e), getattr(e, "path", None), type(e).__name__))
        except Exception as e:  # noqa: BLE001 - the parent turns it into an internal error
            self._send_error(wire.ERROR, rid, (f"{type(e).__name__}: {e}", traceback.format_exc(), type(e).__name__))

    def _send_error(self, kind: str, rid: int, detail: tuple) -> None:
        try:
            self.send((kind, rid, detail))
        except Exception:  # noqa: BLE001 - e.g. an unpicklable path: still answer
            self.send((wire.ERROR, rid, (str(detail[0]), traceback.format_exc(), "Exception")))


def child_main(conn: Connection, factory_spec: str, factory_kwargs: dict, env: dict[str, str]) -> None:
    """Entry point of the child process: build the engine, say ready, serve until stop or EOF."""
    # Ctrl-C in a terminal signals the whole process group; the parent decides when we stop.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ.update(env)
    try:
        engine = load_factory(factory_spec)(**factory_kwargs)
        lanes, op_lanes = engine_lanes(engine)
        info = dict(engine.info()) if callable(getattr(engine, "info", None)) else {}
    except BaseException as e:  # noqa: BLE001 - report anything, the parent logs it
        conn.send((wire.FAILED, f"{type(e).__name__}: {e}\n{traceback.format_exc()}"))
        return
    conn.send((wire.READY, info, {"lanes": lanes, "op_lanes": op_lanes, "pid": os.getpid()}))
    ChildServer(conn, engine, lanes, op_lanes).serve()
