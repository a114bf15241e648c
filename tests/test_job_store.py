"""Contract suite of the job store, run against every backend (huey's tests/test_storage.py pattern).

Only SQLite exists today; a new backend adds one entry to BACKENDS and must pass all of it.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from volserve.jobs import (IllegalTransition, JobBusy, JobNotFound, JobState, LeaseLost, ResultRow,
                           check_transition)
from volserve.jobs.sqlite_store import SqliteJobStore
from volserve.jobs.states import TERMINAL, TRANSITIONS

SERVER = str(Path(__file__).resolve().parents[1] / "server")


class FakeClock:
    def __init__(self, t: float = 1_000_000.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def _sqlite(tmp_path: Path, clock):
    return SqliteJobStore(tmp_path / "state" / "jobs.db", clock=clock)


BACKENDS = {"sqlite": _sqlite}


@pytest.fixture(params=sorted(BACKENDS))
def backend(request):
    return BACKENDS[request.param]


@pytest.fixture
def clock():
    return FakeClock()


@pytest.fixture
def store(backend, tmp_path, clock):
    s = backend(tmp_path, clock)
    yield s
    s.close()


def _rows(n: int, base: float = 1.0) -> list[ResultRow]:
    return [ResultRow(rank=k + 1, score=base - 0.1 * k, data={"tf": {"basis": {"kind": "gaussian", "mu": k / 10}}},
                      thumbnail=bytes([k]) * 4) for k in range(n)]


# -- the transition table ------------------------------------------------------------------------------------

def test_transition_table():
    assert check_transition("queued", "running") is JobState.RUNNING
    assert check_transition("running", "queued") is JobState.QUEUED          # lease expiry
    for old in JobState:
        for new in JobState:
            if new in TRANSITIONS[old]:
                check_transition(old, new)
            else:
                with pytest.raises(IllegalTransition):
                    check_transition(old, new)
    assert TERMINAL == {JobState.FINISHED, JobState.FAILED, JobState.CANCELLED}


# -- lifecycle ----------------------------------------------------------------------------------------------

def test_submit_claim_finish_with_results_in_one_step(store, clock):
    job = store.submit("tf_search", {"path": "neghip.nrrd", "basis": "gaussian", "seed": 1})
    assert job.state is JobState.QUEUED and job.attempts == 0 and job.params["seed"] == 1
    clock.t += 1
    claimed = store.claim("w1", lease_s=30)
    assert claimed.id == job.id and claimed.state is JobState.RUNNING and claimed.attempts == 1
    assert claimed.lease and claimed.lease_expires_at == clock.t + 30 and claimed.started == clock.t
    assert store.claim("w2", lease_s=30) is None                                 # nothing else queued
    store.put_results(job.id, claimed.lease, _rows(2), progress={"fraction": 0.5})
    assert [r.rank for r in store.results(job.id)] == [1, 2]                     # partial results readable
    assert store.get(job.id).progress == {"fraction": 0.5}
    done = store.finish(job.id, claimed.lease, _rows(3), progress={"fraction": 1.0})
    assert done.state is JobState.FINISHED and done.finished == clock.t and done.lease is None
    res = store.results(job.id)
    assert [(r.rank, r.score) for r in res] == [(1, 1.0), (2, 0.9), (3, 0.8)]
    assert res[1].data["tf"]["basis"]["mu"] == 0.1 and store.thumbnail(job.id, 3) == bytes([2]) * 4
    assert store.thumbnail(job.id, 9) is None
    assert [(e.old, e.new) for e in store.events(job.id)] == [
        (None, JobState.QUEUED), (JobState.QUEUED, JobState.RUNNING), (JobState.RUNNING, JobState.FINISHED)]
    json.dumps(done.to_json())
    assert "lease" not in done.to_json()


def test_illegal_moves_raise_and_change_nothing(store):
    job = store.submit("tf_search", {})
    lease = store.claim("w1", 30).lease
    store.finish(job.id, lease)
    for call in (lambda: store.cancel(job.id), lambda: store.finish(job.id, lease),
                 lambda: store.fail(job.id, lease, "x")):
        with pytest.raises(IllegalTransition):
            call()
    assert store.get(job.id).state is JobState.FINISHED
    queued = store.submit("tf_search", {})
    with pytest.raises(IllegalTransition):
        store.finish(queued.id, "no-lease")                                     # queued → finished
    with pytest.raises(JobNotFound):
        store.get("nope")
    with pytest.raises(JobNotFound):
        store.heartbeat("nope", "x", 1)


def test_priority_order_then_first_come_first_served(store, clock):
    ids = {}
    for name, prio in (("a", 0), ("b", 5), ("c", 0), ("d", 5), ("e", -1)):
        clock.t += 1
        ids[store.submit("tf_search", {"name": name}, priority=prio).id] = name
    order = []
    while (job := store.claim("w", 30)) is not None:
        order.append(ids[job.id])
    assert order == ["b", "d", "a", "c", "e"]
    assert len(store.list()) == 5 and len(store.list("running")) == 5        # a claim never deletes a job


def test_heartbeat_extends_only_while_running_under_the_lease(store, clock):
    job = store.submit("tf_search", {})
    lease = store.claim("w1", 10).lease
    clock.t += 5
    assert store.heartbeat(job.id, lease, 10, progress={"fraction": 0.1})
    assert store.get(job.id).lease_expires_at == clock.t + 10
    assert not store.heartbeat(job.id, "someone-else", 10)
    store.cancel(job.id, "cancelled by user")
    assert not store.heartbeat(job.id, lease, 10)                               # cancelled: no extension
    assert store.get(job.id).lease_expires_at is None
    with pytest.raises(LeaseLost):
        store.put_results(job.id, lease, _rows(1))
    with pytest.raises(LeaseLost):
        store.save_checkpoint(job.id, lease, {"x": 1})


def test_cancel_keeps_partial_results(store):
    job = store.submit("tf_search", {})
    lease = store.claim("w1", 30).lease
    store.put_results(job.id, lease, _rows(4))
    cancelled = store.cancel(job.id, "cancelled by user")
    assert cancelled.state is JobState.CANCELLED
    assert len(store.results(job.id)) == 4
    with pytest.raises(IllegalTransition):
        store.finish(job.id, lease, _rows(5))                                   # the worker's late finish
    assert len(store.results(job.id)) == 4
    assert store.events(job.id)[-1].reason == "cancelled by user"
    assert store.cancel(store.submit("tf_search", {}).id).state is JobState.CANCELLED    # queued → cancelled


def test_reaper_requeues_then_fails_and_records_why(store, clock):
    job = store.submit("tf_search", {})
    first = store.claim("w1", 10)
    clock.t += 5
    assert store.reap() == []                                                   # not expired yet
    clock.t += 6
    reaped = store.reap(max_attempts=2)
    assert [(r.job_id, r.new) for r in reaped] == [(job.id, JobState.QUEUED)]
    assert "w1" in reaped[0].reason and "expired" in reaped[0].reason
    assert store.get(job.id).state is JobState.QUEUED
    assert "requeued" in store.events(job.id)[-1].reason
    with pytest.raises(IllegalTransition):
        store.finish(job.id, first.lease)                                       # the old worker is fenced off
    second = store.claim("w2", 10)
    assert second.id == job.id and second.attempts == 2 and second.lease != first.lease
    with pytest.raises(LeaseLost):
        store.put_results(job.id, first.lease, _rows(1))                        # running, but not its lease
    clock.t += 11
    reaped = store.reap(max_attempts=2)
    assert [r.new for r in reaped] == [JobState.FAILED]
    failed = store.get(job.id)
    assert failed.state is JobState.FAILED and "expired" in failed.error and "w2" in failed.error


def test_checkpoints_round_trip_json(store):
    job = store.submit("tf_search", {})
    lease = store.claim("w1", 30).lease
    assert store.checkpoint(job.id) is None
    data = {"version": 1, "rng": {"state": {"state": 2**127 + 12345, "inc": 7}}, "x": [0.1, 1 / 3]}
    store.save_checkpoint(job.id, lease, data)
    store.save_checkpoint(job.id, lease, {**data, "round": 2})
    assert store.checkpoint(job.id) == {**data, "round": 2}                     # big ints and floats exact
    with pytest.raises(ValueError):
        store.save_checkpoint(job.id, lease, {"score": float("nan")})           # not JSON: refused
    assert store.checkpoint(job.id)["round"] == 2
    store.put_results(job.id, lease, _rows(2), checkpoint={"round": 3})      # results and checkpoint together
    assert store.checkpoint(job.id) == {"round": 3} and len(store.results(job.id)) == 2
    with pytest.raises(ValueError):
        store.put_results(job.id, lease, _rows(5), checkpoint={"bad": float("inf")})
    assert store.checkpoint(job.id) == {"round": 3} and len(store.results(job.id)) == 2   # neither changed


def test_delete(store):
    job = store.submit("tf_search", {})
    lease = store.claim("w1", 30).lease
    store.put_results(job.id, lease, _rows(2))
    store.save_checkpoint(job.id, lease, {"a": 1})
    with pytest.raises(JobBusy):
        store.delete(job.id)
    store.cancel(job.id)
    store.delete(job.id)
    with pytest.raises(JobNotFound):
        store.results(job.id)
    assert store.list() == []


def test_state_survives_reopening(backend, tmp_path, clock):
    s = backend(tmp_path, clock)
    job = s.submit("tf_search", {"seed": 3}, priority=2)
    lease = s.claim("w1", 30).lease
    s.put_results(job.id, lease, _rows(2))
    s.close()
    s2 = backend(tmp_path, clock)
    again = s2.get(job.id)
    assert again.state is JobState.RUNNING and again.params == {"seed": 3} and again.lease == lease
    assert len(s2.results(job.id)) == 2
    s2.close()


# -- several processes -------------------------------------------------------------------------------------

_CLAIMER = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, sys.argv[1])
    from volserve.jobs.sqlite_store import SqliteJobStore
    s = SqliteJobStore(sys.argv[2])
    got = []
    while (job := s.claim(sys.argv[3], 60)) is not None:
        got.append(job.id)
        s.finish(job.id, job.lease)
    print(json.dumps(got))
""")


def test_concurrent_claims_never_hand_out_a_job_twice(tmp_path):
    db = tmp_path / "jobs.db"
    s = SqliteJobStore(db)
    ids = {s.submit("tf_search", {"k": k}).id for k in range(40)}
    procs = [subprocess.Popen([sys.executable, "-c", _CLAIMER, SERVER, str(db), f"w{i}"], stdout=subprocess.PIPE,
                              text=True) for i in range(3)]
    claimed = [json.loads(p.communicate(timeout=120)[0]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    flat = [j for c in claimed for j in c]
    assert sorted(flat) == sorted(ids)                                          # each exactly once
    assert all(j.state is JobState.FINISHED for j in s.list())
    s.close()


_KILLED_MID_TRANSACTION = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    sys.path.insert(0, sys.argv[1])
    from volserve.jobs.sqlite_store import SqliteJobStore
    from volserve.jobs import ResultRow
    s = SqliteJobStore(sys.argv[2])
    def rows():
        for k in range(50):
            if k == 3:
                Path(sys.argv[5]).write_text("inside")   # three rows written, transaction still open
                time.sleep(120)
            yield ResultRow(rank=k + 1, score=10.0 - k, data={"k": k})
    getattr(s, sys.argv[6])(sys.argv[3], sys.argv[4], rows())
""")


@pytest.mark.parametrize("call", ["finish", "put_results"])
def test_kill_9_mid_transaction_leaves_the_store_consistent(tmp_path, call):
    db = tmp_path / "jobs.db"
    s = SqliteJobStore(db)
    job = s.submit("tf_search", {})
    lease = s.claim("w1", 600).lease
    s.put_results(job.id, lease, _rows(2, base=5.0))                            # already reported
    s.save_checkpoint(job.id, lease, {"round": 7})
    marker = tmp_path / "inside"
    child = subprocess.Popen([sys.executable, "-c", _KILLED_MID_TRANSACTION, SERVER, str(db), job.id, lease,
                              str(marker), call])
    deadline = time.monotonic() + 60
    while not marker.exists():
        assert child.poll() is None, "the child died before reaching the transaction"
        assert time.monotonic() < deadline
        time.sleep(0.02)
    os.kill(child.pid, signal.SIGKILL)
    child.wait(timeout=30)
    assert child.returncode == -signal.SIGKILL
    with sqlite3.connect(db) as raw:
        assert raw.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    after = SqliteJobStore(db)
    j = after.get(job.id)
    assert j.state is JobState.RUNNING and j.lease == lease                     # the finish never happened
    assert [(r.rank, r.score) for r in after.results(job.id)] == [(1, 5.0), (2, 4.9)]   # old rows intact
    assert after.checkpoint(job.id) == {"round": 7}
    assert [e.new for e in after.events(job.id)] == [JobState.QUEUED, JobState.RUNNING]
    done = after.finish(job.id, lease, _rows(3))                                # and the store still works
    assert done.state is JobState.FINISHED and len(after.results(job.id)) == 3
    after.close()
    s.close()
