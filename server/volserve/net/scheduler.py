"""Who renders next: fair sharing of one render worker by render time, progressive stills, adaptive quality.

Every session owns *lanes*: one :class:`StillLane` (queued ``scene.render`` calls) and one
:class:`FrameStream` per subscription. The :class:`FrameScheduler` feeds the one worker.

**Fair by render time, not by request** (issue 12 hole 5). Each session has an account of
the worker seconds it used (its *virtual time*, as in start-time fair queueing and Linux's
CFS). The next job is the ready one of the session with the least virtual time; a session
that was idle is brought up to the others' minimum less one slice, so idling banks no
credit but coming back puts it first (a session new to the rotation waits for at most the
job rendering). When N sessions all have work, each gets 1/N of the worker; a session
whose frames are cheap (a 256² stream) is served as soon as it has a frame due.

**Stills in parts** (issue 11 item 1, issue 12 hole 4). A still is not one job: it is sent
as *parts* of about ``part_ms`` each (``part = {job, budget_ms}`` in the request; the worker
draws bands of rows until the budget is spent, render/stills.py), so between two parts any
other session's frame, or this session's own interactive frame, can run. A still whose
requester is gone (the connection closed, the call was cancelled) or that new input made
stale (a frame stream's still when the scene changes) is abandoned: no further part is
sent and the worker is told to drop it (``drop_job``).

**Within a session** interactive frames go first; a still that has been passed over
``MAX_PASSES`` times in a row gets its turn, so a long drag cannot starve the session's own
screenshot.

**Frame streams.** A stream holds at most one *pending* request: the scene is "dirty" or
not. Its request is built when the scheduler takes it, from the scene's state at that
moment, so a newer scene.update replaces the older pending one (latest wins; counted in
``dropped``). It is only eligible while fewer than ``window`` frames are rendering or
unacknowledged, so a slow reader gets fresh frames when it is ready, not a backlog.

**Adaptive quality** (ParaView's LOD, trame's image-delivery settings). A stream marked
dirty with ``interactive=True`` renders coarse frames; ``still_delay`` seconds after the
last such mark one full-quality still follows. With a frame-time target (``target_s``,
``limits.frame_time_target_ms``) a :class:`Lod` per stream moves the coarse frames down a
quality ladder (render/workload.py: image scale first, then step) from the measured time of
the stream's frames and stills, so a drag runs near the target whatever the volume, image
size or machine; it never goes finer than the scene's own ``render.interactive``. A
stream's still asks the worker for a *preview* in its first part: when the still will not
fit one part, the worker renders a coarse frame first (sent at once as an interactive
frame), so opening a volume or editing the TF shows something within one part's time.

Nothing here awaits the network: delivery callbacks only enqueue. Time comes from a
:class:`Clock` (default: the event loop's), so tests drive it with a fake clock.
"""

from __future__ import annotations

import asyncio
import itertools
import logging
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Awaitable, Callable, Protocol

from ..render.workload import LADDER, Quality, quality, rung_cost, rung_for

log = logging.getLogger("volserve.net.scheduler")

RenderFn = Callable[[dict], Awaitable[tuple[dict, bytes]]]

#: Default seconds of worker time per still part (also the slice a returning session may run ahead).
PART_S = 0.05
#: Times a session's still may be passed over by its own interactive frames before it goes first.
MAX_PASSES = 4
#: Rungs the quality may improve by per frame (one rung = 2x cost every two rungs): no oscillation.
MAX_IMPROVE = 2
#: Virtual seconds charged for a job even if the clock did not move (keeps the rotation going).
MIN_CHARGE = 1e-6

INTERACTIVE, STILL = 0, 1


class Timer(Protocol):
    def cancel(self) -> None: ...


class Clock(Protocol):
    """Monotonic seconds and one-shot timers (the callback runs in the event loop's thread)."""

    def now(self) -> float: ...
    def call_later(self, delay: float, callback: Callable[[], None]) -> Timer: ...


class LoopClock:
    """The running event loop's monotonic clock: the product's :class:`Clock`."""

    def now(self) -> float:
        return asyncio.get_running_loop().time()

    def call_later(self, delay: float, callback: Callable[[], None]) -> Timer:
        return asyncio.get_running_loop().call_later(delay, callback)


@dataclass
class FrameJob:
    """One request for the worker and what to do with its outcome (both callbacks must not block)."""

    request: dict
    deliver: Callable[[dict, bytes], None]
    fail: Callable[[BaseException], None]


class Lane(Protocol):
    session_id: str

    def ready(self) -> int | None:
        """``INTERACTIVE`` or ``STILL`` if this lane has a job that may run now, else None. No side effects."""

    def take(self) -> FrameJob | None:
        """The next job if this lane has one that may run now; None otherwise. Must not block."""


@dataclass
class _Account:
    lanes: list = field(default_factory=list)
    #: worker seconds used (virtual time); see the module docstring
    vtime: float = 0.0
    #: times a still lane of this session was passed over for an interactive frame in a row
    passes: int = 0
    seconds: float = 0.0


_job_ids = itertools.count(1)


def new_job_id(session_id: str) -> str:
    return f"{session_id}-j{next(_job_ids)}"


class FrameScheduler:
    """Feeds one worker with jobs of the session that used the least render time (see the module docstring).

    Args:
        render: the worker's ``render(request) -> (header, payload)``.
        clock: time for charging sessions and the lanes' timers (default :class:`LoopClock`).
        part_s: worker seconds per still part.
        drop_job: ``drop_job(job_id)`` tells the worker to forget an abandoned still (best effort).
        target_s: frame-time target of interactive frames (0: the scenes' own interactive settings).
    """

    def __init__(self, render: RenderFn, clock: Clock | None = None, *, part_s: float = PART_S,
                 drop_job: Callable[[str], Awaitable[Any]] | None = None, target_s: float = 0.0) -> None:
        self._render = render
        self.clock: Clock = clock or LoopClock()
        self.part_s = part_s
        self.target_s = target_s
        self._drop_job = drop_job
        self._sessions: dict[str, _Account] = {}
        self._floor = 0.0
        self._wake = asyncio.Event()
        self._task: asyncio.Task | None = None
        self._drops: set[asyncio.Task] = set()
        #: jobs served per session id in the rotation, for tests; and in all
        self.served: dict[str, int] = {}
        self.total_served = 0
        #: jobs abandoned (stills dropped mid-way), for tests and stats
        self.abandoned = 0
        self.busy = False

    # -- lanes --------------------------------------------------------------------
    def add_lane(self, lane: Lane) -> None:
        acct = self._sessions.get(lane.session_id)
        if acct is None:
            # A session new to the rotation starts one slice ahead of everyone: it waits for at
            # most the job now rendering, not for one more job of everyone already served.
            acct = self._sessions[lane.session_id] = _Account(vtime=self._floor - self.part_s)
        acct.lanes.append(lane)
        self.wake()

    def remove_lane(self, lane: Lane) -> None:
        acct = self._sessions.get(lane.session_id)
        if acct and lane in acct.lanes:
            acct.lanes.remove(lane)
            if not acct.lanes:
                del self._sessions[lane.session_id]
                self.served.pop(lane.session_id, None)   # per-session counts live as long as the session

    def wake(self) -> None:
        """Some lane may have become ready."""
        self._wake.set()

    def abandon(self, job_id: str) -> None:
        """A still was given up mid-way: tell the worker to free it (in the background)."""
        self.abandoned += 1
        if self._drop_job is None:
            return
        try:
            task = asyncio.get_running_loop().create_task(self._drop(job_id))
        except RuntimeError:
            return
        self._drops.add(task)
        task.add_done_callback(self._drops.discard)

    async def _drop(self, job_id: str) -> None:
        try:
            assert self._drop_job is not None
            await self._drop_job(job_id)
        except Exception as e:  # noqa: BLE001 - best effort: a lost job is evicted by the worker anyway
            log.debug("drop_job %s: %s", job_id, e)

    def stats(self) -> dict:
        """For /healthz details: sessions in the rotation, jobs served and stills abandoned."""
        return {"sessions": len(self._sessions), "served": self.total_served, "abandoned": self.abandoned,
                "busy": self.busy, "part_ms": round(self.part_s * 1e3, 1), "target_ms": round(self.target_s * 1e3, 1)}

    def account(self, session_id: str) -> dict:
        """Virtual time and worker seconds of one session (tests, /healthz)."""
        a = self._sessions.get(session_id)
        return {} if a is None else {"vtime": a.vtime - self._floor, "seconds": a.seconds, "passes": a.passes}

    # -- choosing -------------------------------------------------------------------
    @staticmethod
    def _ready(lane: Lane) -> int | None:
        try:
            return lane.ready()
        except Exception:  # a broken lane must not stop everyone's frames
            log.exception("lane %r failed to say whether it is ready", lane)
            return None

    def _next_job(self) -> tuple[str, FrameJob] | None:
        while True:
            ready: list[tuple[str, _Account, list[tuple[int, Lane]]]] = []
            for sid, acct in self._sessions.items():
                lanes = [(p, lane) for lane in acct.lanes if (p := self._ready(lane)) is not None]
                if lanes:
                    ready.append((sid, acct, lanes))
            if not ready:
                return None
            floor = min(a.vtime for _, a, _ in ready)
            self._floor = max(self._floor, floor)
            for _, acct, _ in ready:     # an idle session banks no credit beyond one slice
                acct.vtime = max(acct.vtime, self._floor - self.part_s)
            sid, acct, lanes = min(ready, key=lambda r: r[1].vtime)   # first of equals: dict order
            lane = self._pick_lane(acct, lanes)
            try:
                job = lane.take()
            except Exception:
                log.exception("lane %r failed to produce a job", lane)
                job = None
            if job is None:
                continue   # it said ready but had nothing after all (e.g. its still's requester left)
            # The served lane goes to the back of its session's lanes; the session to the back of the dict.
            acct.lanes.remove(lane)
            acct.lanes.append(lane)
            self._sessions[sid] = self._sessions.pop(sid)
            self.served[sid] = self.served.get(sid, 0) + 1
            self.total_served += 1
            return sid, job

    def _pick_lane(self, acct: _Account, lanes: list[tuple[int, Lane]]) -> Lane:
        interactive = [lane for p, lane in lanes if p == INTERACTIVE]
        stills = [lane for p, lane in lanes if p != INTERACTIVE]
        if interactive and (not stills or acct.passes < MAX_PASSES):
            if stills:
                acct.passes += 1
            return interactive[0]
        acct.passes = 0
        return stills[0]

    # -- loop ---------------------------------------------------------------------
    def start(self) -> None:
        if self._task is None:
            self._task = asyncio.get_running_loop().create_task(self._run(), name="frame-scheduler")

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            try:
                await self._task
            except asyncio.CancelledError:
                pass
            self._task = None

    async def _run(self) -> None:
        while True:
            picked = self._next_job()
            if picked is None:
                # No await between _next_job and clear(): a wake() cannot slip in between.
                self._wake.clear()
                await self._wake.wait()
                continue
            sid, job = picked
            self.busy = True
            t0 = self.clock.now()
            try:
                header, payload = await self._render(job.request)
            except asyncio.CancelledError:
                job.fail(RuntimeError("server shutting down"))
                raise
            except BaseException as e:  # noqa: BLE001 - the lane maps it to a wire error
                self._charge(sid, t0)
                _safe(job.fail, e)
            else:
                self._charge(sid, t0)
                _safe(job.deliver, header, payload)
            finally:
                self.busy = False

    def _charge(self, sid: str, t0: float) -> None:
        spent = max(0.0, self.clock.now() - t0)
        acct = self._sessions.get(sid)
        if acct is not None:
            acct.vtime += max(spent, MIN_CHARGE)
            acct.seconds += spent


def frame_seconds(header: dict) -> float:
    """Worker seconds of one frame as its header reports them (render + read-back + encode)."""
    total = 0.0
    for k in ("render_ms", "readback_ms", "encode_ms"):
        v = header.get(k)
        if isinstance(v, (int, float)) and v > 0:
            total += float(v)
    return total / 1e3


def _safe(fn: Callable, *args: Any) -> None:
    try:
        fn(*args)
    except Exception:
        log.exception("frame delivery callback failed")


def _part_done(header: dict) -> bool:
    part = header.get("part")
    return not isinstance(part, dict) or part.get("done", True) is not False


class _Still:
    """A still in progress: its request (fixed when it started), job id and parts sent."""

    def __init__(self, session_id: str, request: dict, budget_s: float, preview: bool = False) -> None:
        self.id = new_job_id(session_id)
        self.request = request
        self.budget_ms = round(budget_s * 1e3, 3)
        self.preview = preview
        self.parts = 0
        self.rows_done = 0

    def part_request(self) -> dict:
        self.parts += 1
        part: dict[str, Any] = {"job": self.id, "budget_ms": self.budget_ms}
        if self.preview and self.parts == 1:
            part["preview"] = True
        return {**self.request, "part": part}

    def progress(self, header: dict) -> None:
        part = header.get("part")
        if isinstance(part, dict):
            self.rows_done = int(part.get("rows_done", self.rows_done))


class StillLane:
    """A session's queued ``scene.render`` calls, served in order and in parts; each resolves a future."""

    def __init__(self, session_id: str, scheduler: FrameScheduler, *, writable: Callable[[], bool] | None = None,
                 wait_writable: Callable[[], Awaitable[None]] | None = None) -> None:
        self.session_id = session_id
        self._scheduler = scheduler
        self._queue: deque[tuple[dict, asyncio.Future]] = deque()
        self._current: tuple[_Still, asyncio.Future] | None = None
        self._in_flight = False
        # The connection's outbox: while it is over its bound (a client not reading) no still of
        # it renders - the frames would only pile up - and the lane is woken when it drains.
        self._writable = writable
        self._wait_writable = wait_writable
        self._waiter: asyncio.Task | None = None

    def _blocked(self) -> bool:
        if self._writable is None or self._writable():
            return False
        if self._wait_writable is not None and (self._waiter is None or self._waiter.done()):
            self._waiter = asyncio.get_running_loop().create_task(self._wake_when_writable())
        return True

    async def _wake_when_writable(self) -> None:
        assert self._wait_writable is not None
        await self._wait_writable()
        self._scheduler.wake()

    def __len__(self) -> int:
        return len(self._queue) + (1 if self._current is not None else 0)

    def submit(self, request: dict) -> asyncio.Future:
        """Queue a request (built now: a still shows the scene as it was when asked for)."""
        fut: asyncio.Future = asyncio.get_running_loop().create_future()
        self._queue.append((request, fut))
        self._scheduler.wake()
        return fut

    def _drop_current_if_gone(self) -> None:
        if self._current is not None and self._current[1].done() and not self._in_flight:
            still, _ = self._current
            self._current = None
            if still.parts:
                self._scheduler.abandon(still.id)   # the caller went away mid-still

    def ready(self) -> int | None:
        if self._in_flight:
            return None
        self._drop_current_if_gone()
        if self._current is not None or any(not f.done() for _, f in self._queue):
            return None if self._blocked() else STILL
        return None

    def take(self) -> FrameJob | None:
        if self._in_flight:
            return None
        self._drop_current_if_gone()
        while self._current is None and self._queue:
            request, fut = self._queue.popleft()
            if not fut.done():  # a cancelled caller (connection closed): skip the work
                self._current = (_Still(self.session_id, request, self._scheduler.part_s), fut)
        if self._current is None:
            return None
        still, fut = self._current
        self._in_flight = True
        return FrameJob(still.part_request(), deliver=lambda h, p: self._delivered(still, fut, h, p),
                        fail=lambda e: self._failed(still, fut, e))

    def _delivered(self, still: _Still, fut: asyncio.Future, header: dict, payload: bytes) -> None:
        self._in_flight = False
        if _part_done(header):
            if self._current is not None and self._current[0] is still:
                self._current = None
            if not fut.done():
                fut.set_result((header, payload))
        else:
            still.progress(header)
            if fut.done():     # the requester left while this part rendered
                if self._current is not None and self._current[0] is still:
                    self._current = None
                self._scheduler.abandon(still.id)
        self._scheduler.wake()

    def _failed(self, still: _Still, fut: asyncio.Future, exc: BaseException) -> None:
        self._in_flight = False
        if self._current is not None and self._current[0] is still:
            self._current = None
        if still.parts > 1:
            self._scheduler.abandon(still.id)
        if not fut.done():
            fut.set_exception(exc)
        self._scheduler.wake()

    def cancel_all(self) -> None:
        if self._waiter is not None:
            self._waiter.cancel()
        while self._queue:
            _, fut = self._queue.popleft()
            fut.cancel()
        if self._current is not None:
            still, fut = self._current
            fut.cancel()
            if not self._in_flight:
                self._current = None
                if still.parts:
                    self._scheduler.abandon(still.id)


class Lod:
    """The quality ladder rung of a stream's interactive frames, from the measured times of its frames.

    ``full_s`` estimates what a full-quality frame (the still) takes; a frame at rung ``k`` that
    took ``t`` seconds says ``t / cost(k)``, a still says its own time. The rung chosen is the
    finest whose cost fits ``target_s``, never finer than the scene's own interactive settings
    (``base``, the client's choice) and improving by at most ``MAX_IMPROVE`` rungs per frame.
    """

    def __init__(self, target_s: float) -> None:
        self.target_s = target_s
        self.rung: int | None = None
        self.full_s: float | None = None

    def choose(self, base: int) -> Quality | None:
        """The rung for the next interactive frame; None: the scene's own settings (rung ``base``)."""
        rung = base
        if self.full_s is not None and self.full_s > 0:
            rung = max(base, rung_for(self.target_s / self.full_s))
            if self.rung is not None:
                rung = max(rung, self.rung - MAX_IMPROVE)
        self.rung = min(rung, LADDER)
        return None if self.rung <= base else quality(self.rung)

    def observe(self, rung: int | None, seconds: float) -> None:
        if seconds <= 0:
            return
        full = seconds / (rung_cost(rung) if rung is not None else 1.0)
        self.full_s = full if self.full_s is None else 0.5 * self.full_s + 0.5 * full


class FrameStream:
    """Flow-controlled frames of one subscription (see the module docstring).

    Args:
        build: ``build(interactive, lod) -> (engine request, header fields)``, called when the
            scheduler takes the job, so it sees the latest scene state; for an interactive frame
            with a frame-time target ``lod`` is the stream's :class:`Lod`, whose rung the build
            applies (``fields["lod"]`` says which); otherwise None.
        send: ``send(header, payload)`` enqueues one frame for the client.
        on_error: ``on_error(exception, header fields)`` reports a failed frame.
        window: frames rendering or unacknowledged at most (limits.frames_in_flight).
        still_delay: seconds without interactive updates before a still follows.
        preview: ask the worker for a coarse preview in a still's first part when the still will
            not fit one part (render/stills.py), so opening a volume or a TF edit shows a frame at once.
        size: the requested (width, height), for limit checks when the scene changes.
    """

    def __init__(self, session_id: str, subscription: str, scheduler: FrameScheduler, *,
                 build: Callable[[bool, "Lod | None"], tuple[dict, dict]], send: Callable[[dict, bytes], None],
                 on_error: Callable[[BaseException, dict], None], window: int,
                 still_delay: float = 0.3, preview: bool = False, size: tuple[int, int] = (0, 0)) -> None:
        self.session_id = session_id
        self.subscription = subscription
        self._scheduler = scheduler
        self._build = build
        self._send = send
        self._on_error = on_error
        self.window = window
        #: the requested frame size (the still's; interactive frames are smaller)
        self.width, self.height = size
        self.still_delay = still_delay
        self.preview = preview
        self.lod: Lod | None = Lod(scheduler.target_s) if scheduler.target_s > 0 else None
        self.dirty = True            # the first frame is due at once
        self.want_interactive = False
        self.rendering = False
        self.unacked: deque[int] = deque()
        self.seq = 0                 # last seq handed out
        self.dropped = 0             # pending states superseded before they were rendered
        self.delivered = 0
        self.closed = False
        self._still_timer: Timer | None = None
        self._last_quality_interactive = False
        self._rendering_interactive = False
        # The still is due but an interactive frame is still queued or rendering: show that
        # one first and refine after it. Converting it into a still instead would make
        # every frame a still once the worker is busier than still_delay (a feedback loop:
        # stills are slower, so the next update also waits past still_delay).
        self._still_after_frame = False
        #: the still in progress (parts sent, more to come), with its header fields
        self._still: tuple[_Still, dict] | None = None
        self._still_stale = False

    # -- events from the session ----------------------------------------------------
    def mark_dirty(self, interactive: bool) -> None:
        """The scene changed: one frame of the latest state is due (replacing a pending one)."""
        if self.closed:
            return
        if self.dirty:
            self.dropped += 1
        self.dirty = True
        self.want_interactive = interactive
        self._still_after_frame = False
        self._abandon_still()      # new input makes a still in progress stale
        if interactive:
            self._arm_still_timer()
        else:
            self._cancel_still_timer()
        self._scheduler.wake()

    def request_still(self) -> None:
        """The user stopped interacting: refine now if the last frame was coarse."""
        if self.closed:
            return
        self._cancel_still_timer()
        if self.dirty:
            self.want_interactive = False
        elif self.rendering and self._rendering_interactive:
            # The drag's interactive frame is still rendering: refine after it (the last frame
            # delivered may be an older still, so the check below would see nothing to refine).
            self._still_after_frame = True
        elif self._last_quality_interactive and self._still is None:
            self.dirty = True
            self.want_interactive = False
        self._scheduler.wake()

    def ack(self, seq: int) -> None:
        """Frames up to and including ``seq`` arrived; the window opens."""
        while self.unacked and self.unacked[0] <= seq:
            self.unacked.popleft()
        self._scheduler.wake()

    def close(self) -> None:
        self.closed = True
        self._cancel_still_timer()
        self._abandon_still()
        self._scheduler.remove_lane(self)

    @property
    def in_flight(self) -> int:
        return len(self.unacked) + (1 if self.rendering else 0)

    def _abandon_still(self) -> None:
        if self._still is None:
            return
        still, _ = self._still
        self._still = None
        if self.rendering and not self._rendering_interactive:
            self._still_stale = True   # its part is rendering: the delivery drops it
        self._scheduler.abandon(still.id)

    # -- scheduler side ----------------------------------------------------------------
    def ready(self) -> int | None:
        if self.closed or self.rendering:
            return None
        if self._still is not None:
            return STILL if len(self.unacked) < self.window else None
        if not self.dirty or self.in_flight >= self.window:
            return None
        return INTERACTIVE if self.want_interactive else STILL

    def take(self) -> FrameJob | None:
        if self.ready() is None:
            return None
        if self._still is not None:   # the next part of the still in progress
            still, fields = self._still
            self.rendering = True
            self._rendering_interactive = False
            return FrameJob(still.part_request(), deliver=lambda h, p: self._part_delivered(still, fields, h, p),
                            fail=lambda e: self._part_failed(still, fields, e))
        interactive = self.want_interactive
        self.dirty = False
        try:
            request, fields = self._build(interactive, self.lod if interactive else None)
        except Exception as e:  # scene deleted under us, etc.: report, do not retry until the next change
            self._on_error(e, {})
            return None
        self.rendering = True
        self._rendering_interactive = interactive
        fields = {**fields, "quality": "interactive" if interactive else "still"}
        if interactive:
            # A still's seq is given when it is sent (a preview may go out before it).
            self.seq += 1
            fields["seq"] = self.seq
            rung = fields.get("lod", {}).get("rung") if isinstance(fields.get("lod"), dict) else None
            return FrameJob(request, deliver=lambda h, p: self._delivered(fields, True, h, p, rung),
                            fail=lambda e: self._failed(fields, e))
        # A preview only where the person sees no recent frame of this view: not after a drag,
        # whose last coarse frame is on screen until the still arrives.
        still = _Still(self.session_id, request, self._scheduler.part_s,
                       preview=self.preview and not self._last_quality_interactive)
        self._still = (still, fields)
        self._still_stale = False
        return FrameJob(still.part_request(), deliver=lambda h, p: self._part_delivered(still, fields, h, p),
                        fail=lambda e: self._part_failed(still, fields, e))

    def _part_delivered(self, still: _Still, fields: dict, header: dict, payload: bytes) -> None:
        current = self._still is not None and self._still[0] is still
        if _part_done(header):
            if current:
                self._still = None
            if not current or self._still_stale:
                self.rendering = False
                self._still_stale = False
                self._scheduler.wake()
                return   # abandoned while its last part rendered: a newer frame is due instead
            self._delivered(fields, False, header, payload, None)
            return
        self.rendering = False
        if current and not self.closed:
            still.progress(header)
            if payload and header.get("preview"):
                self._send_preview(fields, header, payload)
        # (not current: _abandon_still already told the worker to drop it)
        self._still_stale = False
        self._scheduler.wake()

    def _send_preview(self, fields: dict, header: dict, payload: bytes) -> None:
        """The coarse frame the worker made in a still's first part: sent as an interactive frame."""
        if self.lod is not None and isinstance(header.get("lod"), dict):
            self.lod.observe(header["lod"].get("rung"), frame_seconds(header))
        self.seq += 1
        self.unacked.append(self.seq)
        self.delivered += 1
        head = {k: v for k, v in header.items() if k not in ("part", "preview")}
        self._send({"type": "frame", "subscription": self.subscription, **head, **fields, "seq": self.seq,
                    "quality": "interactive", "dropped": self.dropped}, payload)

    def _part_failed(self, still: _Still, fields: dict, exc: BaseException) -> None:
        current = self._still is not None and self._still[0] is still
        if current:
            self._still = None
        if not current or self._still_stale:
            self.rendering = False
            self._still_stale = False
            self._scheduler.wake()
            return
        self._failed(fields, exc)

    def _stamp(self, fields: dict) -> dict:
        if "seq" not in fields:
            self.seq += 1
            fields = {**fields, "seq": self.seq}
        return fields

    def _delivered(self, fields: dict, interactive: bool, header: dict, payload: bytes,
                   rung: int | None = None) -> None:
        self.rendering = False
        if self.closed:
            return
        fields = self._stamp(fields)
        if self.lod is not None:
            self.lod.observe(rung if interactive else None, frame_seconds(header))
        self.unacked.append(fields["seq"])
        self.delivered += 1
        self._last_quality_interactive = interactive
        self._send({"type": "frame", "subscription": self.subscription, **header, **fields,
                    "dropped": self.dropped}, payload)
        if self._still_after_frame and not self.dirty:
            self._still_after_frame = False
            self.dirty = True
            self.want_interactive = False
        self._scheduler.wake()

    def _failed(self, fields: dict, exc: BaseException) -> None:
        self.rendering = False
        if not self.closed:
            self._on_error(exc, self._stamp(fields))
        self._scheduler.wake()

    # -- adaptive quality --------------------------------------------------------------
    def _arm_still_timer(self) -> None:
        self._cancel_still_timer()
        self._still_timer = self._scheduler.clock.call_later(self.still_delay, self._still_due)

    def _cancel_still_timer(self) -> None:
        if self._still_timer is not None:
            self._still_timer.cancel()
            self._still_timer = None

    def _still_due(self) -> None:
        self._still_timer = None
        if self.closed:
            return
        if (self.dirty and self.want_interactive) or (self.rendering and self._rendering_interactive):
            self._still_after_frame = True
            return
        if self._still is not None:
            return
        if self.dirty or self._last_quality_interactive:
            self.dirty = True
            self.want_interactive = False
            self._scheduler.wake()
