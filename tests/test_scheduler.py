"""FrameScheduler fairness, FrameStream flow control and adaptive quality — with a fake clock.

No test here sleeps: time moves only through :class:`FakeClock.advance` and a render
finishes only when the test says so (:class:`ManualRender`), so the assertions are about
order and counts and hold on a loaded machine.
"""

from __future__ import annotations

import asyncio

from fake_clock import FakeClock, ManualRender, settle

from volserve.net.scheduler import MAX_PASSES, FrameScheduler, FrameStream, Lod, StillLane
from volserve.render.workload import rung_cost

STILL_DELAY = 0.3
PART_S = 0.05
BASE_RUNG = 8


class Rig:
    """One scheduler on a fake clock with a manual render, and helpers to make streams."""

    def __init__(self, target_s: float = 0.0) -> None:
        self.clock = FakeClock()
        self.render = ManualRender()
        self.dropped_jobs: list[str] = []

        async def drop_job(job_id: str) -> None:
            self.dropped_jobs.append(job_id)

        self.scheduler = FrameScheduler(self.render, clock=self.clock, part_s=PART_S, drop_job=drop_job,
                                        target_s=target_s)
        self.errors: list[tuple[BaseException, dict]] = []

    def stream(self, session: str = "s1", sub: str = "f1", window: int = 2,
               preview: bool = False) -> tuple[FrameStream, list[dict]]:
        sent: list[dict] = []

        def build(inter, lod=None):
            fields = {}
            if lod is not None:
                lod.choose(BASE_RUNG)
                fields["lod"] = {"rung": lod.rung}
            return {"sub": sub, "interactive": inter}, fields

        stream = FrameStream(session, sub, self.scheduler, build=build,
                             send=lambda h, p: sent.append(h),
                             on_error=lambda e, f: self.errors.append((e, f)),
                             window=window, still_delay=STILL_DELAY, preview=preview)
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


def run(coro_fn, **rig_kw):
    async def main():
        rig = Rig(**rig_kw)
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


def test_interacting_false_while_the_interactive_frame_renders_still_refines():
    """The release comes while the drag's only interactive frame is rendering (not dirty, and
    the last delivered frame was a still): the still must follow that frame, not be lost."""
    async def go(rig: Rig):
        stream, sent = rig.stream()
        await rig.finish_all()
        stream.ack(1)
        stream.mark_dirty(interactive=True)            # one scroll step: its frame starts rendering
        await settle()
        assert len(rig.render.waiting) == 1
        stream.request_still()                         # interacting: false, before it is delivered
        await rig.finish_all()
        for h in sent:
            stream.ack(h["seq"])
        await rig.finish_all()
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


# -- fair by render time, stills in parts (issue 11 item 1, issue 12 holes 4 and 5) ---------------------

def part(done: bool, rows: int = 0, **extra) -> dict:
    """A worker's answer to one part of a progressive still (render/stills.py)."""
    return {"width": 64, "height": 64, "part": {"done": done, "rows_done": rows, "rows": 64}, **extra}


async def serve(rig: Rig, n: int, cost: float = PART_S, done_after: int | None = None,
                frame_cost: float | None = None) -> list[dict]:
    """Finish ``n`` renders in order, each part taking ``cost`` seconds of fake time and each
    interactive frame ``frame_cost`` (default ``cost``); a request that is the ``done_after``-th
    part of its still finishes it. Returns the requests served."""
    served = []
    parts: dict[str, int] = {}
    for _ in range(n):
        await settle()
        if not rig.render.waiting:
            break
        request = rig.render.waiting[0][0]
        rig.clock.advance(cost if "part" in request or frame_cost is None else frame_cost)
        job = request.get("part", {}).get("job")
        if job is None:
            rig.render.finish({"width": 8, "height": 8, "render_ms": cost * 1e3})
        else:
            parts[job] = parts.get(job, 0) + 1
            rig.render.finish(part(done_after is not None and parts[job] >= done_after))
        served.append(request)
    await settle()
    return served


def test_a_still_is_sent_in_parts_and_resolves_once():
    async def go(rig: Rig):
        lane = StillLane("a", rig.scheduler)
        rig.scheduler.add_lane(lane)
        fut = lane.submit({"sub": "big"})
        served = await serve(rig, 10, done_after=4)
        assert fut.done()
        return served, fut.result()
    served, (header, _) = run(go)
    assert len(served) == 4 and len({r["part"]["job"] for r in served}) == 1
    assert all(r["part"]["budget_ms"] == PART_S * 1e3 for r in served)
    assert header["part"]["done"] is True


def test_three_still_loops_do_not_starve_a_stream():
    """Issue 12 hole 5: three sessions looping huge stills (parts of 50 ms, never done) and a
    fourth's cheap stream (5 ms frames): every frame of the stream runs right after the part in
    progress (on main it waited for the three whole stills)."""
    async def go(rig: Rig):
        for name in "abc":
            lane = StillLane(name, rig.scheduler)
            rig.scheduler.add_lane(lane)
            lane.submit({"sub": name})
        await serve(rig, 6)                                   # the stills are under way
        stream, sent = rig.stream(session="d", sub="d", window=8)
        stream.mark_dirty(interactive=True)                   # the user drags from the start
        waits = []
        for i in range(10):
            before = len(sent)
            n = 0
            while len(sent) == before and n < 50:
                await serve(rig, 1, frame_cost=0.005)
                n += 1
            waits.append(n)
            stream.ack(sent[-1]["seq"])
            stream.mark_dirty(interactive=True)
        return waits, rig
    waits, rig = run(go)
    # Each frame of d waited for at most the part that was rendering when it became due.
    assert max(waits) <= 2, waits
    assert rig.scheduler.served["d"] == 10


def test_a_stream_as_costly_as_the_stills_gets_a_fair_share_not_more():
    """The bound on a session's share: frames as costly as the parts get 1/4 of the worker with
    three other busy sessions (they wait three parts), not all of it."""
    async def go(rig: Rig):
        for name in "abc":
            lane = StillLane(name, rig.scheduler)
            rig.scheduler.add_lane(lane)
            lane.submit({"sub": name})
        stream, sent = rig.stream(session="d", sub="d", window=1000)
        stream.mark_dirty(interactive=True)
        for _ in range(400):
            await serve(rig, 1)
            if len(sent) and not stream.dirty and not stream.rendering:
                stream.mark_dirty(interactive=True)
        return {s: rig.scheduler.account(s)["seconds"] for s in "abcd"}
    seconds = run(go)
    total = sum(seconds.values())
    assert all(0.2 < v / total < 0.3 for v in seconds.values()), seconds


def test_sessions_share_worker_time_not_requests():
    """A session whose frames cost 4 parts' time gets as much worker time as one sending parts, not 4x."""
    async def go(rig: Rig):
        lane = StillLane("stills", rig.scheduler)
        rig.scheduler.add_lane(lane)
        lane.submit({"sub": "still"})
        stream, sent = rig.stream(session="drag", sub="drag", window=1000)
        stream.mark_dirty(interactive=True)
        spent = {"stills": 0.0, "drag": 0.0}
        for _ in range(200):
            await settle()
            request = rig.render.waiting[0][0]
            who = "stills" if "part" in request else "drag"
            cost = PART_S if who == "stills" else 4 * PART_S
            spent[who] += cost
            rig.clock.advance(cost)
            if who == "stills":
                rig.render.finish(part(False))
            else:
                rig.render.finish({"width": 8, "height": 8})
                stream.mark_dirty(interactive=True)           # always another frame due
            await settle()
        return spent
    spent = run(go)
    assert 0.8 < spent["drag"] / spent["stills"] < 1.25, spent


def test_drag_during_a_still_abandons_it_and_gets_the_next_slot():
    async def go(rig: Rig):
        stream, sent = rig.stream(window=4)
        await serve(rig, 3)                                   # 3 parts of the first still, not done
        first_job = rig.render.requests[0]["part"]["job"]
        assert rig.render.waiting[0][0]["part"]["job"] == first_job   # part 4 is rendering
        stream.mark_dirty(interactive=True)                   # the user starts dragging
        await serve(rig, 1)                                   # part 4 ends: the drag frame is next
        nxt = rig.render.waiting[0][0]
        assert "part" not in nxt and nxt["interactive"] is True
        await serve(rig, 1)
        assert rig.dropped_jobs == [first_job]                # the worker is told to free it
        rig.clock.advance(STILL_DELAY)                        # the drag stops: a new still, a new job
        stream.ack(sent[-1]["seq"])
        served = await serve(rig, 5, done_after=2)
        return sent, first_job, served
    sent, first_job, served = run(go)
    assert qualities(sent) == ["interactive", "still"]
    assert {r["part"]["job"] for r in served} != {first_job}


def test_a_part_rendering_when_input_arrives_is_not_sent():
    async def go(rig: Rig):
        stream, sent = rig.stream(window=4)
        await settle()                                        # part 1 of the still is rendering
        job = rig.render.waiting[0][0]["part"]["job"]
        stream.mark_dirty(interactive=False)                  # a TF edit: the still is stale
        rig.render.finish(part(True))                         # it finishes anyway...
        await settle()
        assert sent == [] and rig.dropped_jobs == [job]       # ...and is dropped, not shown
        await serve(rig, 4, done_after=1)
        return sent
    sent = run(go)
    assert qualities(sent) == ["still"] and sent[0]["seq"] == 1   # the dropped one took no seq


def test_a_still_whose_caller_left_is_abandoned():
    async def go(rig: Rig):
        lane = StillLane("a", rig.scheduler)
        rig.scheduler.add_lane(lane)
        fut = lane.submit({"sub": "big"})
        await serve(rig, 2)
        job = rig.render.requests[0]["part"]["job"]
        await settle()                                        # part 3 is rendering
        fut.cancel()                                          # the connection closed
        await serve(rig, 1)
        await settle()
        return rig, job
    rig, job = run(go)
    assert len(rig.render.requests) == 3 and not rig.render.waiting
    assert rig.dropped_jobs == [job]


def test_a_long_drag_does_not_starve_the_sessions_own_still():
    async def go(rig: Rig):
        lane = StillLane("s1", rig.scheduler)
        rig.scheduler.add_lane(lane)
        stream, sent = rig.stream(window=1000)
        await serve(rig, 1)                                   # the stream's first still (one part)
        lane.submit({"sub": "screenshot"})
        kinds = []
        for _ in range(3 * (MAX_PASSES + 1)):
            stream.mark_dirty(interactive=True)
            await settle()
            request = rig.render.waiting[0][0]
            kinds.append("still" if request.get("sub") == "screenshot" else "drag")
            await serve(rig, 1)
        return kinds
    kinds = run(go)
    runs = "".join("d" if k == "drag" else "s" for k in kinds).split("s")
    # the first run includes the stream's own still part that was rendering when the drag began
    assert kinds.count("still") >= 2 and len(runs[0]) <= MAX_PASSES + 1, kinds
    assert all(len(r) <= MAX_PASSES for r in runs[1:]), kinds


def test_preview_of_a_stills_first_part_is_sent_as_an_interactive_frame():
    async def go(rig: Rig):
        stream, sent = rig.stream(window=4, preview=True)
        await settle()
        first = rig.render.waiting[0][0]
        assert first["part"].get("preview") is True
        rig.render.finish(part(False, preview=True, lod={"rung": 12}), b"jpeg")
        await settle()
        assert qualities(sent) == ["interactive"]
        second = rig.render.waiting[0][0]
        assert "preview" not in second["part"] and second["part"]["job"] == first["part"]["job"]
        rig.render.finish(part(True))
        await settle()
        return sent
    sent = run(go)
    assert qualities(sent) == ["interactive", "still"] and [h["seq"] for h in sent] == [1, 2]


def test_lod_goes_coarser_when_frames_miss_the_target_and_back_slowly():
    lod = Lod(target_s=0.05)
    assert lod.choose(BASE_RUNG) is None                     # nothing measured: the scene's own settings
    lod.observe(BASE_RUNG, 0.05 * 16)                         # 16x over the target
    q = lod.choose(BASE_RUNG)
    assert q is not None and rung_cost(q.rung) <= rung_cost(BASE_RUNG) / 16 and q.scale < 0.5
    for _ in range(10):                                       # now far under the target
        lod.observe(lod.rung, 0.001)
    rungs = []
    for _ in range(6):
        lod.choose(BASE_RUNG)
        rungs.append(lod.rung)
        lod.observe(lod.rung, 0.001)
    assert all(a - b <= 2 for a, b in zip([q.rung] + rungs, rungs)), rungs  # at most 2 rungs per frame
    assert rungs[-1] == BASE_RUNG                              # never finer than the scene asks


def test_stream_frames_carry_the_lod_and_slow_frames_coarsen_the_next():
    async def go(rig: Rig):
        stream, sent = rig.stream(window=100)
        await serve(rig, 1, done_after=1)                     # the still: 50 ms
        for _ in range(3):
            stream.mark_dirty(interactive=True)
            await settle()
            rig.clock.advance(0.2)
            rig.render.finish({"width": 8, "height": 8, "render_ms": 200.0})   # 4x over the target
            await settle()
        return sent
    sent = run(go, target_s=0.05)
    rungs = [h["lod"]["rung"] for h in sent if h["quality"] == "interactive"]
    assert rungs[0] >= BASE_RUNG and rungs[-1] > rungs[0], rungs


def test_stills_of_a_connection_whose_outbox_is_full_wait_for_it_to_drain():
    async def go(rig: Rig):
        room = asyncio.Event()
        room.set()
        lane = StillLane("a", rig.scheduler, writable=room.is_set, wait_writable=room.wait)
        rig.scheduler.add_lane(lane)
        room.clear()                                  # the client stopped reading
        fut = lane.submit({"sub": "a"})
        await settle()
        assert not rig.render.waiting                 # no worker time for frames nobody reads
        room.set()                                    # it reads again
        await serve(rig, 3, done_after=1)
        return fut
    assert run(go).done()
