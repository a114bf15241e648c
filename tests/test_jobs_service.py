"""Jobs through a real server: worker processes on the supervisor, the bus, priorities, cancel, niceness.

The server runs in-process (fake render engine) with real job worker processes whose evaluator is the
synthetic objective of ``jobs_fakes`` (``VOLSERVE_FAKE_EVAL_S`` seconds per evaluation), driven by the
Python client over a socket.
"""

from __future__ import annotations

import asyncio
import os
import time

import numpy as np
import pytest

from gateway_helpers import start_server
from volserve.jobs.config import JobsConfig
from volserve_client import AsyncClient, InvalidParams, UnknownId

FAST = dict(report_s=0.3, lease_s=3.0, reap_s=0.5, poll_s=0.5)
SYNTH = {"kind": "sphere", "size": 16}


def _server(tmp_path, monkeypatch, workers: int = 1, delay: float = 0.01):
    monkeypatch.setenv("VOLSERVE_FAKE_EVAL_S", str(delay))
    return start_server(tmp_path, jobs=JobsConfig(workers=workers, **FAST),
                        job_engine_kwargs={"evaluator": "jobs_fakes:synthetic_evaluator"})


def _running(srv) -> dict:
    async def get():
        return srv.gateway.jobs.executor.running()
    return srv.run(get())


async def _wait_state(c: AsyncClient, job_id: str, states: set[str], timeout: float = 30.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        job = await c.get_job(job_id)
        if job.state in states:
            return job
        await asyncio.sleep(0.05)
    raise AssertionError(f"job {job_id} never reached {states}: {job}")


def test_a_job_runs_in_a_worker_and_two_watchers_see_it_finish(tmp_path, monkeypatch):
    srv = _server(tmp_path, monkeypatch)
    try:
        async def go():
            async with AsyncClient.connect(srv.url) as a, AsyncClient.connect(srv.url) as b:
                job = await a.submit_job(synthetic=SYNTH, evaluations=300, seed=2)
                assert job.state == "queued" and job.id.startswith("j-")
                assert job.params["basis"] == "gaussian" and job.params["views"] == 6     # defaults filled in
                events = {}
                for name, c in (("a", a), ("b", b)):
                    events[name] = []

                async def collect(c, name):
                    async with await c.watch_job(job) as w:
                        async for e in w:
                            events[name].append((time.monotonic(), e))

                await asyncio.wait_for(asyncio.gather(collect(a, "a"), collect(b, "b")), 60)
                for name in ("a", "b"):
                    last = events[name][-1][1]
                    assert last.method == "job.finished" and last.state == "finished"
                    assert last.progress.fraction == 1.0 and last.progress.evaluations == 300
                running = [e for _, e in events["a"] if e.method == "job.progress" and e.state == "running"]
                assert running, "no progress while running"
                best = [e.progress.best_score for e in running if e.progress.best_score is not None]
                assert best == sorted(best)                                   # never falls
                stamps = [t for t, e in events["a"] if e.state == "running"]
                assert np.diff(stamps).max(initial=0) < 2.0                   # cadence
                results = await b.job_results(job)
                assert 1 <= len(results) <= 20 and results[0].rank == 1
                assert results[0].score == pytest.approx(last.progress.best_score)
                assert results[0].group == 0 and len(results[0].opacity) == 256
                thumb = await b.job_thumbnail(job, 1)
                assert thumb.data[:8] == b"\x89PNG\r\n\x1a\n" and thumb.array().shape[:2] == (96, 96)
                done = await a.get_job(job)
                assert done.state == "finished" and done.attempts == 1 and done.started and done.finished
                assert [j.id for j in await b.list_jobs("finished")] == [job.id]
                with pytest.raises(UnknownId) as e:
                    await a.job_thumbnail(job, 99)
                assert e.value.path == "/params/rank"
                await a.delete_job(job)
                with pytest.raises(UnknownId):
                    await a.get_job(job)
        asyncio.run(go())
    finally:
        srv.stop()


def test_queued_jobs_run_in_priority_order(tmp_path, monkeypatch):
    srv = _server(tmp_path, monkeypatch)
    try:
        async def go():
            async with AsyncClient.connect(srv.url) as c:
                first = await c.submit_job(synthetic=SYNTH, evaluations=80)
                await _wait_state(c, first.id, {"running"})
                low = await c.submit_job(synthetic=SYNTH, evaluations=20, priority=0)
                high = await c.submit_job(synthetic=SYNTH, evaluations=20, priority=5)
                mid = await c.submit_job(synthetic=SYNTH, evaluations=20, priority=1)
                for j in (first, low, high, mid):
                    await _wait_state(c, j.id, {"finished"}, 60)
                started = {j.id: (await c.get_job(j)).started for j in (first, low, high, mid)}
                assert sorted(started, key=started.get) == [first.id, high.id, mid.id, low.id]
        asyncio.run(go())
    finally:
        srv.stop()


def test_cancel_stops_the_worker_within_a_second_and_keeps_partial_results(tmp_path, monkeypatch):
    srv = _server(tmp_path, monkeypatch, delay=0.02)
    try:
        async def go():
            async with AsyncClient.connect(srv.url) as c:
                job = await c.submit_job(synthetic=SYNTH)                      # no budget: minutes of work
                t0 = time.monotonic()
                while (await c.get_job(job)).progress.evaluations < 30:
                    assert time.monotonic() - t0 < 30
                    await asyncio.sleep(0.05)
                pid = _running(srv)[job.id]
                # the worker runs below the gateway's priority
                assert os.getpriority(os.PRIO_PROCESS, pid) >= os.getpriority(os.PRIO_PROCESS, 0) + 10
                asked = time.monotonic()
                cancelled = await c.cancel_job(job)
                assert cancelled.state == "cancelled"
                while _running(srv):
                    await asyncio.sleep(0.01)
                stopped = time.monotonic() - asked
                assert stopped < 1.0, stopped
                frozen = (await c.get_job(job)).progress.evaluations
                await asyncio.sleep(0.5)
                assert (await c.get_job(job)).progress.evaluations == frozen    # nothing runs any more
                assert await c.job_results(job)                                 # partial results kept
                assert (await c.cancel_job(job)).state == "cancelled"          # idempotent
        asyncio.run(go())
    finally:
        srv.stop()


def test_workers_setting_runs_that_many_jobs_at_once(tmp_path, monkeypatch):
    srv = _server(tmp_path, monkeypatch, workers=2, delay=0.02)
    try:
        async def go():
            async with AsyncClient.connect(srv.url) as c:
                jobs = [await c.submit_job(synthetic=SYNTH, seed=k) for k in range(3)]
                t0 = time.monotonic()
                while len(_running(srv)) < 2:
                    assert time.monotonic() - t0 < 30
                    await asyncio.sleep(0.05)
                await asyncio.sleep(0.5)
                states = sorted([(await c.get_job(j)).state for j in jobs])
                assert states == ["queued", "running", "running"]
                pids = set(_running(srv).values())
                assert len(pids) == 2                                           # one process per job
                with pytest.raises(InvalidParams) as e:
                    await c.delete_job(jobs[0] if (await c.get_job(jobs[0])).state == "running" else jobs[1])
                assert e.value.path == "/params/id" and e.value.data["reason"] == "running"
                for j in jobs:
                    await c.cancel_job(j)
        asyncio.run(go())
    finally:
        srv.stop()


def test_a_job_on_a_file_that_vanished_fails_with_a_clear_error(tmp_path, monkeypatch):
    srv = _server(tmp_path, monkeypatch)
    try:
        async def go():
            data = tmp_path / "data"
            (data / "gone.npy").write_bytes((data / "tiny.npy").read_bytes())
            async with AsyncClient.connect(srv.url) as c:
                await c.submit_job(synthetic=SYNTH, evaluations=100)  # keeps the worker busy a moment
                job = await c.submit_job(path="gone.npy", evaluations=10)
                (data / "gone.npy").unlink()
                failed = await _wait_state(c, job.id, {"failed", "finished"}, 60)
                assert failed.state == "failed" and "gone.npy" in failed.error
                assert "no longer in the data directory" in failed.error
                for j in await c.list_jobs("running"):
                    await c.cancel_job(j)
        asyncio.run(go())
    finally:
        srv.stop()
