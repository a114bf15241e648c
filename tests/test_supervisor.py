"""The process supervisor (server/volserve/proc): restarts, retries, events, cancel, lanes, timeouts, backoff.

Every test runs a real spawned child (tests/fake_engine.py's JobEngine) and kills it for real.
"""

from __future__ import annotations

import asyncio
import os
import signal
import time

import pytest

from volserve.proc import (Backoff, Cancelled, ChildSpec, EngineFailure, EngineValueError, RequestTimeout, Supervisor,
                           WorkerCrashed, WorkerUnavailable)

JOBS = "fake_engine:JobEngine"


def supervisor(**kwargs) -> Supervisor:
    engine_kwargs = kwargs.pop("engine_kwargs", {})
    return Supervisor(ChildSpec(kwargs.pop("factory", JOBS), engine_kwargs, name="test"), **kwargs)


def run(coro, timeout: float = 120):
    return asyncio.run(asyncio.wait_for(coro, timeout))


async def wait_for(predicate, timeout: float, step: float = 0.005) -> float:
    """Seconds until ``predicate()`` held; fails after ``timeout``."""
    t0 = time.monotonic()
    while not predicate():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"condition not met within {timeout} s")
        await asyncio.sleep(step)
    return time.monotonic() - t0


def test_idle_child_killed_is_replaced_within_2s_20_times_in_a_row():
    """Issue 12 item 6: kill -9 of an idle worker always gets a replacement, without a request arriving."""
    async def go():
        sup = supervisor()
        await sup.start()
        latencies = []
        try:
            for _ in range(20):
                pid = sup.pid
                assert (await sup.call("pid")) == pid      # a ready child that answers
                os.kill(pid, signal.SIGKILL)
                latencies.append(await wait_for(lambda: sup.alive and sup.pid != pid, timeout=2.0))
            assert sup.restarts == 20
            assert await sup.call("echo", "still here") == "still here"
        finally:
            await sup.close()
        return latencies
    latencies = run(go())
    print(f"restart latency over 20 kills: max {max(latencies):.3f} s, "
          f"mean {sum(latencies) / len(latencies):.3f} s")
    assert max(latencies) < 2.0


def test_crash_mid_request_is_retried_on_the_next_child(tmp_path):
    async def go():
        sup = supervisor()
        try:
            # The child dies on the first attempt; the retry on a fresh child answers.
            assert await sup.call("crash_once", str(tmp_path / "m1"), retries=1) == "survived"
            assert sup.restarts == 1
            # Without a retry the caller hears of the crash, and the next request is served.
            with pytest.raises(WorkerCrashed, match="exit code 4"):
                await sup.call("crash_once", str(tmp_path / "m2"))
            assert await sup.call("echo", 1) == 1
            # kill -9 from outside while a request runs: retried, answered.
            slow = sup.submit("sleep", 0.5, "slow done", retries=1)
            await asyncio.sleep(0.2)
            os.kill(sup.pid, signal.SIGKILL)
            assert await slow == "slow done" and slow.attempts == 2
            # A request that kills every child it meets: retried once, then the error.
            with pytest.raises(WorkerCrashed):
                await sup.call("crash", 5, retries=1)
            assert sup.restarts == 5
        finally:
            await sup.close()
    run(go())


def test_events_arrive_in_order_before_the_result():
    async def go():
        sup = supervisor()
        try:
            call = sup.submit("count", 5, 0.01)
            events = [e async for e in call]
            assert await call == 5
            assert [(e["kind"], e.get("done")) for e in events] == [("progress", i) for i in range(1, 6)] + [("log", None)]
            assert events[-1]["message"] == "counted to 5"
            # Through a callback: every event was delivered before the answer resolved.
            seen: list = []
            result = await sup.call("count", 8, 0.0, on_event=seen.append)
            assert result == 8 and [e.get("done") for e in seen[:8]] == list(range(1, 9)) and len(seen) == 9
        finally:
            await sup.close()
    run(go())


def test_cancel_resolves_within_1s_and_the_child_keeps_serving():
    async def go():
        sup = supervisor()
        try:
            await sup.start()
            pid = sup.pid
            job = sup.submit("count", 10_000, 0.05)               # a long job with steps of 50 ms
            first = await anext(aiter(job))
            assert first["kind"] == "progress"
            t0 = time.monotonic()
            assert sup.cancel(job.rid)
            with pytest.raises(Cancelled):
                await job
            cancelled_in = time.monotonic() - t0
            assert sup.pid == pid, "cancel is cooperative: the child was not killed"
            # A queued request (behind a busy lane) is cancelled at once and never runs.
            busy = sup.submit("sleep", 0.3, "busy")
            queued = sup.submit("crash", 9)                        # would kill the child if it ran
            t1 = time.monotonic()
            assert queued.cancel()
            with pytest.raises(Cancelled):
                await queued
            assert time.monotonic() - t1 < 0.05
            assert await busy == "busy" and sup.pid == pid and sup.restarts == 0
            # The caller giving up (task cancelled) cancels the work in the child too.
            task = asyncio.ensure_future(sup.call("count", 10_000, 0.05))
            await asyncio.sleep(0.2)
            task.cancel()
            t2 = time.monotonic()
            assert await sup.call("echo", "next") == "next"        # the main lane is free again
            assert time.monotonic() - t2 < 1.0
            assert not sup.cancel(job.rid)                         # finished requests cannot be cancelled
        finally:
            await sup.close()
        return cancelled_in
    assert run(go()) < 1.0


def test_concurrency_above_one_serves_requests_out_of_order():
    async def go(concurrency):
        sup = supervisor(engine_kwargs={"concurrency": concurrency})
        try:
            await sup.start()
            order: list[str] = []

            async def timed(name, seconds):
                await sup.call("sleep", seconds, name)
                order.append(name)

            t0 = time.monotonic()
            await asyncio.gather(timed("slow", 0.6), timed("fast", 0.05))
            return order, time.monotonic() - t0, dict(sup.lanes)
        finally:
            await sup.close()

    order, elapsed, lanes = run(go(2))
    assert lanes == {"main": 2}
    assert order == ["fast", "slow"] and elapsed < 0.95, (order, elapsed)
    order, elapsed, _ = run(go(1))
    assert order == ["slow", "fast"] and elapsed >= 0.65, (order, elapsed)  # one thread: in order


def test_timeout_kills_a_hung_child_and_other_lanes_keep_answering():
    async def go():
        sup = supervisor(engine_kwargs={"concurrency": {"main": 1, "io": 1}, "op_lanes": {"hang": "io"}})
        try:
            await sup.start()
            pid = sup.pid
            t0 = time.monotonic()
            hung = sup.submit("hang", timeout=1.0)
            # The io lane is stuck; the main lane still answers.
            assert await sup.call("echo", "main lane") == "main lane"
            survivor = sup.submit("sleep", 2.0, "survived", retries=1)   # in flight when the child is killed
            with pytest.raises(RequestTimeout, match="timeout of 1 s"):
                await hung
            timed_out_in = time.monotonic() - t0
            assert await survivor == "survived"                    # re-sent to the new child
            assert sup.pid != pid and sup.restarts == 1
            assert await sup.call("echo", 2) == 2
            return timed_out_in
        finally:
            await sup.close()
    assert 1.0 <= run(go()) < 2.0


def test_backoff_after_failed_starts(tmp_path):
    async def go():
        sup = supervisor(factory="fake_engine:FlakyStartEngine",
                         engine_kwargs={"marker_dir": str(tmp_path), "fail_times": 3},
                         backoff=Backoff(first_s=0.3, factor=2.0, max_s=5.0))
        try:
            with pytest.raises(WorkerUnavailable, match="flaky start 1 of 3"):
                await sup.start()
            assert sup.state == "backoff" and sup.health()["failed_starts"] == 1
            t0 = time.monotonic()
            with pytest.raises(WorkerUnavailable, match="flaky start 1 of 3"):
                await sup.call("echo", 1)                           # fails fast with the reason
            assert time.monotonic() - t0 < 0.05
            await wait_for(lambda: sup.alive, timeout=20, step=0.02)  # it keeps trying by itself
            assert await sup.call("echo", "up") == "up" and sup.last_error is None
        finally:
            await sup.close()
    run(go())
    starts = sorted(float((tmp_path / f).read_text()) for f in os.listdir(tmp_path))
    gaps = [b - a for a, b in zip(starts, starts[1:])]
    assert len(starts) == 4
    # Waits of 0.3, 0.6, 1.2 s between the tries (plus the start-up of each try).
    for gap, wait in zip(gaps, (0.3, 0.6, 1.2)):
        assert wait <= gap < wait + 1.5, gaps


def test_answers_and_errors_cross_the_pipe():
    async def go():
        sup = supervisor()
        try:
            header, payload = await sup.call("frame", 3)            # a (value, buffer) answer: unpickled bytes
            assert header == {"n": 3} and payload == bytes(range(256)) * 3
            with pytest.raises(EngineValueError) as e:
                await sup.call("refuse")
            assert e.value.path == "/x" and e.value.kind == "SceneRefused"
            with pytest.raises(EngineFailure) as e:
                await sup.call("bug")
            assert e.value.kind == "KeyError" and "Traceback" in e.value.child_traceback
            with pytest.raises(EngineFailure, match="unknown worker op"):
                await sup.call("_private")
            assert (await sup.call("ping"))["pid"] == sup.pid
            health = sup.health()
            assert health["state"] == "ready" and health["in_flight"] == 0 and health["pid"] == sup.pid
        finally:
            await sup.close()
    run(go())


def test_close_fails_pending_requests_and_stops_the_child():
    async def go():
        sup = supervisor()
        await sup.start()
        proc = sup._child.proc
        running = sup.submit("sleep", 30)
        queued = sup.submit("echo", 1)
        await asyncio.sleep(0.1)
        t0 = time.monotonic()
        await sup.close()
        assert time.monotonic() - t0 < 4
        for call in (running, queued):
            with pytest.raises(WorkerUnavailable, match="shutting down"):
                await call
        assert proc.exitcode is not None and not sup.alive
        with pytest.raises(WorkerUnavailable):
            await sup.call("echo", 2)
    run(go())


def test_a_child_that_never_gets_ready_is_killed_after_start_timeout():
    async def go():
        sup = supervisor(factory="fake_engine:SlowStartEngine", engine_kwargs={"seconds": 60}, start_timeout=1.0,
                         backoff=Backoff(first_s=30))
        try:
            t0 = time.monotonic()
            with pytest.raises(WorkerUnavailable, match="did not start within 1 s"):
                await sup.start()
            assert time.monotonic() - t0 < 3
            assert sup.pid is None and sup.state == "backoff"
        finally:
            await sup.close()
    run(go())
