"""The parent side: one supervised child process and the requests it serves.

DESIGN.md: the asyncio gateway never touches GL and never blocks; GL contexts (and long
jobs) live in child processes. A :class:`Supervisor` owns one child at a time:

* **spawn** with the ``spawn`` context (nothing GL-related is inherited), wait for its
  ``ready`` message (``start_timeout``);
* **health**: ``alive`` is true only while a child is ready; :meth:`health` says more;
* **restart**: a child that exits — idle or busy, for whatever reason — is replaced at
  once; the in-flight requests that allow it are retried on the new child. Failed
  *starts* back off exponentially (:class:`~.backoff.Backoff`) and requests fail fast
  with the reason meanwhile, instead of each paying for a doomed start;
* **requests**: :meth:`submit` returns a :class:`Call` — await it for the answer, iterate
  it (or pass ``on_event``) for its events; :meth:`cancel` cancels one; each has a
  timeout past which the child is considered hung and killed;
* **concurrency**: the child declares lanes (``{"main": 1, "io": 1}``) and which op runs
  in which; the parent keeps the queue and sends a lane no more requests than it has
  threads, so a timeout measures running time, not queueing, and a request that never
  left the queue survives a crash untouched.

Death is noticed by the reader thread hitting EOF on the pipe, then ``join`` — never by
polling ``is_alive()``, which can still say True for a moment after the pipe closed (the
cause of a killed idle worker sometimes never being replaced).

No thread pool is used: each child has one reader and one writer thread, and starts run
in a thread of their own, so a stuck child cannot exhaust anything the gateway shares.
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import multiprocessing as mp
import queue
import threading
import time
from collections import defaultdict, deque
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from multiprocessing.reduction import ForkingPickler
from typing import Any, AsyncIterator, Callable

from . import wire
from .backoff import Backoff
from .child import child_main
from .errors import (Cancelled, EngineFailure, EngineValueError, RequestTimeout, WorkerCrashed, WorkerError,
                     WorkerUnavailable)

log = logging.getLogger("volserve.proc")

#: Events kept for a Call nobody iterates yet; older ones are dropped (progress supersedes progress).
EVENT_BUFFER = 1000

_DEFAULT: Any = object()


@dataclass(frozen=True)
class ChildSpec:
    """What to run in the child: ``factory`` is ``"module:Class"`` (built with ``kwargs``, after ``env`` is set)."""

    factory: str
    kwargs: dict = field(default_factory=dict)
    env: dict = field(default_factory=dict)
    #: for process names and messages ("render", "jobs")
    name: str = "worker"


class Call:
    """One request: ``await call`` for its answer, ``async for event in call`` for its events.

    Cancelling the task that awaits it cancels the request too (the child is told).
    """

    def __init__(self, supervisor: "Supervisor", rid: int, op: str, args: tuple, timeout: float | None,
                 retries: int, on_event: Callable[[Any], None] | None) -> None:
        self.rid = rid
        self.op = op
        self.args = args
        self.timeout = timeout
        #: crashes of the child this request may still survive (it is re-sent to the next child)
        self.retries = retries
        self.attempts = 0
        self.lane: str | None = None
        self.cancel_requested = False
        self._sup = supervisor
        self._on_event = on_event
        self._events: deque | None = None if on_event is not None else deque(maxlen=EVENT_BUFFER)
        self._future: asyncio.Future = asyncio.get_running_loop().create_future()
        self._wakeup = asyncio.Event()
        self._timer: asyncio.TimerHandle | None = None
        self._child: _Child | None = None
        self._future.add_done_callback(self._done)

    def __await__(self):
        return self._future.__await__()

    def done(self) -> bool:
        return self._future.done()

    def cancel(self) -> bool:
        """Ask for this request to be cancelled (see :meth:`Supervisor.cancel`)."""
        return self._sup.cancel(self.rid)

    def __aiter__(self) -> AsyncIterator[Any]:
        return self._iterate()

    async def _iterate(self) -> AsyncIterator[Any]:
        if self._events is None:
            raise RuntimeError("this call delivers its events to on_event")
        while True:
            while self._events:
                yield self._events.popleft()
            if self._future.done():
                return
            self._wakeup.clear()
            await self._wakeup.wait()

    # -- supervisor side ------------------------------------------------------------------
    def _event(self, payload: Any) -> None:
        if self._on_event is not None:
            try:
                self._on_event(payload)
            except Exception:  # noqa: BLE001 - a broken callback must not break the pipe
                log.exception("event callback of request %s (%s) failed", self.rid, self.op)
        else:
            assert self._events is not None
            self._events.append(payload)
            self._wakeup.set()

    def _resolve(self, value: Any = None, error: BaseException | None = None) -> None:
        self._stop_timer()
        if self._future.done():
            return
        if error is not None:
            self._future.set_exception(error)
        else:
            self._future.set_result(value)

    def _stop_timer(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    def _done(self, fut: asyncio.Future) -> None:
        self._wakeup.set()
        if fut.cancelled():
            self._sup._caller_gave_up(self)
        else:
            fut.exception()  # retrieved: a dropped best-effort call must not log "never retrieved"


class _Child:
    """One child process, its pipe, and the two threads that pump it."""

    def __init__(self, sup: "Supervisor", proc: Any, conn: Connection, loop: asyncio.AbstractEventLoop) -> None:
        self.proc = proc
        self.conn = conn
        self.pid: int = proc.pid
        self.loop = loop
        self.ready: asyncio.Future = loop.create_future()
        self.ready.add_done_callback(lambda f: f.cancelled() or f.exception())  # a start given up on: no warning
        self.ready_at: float | None = None
        #: set by the reader thread once the process is reaped (the only thread that reaps it)
        self.exited = threading.Event()
        self._sup = sup
        self._out: queue.SimpleQueue = queue.SimpleQueue()
        threading.Thread(target=self._read, name=f"{sup.spec.name}-{self.pid}-reader", daemon=True).start()
        threading.Thread(target=self._write, name=f"{sup.spec.name}-{self.pid}-writer", daemon=True).start()

    @staticmethod
    def spawn_process(sup: "Supervisor") -> tuple[Any, Connection]:
        """Blocking (runs in a thread of its own): start the process; it says ready later."""
        parent, child = sup._ctx.Pipe(duplex=True)
        proc = sup._ctx.Process(target=child_main, name=f"volserve-{sup.spec.name}",
                                args=(child, sup.spec.factory, dict(sup.spec.kwargs), dict(sup.spec.env)),
                                daemon=True)
        try:
            proc.start()
        finally:
            child.close()  # so that the child's death reads as EOF on our end
        return proc, parent

    def send(self, data: bytes) -> None:
        """Queue one pickled message (the writer thread sends it: a full pipe never blocks the loop)."""
        self._out.put(data)

    def kill(self) -> None:
        if self.exited.is_set():
            return  # reaped: its pid may belong to someone else by now
        try:
            self.proc.kill()
        except (OSError, ValueError, AttributeError):
            pass

    def stop(self, grace_s: float) -> None:
        """Blocking: ask the child to stop, wait ``grace_s``, then kill it; returns once it is reaped."""
        self.send(ForkingPickler.dumps((wire.STOP,)))
        if not self.exited.wait(grace_s):
            self.kill()
            self.exited.wait(10)

    def _post(self, fn: Callable, *args: Any) -> None:
        try:
            self.loop.call_soon_threadsafe(fn, *args)
        except RuntimeError:  # the loop is closed: nobody is waiting any more
            pass

    def _read(self) -> None:
        try:
            while True:
                msg = self.conn.recv()
                payload = self.conn.recv_bytes() if msg[0] == wire.OK_BYTES else None
                self._post(self._sup._on_message, self, msg, payload)
        except (EOFError, OSError):
            pass
        except Exception:  # noqa: BLE001 - an unreadable message: treat the child as lost
            log.exception("%s worker pid %s sent an unreadable message; killing it", self._sup.spec.name, self.pid)
            self.kill()
        # EOF: the child closed its end, i.e. it is exiting. join() reaps it for certain.
        self._reap()
        self.exited.set()
        self._out.put(None)  # the writer stops; only this thread closes the pipe (no close under a blocked read)
        try:
            self.conn.close()
        except OSError:
            pass
        self._post(self._sup._on_exit, self, self.proc.exitcode)

    def _reap(self) -> None:
        self.proc.join(5)
        # multiprocessing's own housekeeping (Process.start polls every child) may have taken
        # the exit status a moment before it records it: give it that moment before killing.
        for _ in range(100):
            if self.proc.exitcode is not None:
                return
            time.sleep(0.01)
        self.kill()
        self.proc.join(5)

    def _write(self) -> None:
        while True:
            data = self._out.get()
            if data is None:
                break
            try:
                self.conn.send_bytes(data)
            except (OSError, ValueError):
                return  # the child is gone: the reader reports it


def _in_thread(loop: asyncio.AbstractEventLoop, fn: Callable[[], Any], name: str) -> asyncio.Future:
    """Run ``fn`` in a new daemon thread; the future resolves on ``loop``."""
    fut = loop.create_future()

    def settle(value: Any, error: BaseException | None) -> None:
        if not fut.done():
            fut.set_exception(error) if error is not None else fut.set_result(value)

    def target() -> None:
        try:
            value, error = fn(), None
        except BaseException as e:  # noqa: BLE001 - handed to the awaiting task
            value, error = None, e
        try:
            loop.call_soon_threadsafe(settle, value, error)
        except RuntimeError:
            pass

    threading.Thread(target=target, name=name, daemon=True).start()
    return fut


class Supervisor:
    """One supervised child process serving requests; see the module docstring.

    Args:
        spec: the engine to build in the child.
        start_timeout: seconds a child may take to become ready (EGL and imports take a
            few seconds on a cold machine).
        request_timeout: default seconds one request may run before the child is
            considered hung, killed and restarted (None: no limit).
        backoff: waits between failed starts.
        stop_grace_s: seconds :meth:`close` waits for the child to stop before killing it.
    """

    def __init__(self, spec: ChildSpec, *, start_timeout: float = 120.0, request_timeout: float | None = 600.0,
                 backoff: Backoff = Backoff(), stop_grace_s: float = 2.0) -> None:
        self.spec = spec
        self.start_timeout = start_timeout
        self.request_timeout = request_timeout
        self.backoff = backoff
        self.stop_grace_s = stop_grace_s
        #: what the running engine's info() said ({} until a child is ready)
        self.info: dict[str, Any] = {}
        #: how many times a ready child died (or was killed) and was replaced
        self.restarts = 0
        #: why the last start failed (None once a child is ready)
        self.last_error: str | None = None
        #: lanes and op -> lane of the running engine
        self.lanes: dict[str, int] = {}
        self.op_lanes: dict[str, str] = {}
        self._ctx = mp.get_context("spawn")
        self._loop: asyncio.AbstractEventLoop | None = None
        self._rids = itertools.count(1)
        self._child: _Child | None = None
        self._pending: deque[Call] = deque()
        self._in_flight: dict[int, Call] = {}
        self._busy: dict[str, int] = defaultdict(int)
        self._failed_starts = 0
        self._next_start_at: float | None = None
        self._starter: asyncio.Task | None = None
        self._attempt: asyncio.Future | None = None
        self._closing = False

    # -- state ---------------------------------------------------------------------------
    @property
    def pid(self) -> int | None:
        """Process id of the current child (None when none runs)."""
        return self._child.pid if self._child is not None else None

    @property
    def alive(self) -> bool:
        """A child is ready to serve (not merely running)."""
        return self._child is not None and self._child.ready_at is not None and not self._closing

    @property
    def state(self) -> str:
        if self._closing:
            return "closed"
        if self.alive:
            return "ready"
        if self._next_start_at is not None:
            return "backoff"
        starting = self._child is not None or (self._starter is not None and not self._starter.done())
        return "starting" if starting else "stopped"

    def health(self) -> dict[str, Any]:
        """A JSON-ready snapshot: state, pid, restarts, last error, queue and lanes."""
        now = time.monotonic()
        child = self._child
        return {"state": self.state, "pid": self.pid, "restarts": self.restarts, "last_error": self.last_error,
                "failed_starts": self._failed_starts,
                "next_start_in_s": round(max(0.0, self._next_start_at - now), 3) if self._next_start_at else None,
                "uptime_s": round(now - child.ready_at, 3) if child is not None and child.ready_at else None,
                "in_flight": len(self._in_flight), "queued": len(self._pending), "lanes": dict(self.lanes)}

    def _bind(self) -> asyncio.AbstractEventLoop:
        loop = asyncio.get_running_loop()
        if self._loop is None:
            self._loop = loop
        elif self._loop is not loop:
            raise RuntimeError(f"{self.spec.name} supervisor is bound to another event loop")
        return loop

    # -- lifecycle -------------------------------------------------------------------------
    async def start(self) -> None:
        """Start the child (if none runs) and wait until it is ready.

        Raises:
            WorkerUnavailable: this start attempt failed (the message says why); the
                supervisor keeps trying in the background, with backoff.
        """
        self._bind()
        if self._closing:
            raise WorkerUnavailable(f"{self.spec.name} worker is shutting down")
        if self.alive:
            return
        while not self.alive:
            if self._closing:
                raise WorkerUnavailable(f"{self.spec.name} worker is shutting down")
            attempt = self._attempt
            if attempt is not None and not attempt.done():
                try:
                    await asyncio.shield(attempt)
                except WorkerUnavailable as e:
                    raise WorkerUnavailable(f"{self.spec.name} engine could not start: {e}") from None
                except asyncio.CancelledError:
                    if attempt.cancelled():  # the supervisor closed under us, not our caller
                        raise WorkerUnavailable(f"{self.spec.name} worker is shutting down") from None
                    raise
                continue
            if self._failed_starts:
                raise WorkerUnavailable(f"{self.spec.name} engine could not start: {self.last_error}")
            self._ensure_started()
            await asyncio.sleep(0.01)  # the starter task begins its attempt

    def _ensure_started(self) -> None:
        if self._closing or self._child is not None or (self._starter is not None and not self._starter.done()):
            return
        self._starter = asyncio.ensure_future(self._start_loop())

    async def _start_loop(self) -> None:
        loop = asyncio.get_running_loop()
        while not self._closing:
            delay = self.backoff.delay(self._failed_starts)
            if delay:
                self._next_start_at = time.monotonic() + delay
                await asyncio.sleep(delay)
            self._next_start_at = None
            self._attempt = loop.create_future()
            self._attempt.add_done_callback(lambda f: f.cancelled() or f.exception())
            try:
                await self._start_once(loop)
            except WorkerUnavailable as e:
                self._failed_starts += 1
                self.last_error = str(e)
                self._fail_pending(WorkerUnavailable(f"{self.spec.name} engine could not start: {e}"))
                self._attempt.set_exception(e)
                log.error("%s worker start failed (%d in a row; next try in %.1f s): %s", self.spec.name,
                          self._failed_starts, self.backoff.delay(self._failed_starts), e)
                continue
            except asyncio.CancelledError:
                self._attempt.cancel()
                raise
            self._attempt.set_result(None)
            return

    async def _start_once(self, loop: asyncio.AbstractEventLoop) -> None:
        t0 = time.monotonic()
        try:
            proc, conn = await _in_thread(loop, lambda: _Child.spawn_process(self), f"{self.spec.name}-spawn")
        except Exception as e:  # noqa: BLE001 - fork failures, resource limits
            raise WorkerUnavailable(f"cannot spawn the {self.spec.name} worker: {type(e).__name__}: {e}") from None
        child = _Child(self, proc, conn, loop)
        if self._closing:
            child.kill()
            raise WorkerUnavailable(f"{self.spec.name} worker is shutting down")
        self._child = child
        try:
            info, meta = await asyncio.wait_for(asyncio.shield(child.ready), self.start_timeout)
        except asyncio.TimeoutError:
            child.kill()
            self._child = None
            raise WorkerUnavailable(f"{self.spec.name} worker did not start within {self.start_timeout:.0f} s") from None
        except WorkerUnavailable:
            child.kill()
            self._child = None
            raise
        except asyncio.CancelledError:
            child.kill()
            self._child = None
            raise
        if child is not self._child:  # died between its ready message and here
            raise WorkerUnavailable(f"{self.spec.name} worker exited right after start-up")
        child.ready_at = time.monotonic()
        self.info, self.lanes, self.op_lanes = dict(info), dict(meta["lanes"]), dict(meta["op_lanes"])
        self._failed_starts = 0
        self.last_error = None
        log.info("%s worker pid %s ready in %.2f s: %s", self.spec.name, child.pid, child.ready_at - t0, info)
        self._pump()

    async def close(self) -> None:
        """Stop the child (politely, then by force); pending and running requests fail."""
        if self._closing:
            return
        self._closing = True
        if self._starter is not None and not self._starter.done():
            self._starter.cancel()
        err = WorkerUnavailable(f"{self.spec.name} worker is shutting down")
        self._fail_pending(err)
        for call in list(self._in_flight.values()):
            call._resolve(error=err)
        self._in_flight.clear()
        child, self._child = self._child, None
        if child is not None and self._loop is not None:
            await _in_thread(self._loop, lambda: child.stop(self.stop_grace_s), f"{self.spec.name}-stop")

    # -- requests --------------------------------------------------------------------------
    def submit(self, op: str, *args: Any, timeout: float | None = _DEFAULT, retries: int = 0,
               on_event: Callable[[Any], None] | None = None) -> Call:
        """Queue ``engine.<op>(*args)``; returns the :class:`Call` at once.

        Args:
            timeout: seconds it may run in the child before the child is killed
                (default ``request_timeout``; None: no limit). Queueing time does not count.
            retries: how many child crashes it may survive (re-sent to the next child).
                Never retried after its own timeout: it would hang again.
            on_event: called on the event loop with each event payload; without it the
                events are buffered for ``async for``.
        """
        self._bind()
        call = Call(self, next(self._rids), op, args, self.request_timeout if timeout is _DEFAULT else timeout,
                    retries, on_event)
        if self._closing:
            call._resolve(error=WorkerUnavailable(f"{self.spec.name} worker is shutting down"))
        elif not self.alive and self._failed_starts:
            # The last start failed: say why now rather than make the request wait for the next try.
            call._resolve(error=WorkerUnavailable(f"{self.spec.name} engine could not start: {self.last_error}"))
        else:
            self._pending.append(call)
            self._ensure_started()
            self._pump()
        return call

    async def call(self, op: str, *args: Any, **kw: Any) -> Any:
        """``await submit(op, *args, **kw)``."""
        return await self.submit(op, *args, **kw)

    def cancel(self, rid: int) -> bool:
        """Cancel request ``rid``: a queued one resolves with :class:`Cancelled` at once; a running
        one when the child acknowledges (its op checks the flag between steps) or answers.

        Returns False when there is no such unfinished request.
        """
        for call in self._pending:
            if call.rid == rid and not call.done():
                self._pending.remove(call)
                call._resolve(error=Cancelled(f"request {rid} ({call.op}) cancelled before it started"))
                return True
        call = self._in_flight.get(rid)
        if call is None or call.done() or call.cancel_requested:
            return False
        call.cancel_requested = True
        if call._child is not None:
            call._child.send(ForkingPickler.dumps((wire.CANCEL, rid)))
        return True

    def _caller_gave_up(self, call: Call) -> None:
        # The awaiting task was cancelled (a client went away): stop the work too.
        if call.rid in self._in_flight and not call.cancel_requested:
            call.cancel_requested = True
            if call._child is not None:
                call._child.send(ForkingPickler.dumps((wire.CANCEL, call.rid)))

    def _fail_pending(self, error: WorkerError) -> None:
        pending, self._pending = self._pending, deque()
        for call in pending:
            call._resolve(error=error)

    def _pump(self) -> None:
        """Send queued requests to lanes with a free thread, in order per lane."""
        child = self._child
        if child is None or child.ready_at is None or self._closing:
            return
        waiting: deque[Call] = deque()
        while self._pending:
            call = self._pending.popleft()
            if call.done():
                continue  # cancelled while it queued
            lane = self.op_lanes.get(call.op, wire.MAIN_LANE)
            if self._busy[lane] >= self.lanes.get(lane, 1):
                waiting.append(call)
                continue
            try:
                data = ForkingPickler.dumps((wire.CALL, call.rid, call.op, call.args))
            except Exception as e:  # noqa: BLE001 - an unpicklable argument is the caller's bug
                call._resolve(error=EngineFailure(f"cannot send {call.op}: {type(e).__name__}: {e}", "",
                                                  type(e).__name__))
                continue
            self._busy[lane] += 1
            call.lane, call._child = lane, child
            call.attempts += 1
            self._in_flight[call.rid] = call
            if call.timeout is not None:
                call._timer = asyncio.get_running_loop().call_later(call.timeout, self._on_timeout, call, child)
            child.send(data)
        self._pending = waiting

    def _on_timeout(self, call: Call, child: _Child) -> None:
        call._timer = None
        if self._in_flight.get(call.rid) is not call or child is not self._child:
            return
        log.error("%s worker pid %s: %s (request %s) ran past %.1f s; killing the worker", self.spec.name,
                  child.pid, call.op, call.rid, call.timeout)
        call._resolve(error=RequestTimeout(
            f"{call.op} ran past its timeout of {call.timeout:g} s; the {self.spec.name} worker was killed "
            "and restarted", call.timeout))  # type: ignore[arg-type]
        child.kill()  # the reader sees EOF; _on_exit restarts and retries the others

    # -- from the reader thread (on the loop) ----------------------------------------------
    def _on_message(self, child: _Child, msg: tuple, payload: bytes | None) -> None:
        kind = msg[0]
        if kind == wire.READY:
            if not child.ready.done():
                child.ready.set_result((msg[1], msg[2]))
            return
        if kind == wire.FAILED:
            first = str(msg[1]).splitlines()[0] if msg[1] else "unknown error"
            log.error("%s engine %s failed to start:\n%s", self.spec.name, self.spec.factory, msg[1])
            if not child.ready.done():
                child.ready.set_exception(WorkerUnavailable(first))
            return
        if child is not self._child:
            return  # a late message from a child we already gave up on
        rid = msg[1]
        if kind == wire.EVENT:
            call = self._in_flight.get(rid)
            if call is not None and not call.done():
                call._event(msg[2])
            return
        if kind not in wire.FINAL:
            log.error("%s worker sent an unknown message %r", self.spec.name, kind)
            return
        call = self._in_flight.pop(rid, None)
        if call is None:
            return
        self._busy[call.lane or wire.MAIN_LANE] -= 1
        if call.cancel_requested:
            call._resolve(error=Cancelled(f"request {rid} ({call.op}) cancelled"))
        elif kind == wire.OK:
            call._resolve(msg[2])
        elif kind == wire.OK_BYTES:
            call._resolve((msg[2], payload))
        elif kind == wire.VALUE_ERROR:
            message, path, typ = msg[2]
            call._resolve(error=EngineValueError(message, path, typ))
        elif kind == wire.ERROR:
            message, tb, typ = msg[2]
            call._resolve(error=EngineFailure(message, tb, typ))
        else:  # CANCELLED without our asking: the engine gave up by itself
            call._resolve(error=Cancelled(f"request {rid} ({call.op}) cancelled by the worker"))
        self._pump()

    def _on_exit(self, child: _Child, exitcode: int | None) -> None:
        if not child.ready.done():
            child.ready.set_exception(WorkerUnavailable(
                f"{self.spec.name} worker exited during start-up (exit code {exitcode})"))
        if child is not self._child:
            return
        self._child = None
        if child.ready_at is None:
            return  # died while starting: the start loop counts it and tries again
        victims = sorted(self._in_flight.values(), key=lambda c: c.rid)
        self._in_flight.clear()
        self._busy.clear()
        if self._closing:
            return
        self.restarts += 1
        log.warning("%s worker pid %s exited (code %s) with %d request(s) in flight; restarting",
                    self.spec.name, child.pid, exitcode, len(victims))
        retry: list[Call] = []
        for call in victims:
            call._stop_timer()
            if call.done():
                continue  # timed out (the cause of this exit) or the caller gave up
            if call.cancel_requested:
                call._resolve(error=Cancelled(f"request {call.rid} ({call.op}) cancelled"))
            elif call.retries > 0:
                call.retries -= 1
                retry.append(call)
            else:
                call._resolve(error=WorkerCrashed(
                    f"{self.spec.name} worker died (exit code {exitcode}) during {call.op}"))
        self._pending.extendleft(reversed(retry))
        self._ensure_started()
