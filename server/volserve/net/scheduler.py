"""Who renders next: fair sharing of one render worker between sessions, and frame-stream flow control.

Every session owns *lanes*: one :class:`StillLane` (queued ``render`` calls) and one
:class:`FrameStream` per subscription. The :class:`FrameScheduler` asks sessions in
round-robin order, and within a session its lanes in round-robin order, for the next
job; a session with a queue of big stills therefore delays another session's frame by
at most one still, never by the whole queue.

A frame stream holds at most one *pending* request: the scene is "dirty" or not. Its
request is built when the scheduler takes it, from the scene's state at that moment,
so a newer scene.update simply replaces the older pending one (latest wins; the
superseded one is counted in ``dropped``). The stream is only eligible while fewer
than ``window`` frames are rendering or sent-but-unacknowledged (websockets'
``asyncio/messages.py`` high-water mark idea): a slow reader gets fresh frames when it
is ready, not a backlog of stale ones, and costs the shared GPU nothing meanwhile.

Adaptive quality: a stream marked dirty with ``interactive=True`` renders coarse
frames; ``still_delay`` seconds after the last such mark, one full-quality still
follows (the "refine when the user stops dragging" behaviour of ParaView's LOD).

Nothing here awaits the network: delivery callbacks only enqueue, so one slow client
can never stall the loop that feeds everyone's frames.

Time comes from a :class:`Clock` (default: the event loop's), so tests drive the still
timer and the interaction interval with a fake clock instead of sleeping.
"""

from __future__ import annotations

import asyncio
import logging
from collections import OrderedDict, deque
from dataclasses import dataclass
from typing import Any, Awaitable, Callable, Protocol

log = logging.getLogger("volserve.net.scheduler")

RenderFn = Callable[[dict], Awaitable[tuple[dict, bytes]]]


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

    def take(self) -> FrameJob | None:
        """The next job if this lane has one that may run now; None otherwise. Must not block."""


class FrameScheduler:
    """Feeds one worker with jobs taken round-robin over sessions, then over each session's lanes.

    Args:
        render: the worker's ``render(request) -> (header, payload)``.
        clock: time for the lanes' timers (default :class:`LoopClock`).
    """

    def __init__(self, render: RenderFn, clock: Clock | None = None) -> None:
        self._render = render
        self.clock: Clock = clock or LoopClock()
        self._sessions: OrderedDict[str, list[Lane]] = OrderedDict()
        self._wake = asyncio.Event()
        self._task: asyncio.Task | None = None
        #: jobs served per session id, for tests and /healthz
        self.served: dict[str, int] = {}
        self.busy = False

    # -- lanes --------------------------------------------------------------------
    def add_lane(self, lane: Lane) -> None:
        if lane.session_id not in self._sessions:
            # A session never served yet goes before those served: it waits for at most the
            # job now rendering, not for one more job of everyone already in the rotation.
            self._sessions[lane.session_id] = []
            self._sessions.move_to_end(lane.session_id, last=False)
        self._sessions[lane.session_id].append(lane)
        self.wake()

    def remove_lane(self, lane: Lane) -> None:
        lanes = self._sessions.get(lane.session_id)
        if lanes and lane in lanes:
            lanes.remove(lane)
            if not lanes:
                del self._sessions[lane.session_id]

    def wake(self) -> None:
        """Some lane may have become ready."""
        self._wake.set()

    def _next_job(self) -> FrameJob | None:
        for sid in list(self._sessions):
            lanes = self._sessions[sid]
            for lane in list(lanes):
                try:
                    job = lane.take()
                except Exception:  # a broken lane must not stop everyone's frames
                    log.exception("lane %r failed to produce a job", lane)
                    job = None
                if job is not None:
                    # Served lane and session go to the back: round-robin at both levels.
                    lanes.remove(lane)
                    lanes.append(lane)
                    self._sessions.move_to_end(sid)
                    self.served[sid] = self.served.get(sid, 0) + 1
                    return job
        return None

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
            job = self._next_job()
            if job is None:
                # No await between _next_job and clear(): a wake() cannot slip in between.
                self._wake.clear()
                await self._wake.wait()
                continue
            self.busy = True
            try:
                header, payload = await self._render(job.request)
            except asyncio.CancelledError:
                job.fail(RuntimeError("server shutting down"))
                raise
            except BaseException as e:  # noqa: BLE001 - the lane maps it to a wire error
                _safe(job.fail, e)
            else:
                _safe(job.deliver, header, payload)
            finally:
                self.busy = False


def _safe(fn: Callable, *args: Any) -> None:
    try:
        fn(*args)
    except Exception:
        log.exception("frame delivery callback failed")


class StillLane:
    """A session's queued ``render`` calls, served in order; each resolves a future."""

    def __init__(self, session_id: str, scheduler: FrameScheduler) -> None:
        self.session_id = session_id
        self._scheduler = scheduler
        self._queue: deque[tuple[dict, asyncio.Future]] = deque()

    def __len__(self) -> int:
        return len(self._queue)

    def submit(self, request: dict) -> asyncio.Future:
        """Queue a request (built now: a still shows the scene as it was when asked for)."""
        fut: asyncio.Future = asyncio.get_running_loop().create_future()
        self._queue.append((request, fut))
        self._scheduler.wake()
        return fut

    def take(self) -> FrameJob | None:
        while self._queue:
            request, fut = self._queue.popleft()
            if fut.done():  # the caller went away (connection closed): skip the work
                continue
            return FrameJob(request, deliver=lambda h, p, f=fut: f.done() or f.set_result((h, p)),
                            fail=lambda e, f=fut: f.done() or f.set_exception(e))
        return None

    def cancel_all(self) -> None:
        while self._queue:
            _, fut = self._queue.popleft()
            fut.cancel()


class FrameStream:
    """Flow-controlled frames of one subscription (see the module docstring).

    Args:
        build: ``build(interactive) -> (engine request, header fields)``, called when
            the scheduler takes the job, so it sees the latest scene state.
        send: ``send(header, payload)`` enqueues one frame for the client.
        on_error: ``on_error(exception, header fields)`` reports a failed frame.
        window: frames rendering or unacknowledged at most (limits.frames_in_flight).
        still_delay: seconds without interactive updates before a still follows.
    """

    def __init__(self, session_id: str, subscription: str, scheduler: FrameScheduler, *,
                 build: Callable[[bool], tuple[dict, dict]], send: Callable[[dict, bytes], None],
                 on_error: Callable[[BaseException, dict], None], window: int,
                 still_delay: float = 0.3) -> None:
        self.session_id = session_id
        self.subscription = subscription
        self._scheduler = scheduler
        self._build = build
        self._send = send
        self._on_error = on_error
        self.window = window
        self.still_delay = still_delay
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
        elif self._last_quality_interactive:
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
        self._scheduler.remove_lane(self)

    @property
    def in_flight(self) -> int:
        return len(self.unacked) + (1 if self.rendering else 0)

    # -- scheduler side ----------------------------------------------------------------
    def take(self) -> FrameJob | None:
        if self.closed or not self.dirty or self.in_flight >= self.window:
            return None
        interactive = self.want_interactive
        self.dirty = False
        try:
            request, fields = self._build(interactive)
        except Exception as e:  # scene deleted under us, etc.: report, do not retry until the next change
            self._on_error(e, {})
            return None
        self.rendering = True
        self._rendering_interactive = interactive
        self.seq += 1
        seq = self.seq
        fields = {**fields, "seq": seq, "quality": "interactive" if interactive else "still"}
        return FrameJob(request,
                        deliver=lambda h, p: self._delivered(fields, interactive, h, p),
                        fail=lambda e: self._failed(fields, e))

    def _delivered(self, fields: dict, interactive: bool, header: dict, payload: bytes) -> None:
        self.rendering = False
        if self.closed:
            return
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
            self._on_error(exc, fields)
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
        if self.dirty or self._last_quality_interactive:
            self.dirty = True
            self.want_interactive = False
            self._scheduler.wake()
