"""FrameScheduler fairness, FrameStream flow control and adaptive quality — with a fake clock.

No test here sleeps: time moves only through :class:`FakeClock.advance` and a render
finishes only when the test says so (:class:`ManualRender`), so the assertions are about
order and counts and hold on a loaded machine.
"""

from __future__ import annotations

import asyncio

from fake_clock import FakeClock, ManualRender, settle

from volserve.net.scheduler import FrameScheduler, FrameStream, StillLane

STILL_DELAY = 0.3


class Rig:
    """One scheduler on a fake clock with a manual render, and helpers to make streams."""

    def __init__(self) -> None:
        self.clock = FakeClock()
        self.render = ManualRender()
        self.scheduler = FrameScheduler(self.render, clock=self.clock)
        self.errors: list[tuple[BaseException, dict]] = []

    def stream(self, session: str = "s1", sub: str = "f1", window: int = 2) -> tuple[FrameStream, list[dict]]:
        sent: list[dict] = []
        stream = FrameStream(session, sub, self.scheduler,
                             build=lambda inter: ({"sub": sub, "interactive": inter}, {}),
                             send=lambda h, p: sent.append(h),
                             on_error=lambda e, f: self.errors.append((e, f)),
                             window=window, still_delay=STILL_DELAY)
        self.scheduler.add_lane(stream)
        return stream, sent

    async def finish_all(self) -> int:
        """Finish renders until none is waiting; how many were finished."""
        n = 0
        await settle()
        while self.render.waiting:
            self.render.finish()
            n += 1
            await settle()
        return n


def run(coro_fn):
    async def main():
        rig = Rig()
        rig.scheduler.start()
        try:
            return await coro_fn(rig)
        finally:
            await rig.scheduler.stop()
    return asyncio.run(main())


def qualities(sent: list[dict]) -> list[str]:
    return [h["quality"] for h in sent]


def test_first_frame_is_a_still_and_nothing_follows_without_a_change():
    async def go(rig: Rig):
        stream, sent = rig.stream()
        assert await rig.finish_all() == 1
        rig.clock.advance(10 * STILL_DELAY)
        assert await rig.finish_all() == 0
        return sent
    sent = run(go)
    assert qualities(sent) == ["still"] and sent[0]["seq"] == 1


def test_still_follows_interaction_exactly_after_still_delay():
    async def go(rig: Rig):
        stream, sent = rig.stream()
        await rig.finish_all()
        stream.ack(1)
        stream.mark_dirty(interactive=True)
        assert await rig.finish_all() == 1
        rig.clock.advance(STILL_DELAY - 0.01)
        assert await rig.finish_all() == 0             # not yet
        stream.ack(sent[-1]["seq"])
        rig.clock.advance(0.01)
        assert await rig.finish_all() == 1             # now, once
        rig.clock.advance(10 * STILL_DELAY)
        assert await rig.finish_all() == 0
        return sent
    assert qualities(run(go)) == ["still", "interactive", "still"]


def test_each_interactive_mark_restarts_the_still_timer():
    async def go(rig: Rig):
        stream, sent = rig.stream(window=8)
        await rig.finish_all()
        for _ in range(5):                              # a drag: one update every 0.2 s
            stream.mark_dirty(interactive=True)
            await rig.finish_all()
            rig.clock.advance(0.2)
            await rig.finish_all()
        rig.clock.advance(STILL_DELAY)
        await rig.finish_all()
        return sent
    assert qualities(run(go)) == ["still"] + ["interactive"] * 5 + ["still"]


def test_interacting_false_asks_for_the_still_at_once():
    async def go(rig: Rig):
        stream, sent = rig.stream()
        await rig.finish_all()
        stream.mark_dirty(interactive=True)
        await rig.finish_all()
        stream.ack(sent[-1]["seq"])
        stream.request_still()
        await rig.finish_all()
        assert rig.clock.pending == 0                  # the timer went with it
        rig.clock.advance(10 * STILL_DELAY)
        await rig.finish_all()
        return sent
    assert qualities(run(go)) == ["still", "interactive", "still"]


def test_slow_worker_keeps_interactive_frames_interactive_then_one_still():
    """A render slower than still_delay must not turn the pending drag frame into a still."""
    async def go(rig: Rig):
        stream, sent = rig.stream()
        await rig.finish_all()
        stream.ack(1)
        stream.mark_dirty(interactive=True)            # start of a drag: frame 2 starts rendering
        await settle()
        assert len(rig.render.waiting) == 1
        stream.mark_dirty(interactive=True)            # queued behind it
        rig.clock.advance(STILL_DELAY + 0.1)           # the still timer fires while frame 2 renders
        await rig.finish_all()                         # frames 2 and 3 (the pending one), window 2
        assert qualities(sent) == ["still", "interactive", "interactive"]
        for h in sent:
            stream.ack(h["seq"])
        await rig.finish_all()
        rig.clock.advance(10 * STILL_DELAY)
        await rig.finish_all()
        return sent
    q = qualities(run(go))
    assert q == ["still", "interactive", "interactive", "still"], q


def test_window_bounds_unacknowledged_frames_and_counts_drops():
    async def go(rig: Rig):
        stream, sent = rig.stream(window=2)
        for _ in range(20):
            stream.mark_dirty(interactive=False)
            await rig.finish_all()
        n_before_ack = len(sent)
        stream.ack(sent[-1]["seq"])
        await rig.finish_all()
        return n_before_ack, sent, stream
    n, sent, stream = run(go)
    assert n == 2, "at most `window` frames without an ack"
    assert len(sent) == 3                              # the window opened: one frame of the latest state
    assert stream.dropped == 20 - 2 and sent[-1]["dropped"] == stream.dropped
    assert [h["seq"] for h in sent] == [1, 2, 3]


def test_round_robin_a_queue_of_stills_delays_another_session_by_one():
    async def go(rig: Rig):
        stills = StillLane("a", rig.scheduler)
        rig.scheduler.add_lane(stills)
        futs = [stills.submit({"sub": f"a{i}"}) for i in range(3)]
        await settle()                                 # a0 is rendering
        stream, sent = rig.stream(session="b", sub="b")
        await rig.finish_all()
        await asyncio.gather(*futs)
        return [r["sub"] for r in rig.render.requests]
    assert run(go) == ["a0", "b", "a1", "a2"]


def test_failed_frame_reports_and_the_stream_goes_on():
    async def go(rig: Rig):
        stream, sent = rig.stream()
        await settle()
        rig.render.fail(RuntimeError("boom"))
        await settle()
        assert len(rig.errors) == 1 and rig.errors[0][1]["seq"] == 1
        stream.mark_dirty(interactive=False)
        await rig.finish_all()
        return sent
    sent = run(go)
    assert [h["seq"] for h in sent] == [2]


def test_closed_stream_takes_no_more_work():
    async def go(rig: Rig):
        stream, sent = rig.stream()
        await settle()
        stream.close()
        rig.render.finish()                            # the frame that was rendering is not sent
        stream.mark_dirty(interactive=True)
        await rig.finish_all()
        rig.clock.advance(10 * STILL_DELAY)
        await rig.finish_all()
        return sent
    assert run(go) == []
