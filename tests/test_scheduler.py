"""FrameStream adaptive quality and flow control, driven without sockets or GL."""

from __future__ import annotations

import asyncio

from volserve.net.scheduler import FrameScheduler, FrameStream


def _stream(render_seconds: float, still_delay: float = 0.05):
    sent: list[dict] = []

    async def render(req: dict):
        await asyncio.sleep(render_seconds)
        return {"width": 1, "height": 1}, b""

    sched = FrameScheduler(render)
    stream = FrameStream("s1", "f1", sched, build=lambda inter: ({"interactive": inter}, {}),
                         send=lambda h, p: sent.append(h), on_error=lambda e, f: None, window=2,
                         still_delay=still_delay)
    sched.add_lane(stream)
    return sched, stream, sent


def test_slow_worker_keeps_interactive_frames_interactive_then_one_still():
    """A render slower than still_delay must not turn the pending drag frame into a still."""
    async def go():
        sched, stream, sent = _stream(render_seconds=0.15, still_delay=0.05)
        sched.start()
        await asyncio.sleep(0.2)                 # the first (still) frame
        stream.ack(sent[-1]["seq"])
        stream.mark_dirty(interactive=True)      # start of a drag
        await asyncio.sleep(0.02)
        stream.mark_dirty(interactive=True)      # queued behind the rendering one, timer fires meanwhile
        await asyncio.sleep(0.8)
        for h in sent:
            stream.ack(h["seq"])
        await asyncio.sleep(0.4)
        await sched.stop()
        return [h["quality"] for h in sent]
    qualities = asyncio.run(go())
    assert qualities[0] == "still"
    drag = qualities[1:]
    assert drag[:2] == ["interactive", "interactive"], qualities
    assert drag[-1] == "still" and drag.count("still") == 1, qualities


def test_window_bounds_unacknowledged_frames_and_counts_drops():
    async def go():
        sched, stream, sent = _stream(render_seconds=0.001)
        sched.start()
        for _ in range(20):
            stream.mark_dirty(interactive=False)
            await asyncio.sleep(0.005)
        await asyncio.sleep(0.05)
        n_before_ack = len(sent)
        stream.ack(sent[-1]["seq"])
        await asyncio.sleep(0.05)
        await sched.stop()
        return n_before_ack, sent, stream
    n, sent, stream = asyncio.run(go())
    assert n == 2, "at most `window` frames without an ack"
    assert stream.dropped > 0 and sent[-1]["dropped"] == stream.dropped
