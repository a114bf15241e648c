"""Durability end to end: kill -9 of the whole server (gateway and every worker) while a GL search job runs,
restart on the same state dir, and the job resumes from its checkpoint and finishes without losing anything."""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import ROOT
from test_e2e import _free_port, _health
from volserve_client import AsyncClient

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

CONFIG = """
[jobs]
workers = 1
lease_s = 3.0
report_s = 0.5
reap_s = 0.5
poll_s = 0.5
"""


def _start(port: int, state: Path, data: Path, config: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": f"{ROOT / 'server'}{os.pathsep}{ROOT / 'client'}"}
    proc = subprocess.Popen([sys.executable, "-m", "volserve", "serve", "--host", "127.0.0.1", "--port", str(port),
                             "--data-dir", str(data), "--state-dir", str(state), "--config", str(config)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)     # its own process group: kill -9 reaches every worker
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        h = _health(port)
        if h and h.get("worker_alive"):
            return proc
        if proc.poll() is not None:
            pytest.fail(f"server exited with {proc.returncode}")
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    pytest.fail("server did not become healthy in 90 s")


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False


def test_kill_9_of_the_whole_server_mid_job_then_restart_resumes_and_finishes(tmp_path):
    state, data = tmp_path / "state", tmp_path / "data"
    data.mkdir()
    config = tmp_path / "volserve.toml"
    config.write_text(CONFIG)
    port = _free_port()
    url = f"ws://127.0.0.1:{port}/ws"
    proc = _start(port, state, data, config)
    seen: list[float] = []
    try:
        async def first_life() -> str:
            async with AsyncClient.connect(url) as c:
                job = await c.submit_job(synthetic={"kind": "phantom", "size": 32}, resolution=32, seed=5,
                                         evaluations=600)
                async with await c.watch_job(job) as w:
                    async for e in w:
                        if e.progress.best_score is not None:
                            seen.append(e.progress.best_score)
                        if e.progress.evaluations >= 200:
                            return job.id
                        assert not e.finished, "the job ended before it could be killed; raise its budget"
            raise AssertionError("no progress")

        job_id = asyncio.run(asyncio.wait_for(first_life(), 120))
        at_kill = asyncio.run(_get(url, job_id))
        assert at_kill.state == "running"
    finally:
        os.killpg(proc.pid, signal.SIGKILL)                  # the gateway and every worker, no clean-up
    deadline = time.monotonic() + 10
    while _group_alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.wait(5)

    proc = _start(port, state, data, config)
    try:
        async def second_life():
            async with AsyncClient.connect(url) as c:
                first_report = None
                async with await c.watch_job(job_id) as w:
                    if w.job.done:
                        return w.job, first_report
                    async for e in w:
                        if e.state == "running" and first_report is None and e.progress.evaluations:
                            first_report = e.progress.evaluations
                        if e.finished:
                            break
                return await c.get_job(job_id), first_report

        job, resumed_at = asyncio.run(asyncio.wait_for(second_life(), 240))
        assert job.state == "finished", job
        assert job.attempts == 2                             # claimed again after the reaper requeued it
        assert resumed_at is not None and resumed_at >= 150  # continued from the checkpoint, not from zero
        assert at_kill.progress.evaluations < job.progress.evaluations <= 600
        assert job.progress.best_score >= max(seen)          # nothing reported before the kill is lost
        results = asyncio.run(_results(url, job_id))
        assert results[0].score == pytest.approx(job.progress.best_score)
        assert results[0].group is not None
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


async def _get(url, job_id):
    async with AsyncClient.connect(url) as c:
        return await c.get_job(job_id)


async def _results(url, job_id):
    async with AsyncClient.connect(url) as c:
        return await c.job_results(job_id)
