"""The job runner (jobs/runner.py) with a synthetic evaluator: results, reproducibility, resume, cancel, cadence."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from jobs_fakes import SyntheticEvaluator, objective
from volserve.jobs.runner import RunnerSettings, run_search_job
from volserve.jobs.spec import SearchJob
from volserve.jobs.sqlite_store import SqliteJobStore
from volserve.jobs.states import JobState


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def _store(tmp_path: Path, clock=None) -> SqliteJobStore:
    return SqliteJobStore(tmp_path / "jobs.sqlite", **({"clock": clock} if clock else {}))


def _submit(store, **kw) -> str:
    params = SearchJob.from_json({"kind": "tf_search", "synthetic": {"kind": "sphere", "size": 16}, "seed": 3,
                                  **kw}).to_json()
    return store.submit("tf_search", params).id


def _factory(delay: float = 0.0, fail_after: int | None = None):
    def make(job, volume_spec):
        ev = SyntheticEvaluator(delay, job.basis)
        if fail_after is not None:
            inner = ev.__call__

            class Killed(BaseException):
                pass

            def call(points):
                if ev.calls >= fail_after:
                    raise Killed("simulated kill -9")
                return inner(points)
            return _Wrapped(ev, call)
        return ev
    return make


class _Wrapped:
    """An evaluator whose __call__ is replaced (instances cannot override dunder calls)."""

    def __init__(self, ev, call) -> None:
        self.ev, self.call = ev, call
        self.space, self.domain = ev.space, ev.domain

    def __call__(self, points):
        return self.call(points)

    def thumbnail_image(self, u, size):
        return self.ev.thumbnail_image(u, size)


def _run(store, job_id, factory, tmp_path, **kw):
    job = store.claim("w1", 10.0)
    assert job is not None and job.id == job_id
    return run_search_job(store, job, str(tmp_path), factory, **kw)


def test_a_job_runs_to_finished_with_ranked_grouped_results(tmp_path):
    store = _store(tmp_path)
    jid = _submit(store, budget={"evaluations": 600})
    events = []
    state = _run(store, jid, _factory(), tmp_path, emit=events.append)
    assert state is JobState.FINISHED
    job = store.get(jid)
    assert job.state is JobState.FINISHED and job.progress["fraction"] == 1.0
    assert job.progress["evaluations"] == 600 and job.progress["budget_exhausted"]
    rows = store.results(jid)
    assert 1 <= len(rows) <= 20 and [r.rank for r in rows] == list(range(1, len(rows) + 1))
    scores = [r.score for r in rows]
    assert scores == sorted(scores, reverse=True)
    assert job.progress["best_score"] == pytest.approx(scores[0])
    for r in rows:
        assert r.thumbnail[:8] == b"\x89PNG\r\n\x1a\n"
        assert r.data["group"] is not None and r.data["tf"]["basis"]["kind"] == "gaussian"
        assert len(r.data["opacity"]["values"]) == 256
        # the score is the objective at the result's parameters (the row is what was rated)
        unit = SyntheticEvaluator().space.unit(np.array([r.data["params"][k] for k in ("mu", "sigma", "a", "b")]))
        assert objective(unit)[0] == pytest.approx(r.score, rel=1e-9, abs=1e-12)
    assert events and events[-1]["progress"]["fraction"] == 1.0
    assert [e["kind"] for e in events] == ["progress"] * len(events)


def test_same_seed_and_budget_give_identical_results(tmp_path):
    a, b = _store(tmp_path / "a"), _store(tmp_path / "b")
    ja, jb = _submit(a, budget={"evaluations": 400}), _submit(b, budget={"evaluations": 400})
    _run(a, ja, _factory(), tmp_path)
    _run(b, jb, _factory(), tmp_path)
    assert [(r.score, r.data["params"]) for r in a.results(ja)] == [(r.score, r.data["params"]) for r in b.results(jb)]


def test_a_killed_job_resumes_from_its_checkpoint_and_loses_nothing(tmp_path):
    """A run that dies mid-search (BaseException, like SIGKILL) is reaped, reclaimed and resumed; the final
    results equal an uninterrupted run's, and the best score never falls below one reported before the kill."""
    clock = Clock()
    store = _store(tmp_path / "killed", clock)
    jid = _submit(store, budget={"evaluations": 700})
    reported = []
    settings = RunnerSettings(report_s=0.0, lease_s=5.0)     # report after every step
    with pytest.raises(BaseException, match="simulated kill"):
        _run(store, jid, _factory(fail_after=450), tmp_path, settings=settings,
             emit=lambda e: reported.append(e["progress"]))
    assert store.get(jid).state is JobState.RUNNING and reported
    before = max(p["best_score"] for p in reported if p["best_score"] is not None)
    evaluated = store.checkpoint(jid)["evaluations"]
    assert 0 < evaluated <= 450
    clock.t += 60                                            # the lease expires; the reaper requeues
    assert [r.new for r in store.reap()] == [JobState.QUEUED]
    resumed = []
    state = _run(store, jid, _factory(), tmp_path, settings=settings, emit=lambda e: resumed.append(e["progress"]))
    assert state is JobState.FINISHED
    assert resumed[0]["evaluations"] == evaluated             # it continued, not restarted
    final = store.results(jid)
    assert final[0].score >= before
    reference = _store(tmp_path / "reference")
    rid = _submit(reference, budget={"evaluations": 700})
    _run(reference, rid, _factory(), tmp_path)
    assert [(r.score, r.data["params"]) for r in final] == \
        [(r.score, r.data["params"]) for r in reference.results(rid)]
    assert store.get(jid).attempts == 2


def test_cancel_stops_within_a_second_and_keeps_partial_results(tmp_path):
    store = _store(tmp_path)
    jid = _submit(store)                                      # no budget: would run for minutes at 20 ms
    flag = threading.Event()
    done = {}

    def run():
        done["state"] = _run(store, jid, _factory(delay=0.02), tmp_path, cancelled=flag.is_set,
                             settings=RunnerSettings(report_s=0.3))
        done["at"] = time.monotonic()

    t = threading.Thread(target=run)
    t.start()
    time.sleep(1.5)
    store.cancel(jid, "test")
    flag.set()
    asked = time.monotonic()
    t.join(5)
    assert done["state"] is JobState.CANCELLED
    assert done["at"] - asked < 1.0
    rows = store.results(jid)
    assert rows and store.get(jid).progress["evaluations"] > 0   # partial results kept


def test_progress_is_reported_at_least_every_two_seconds(tmp_path):
    store = _store(tmp_path)
    jid = _submit(store, budget={"evaluations": 250})
    times = []
    state = _run(store, jid, _factory(delay=0.015), tmp_path, emit=lambda e: times.append(time.monotonic()))
    assert state is JobState.FINISHED
    gaps = np.diff(times)
    assert len(times) >= 3 and gaps.max() < 2.0, gaps


def test_a_lost_lease_stops_the_runner(tmp_path):
    """Cancelled by another process (no flag here): the next report finds the lease gone and the run stops."""
    store = _store(tmp_path)
    jid = _submit(store)
    threading.Timer(0.5, lambda: SqliteJobStore(tmp_path / "jobs.sqlite").cancel(jid, "elsewhere")).start()
    t0 = time.monotonic()
    state = _run(store, jid, _factory(delay=0.01), tmp_path, settings=RunnerSettings(report_s=0.2))
    assert state is JobState.CANCELLED and time.monotonic() - t0 < 3


def test_a_vanished_dataset_fails_the_job_with_a_clear_error(tmp_path):
    store = _store(tmp_path)
    data = tmp_path / "data"
    data.mkdir()
    params = SearchJob.from_json({"kind": "tf_search", "path": "neghip.nrrd"}).to_json()
    jid = store.submit("tf_search", params).id
    state = _run(store, jid, _factory(), data)
    job = store.get(jid)
    assert state is JobState.FAILED and job.state is JobState.FAILED
    assert "neghip.nrrd" in job.error and "no longer in the data directory" in job.error
