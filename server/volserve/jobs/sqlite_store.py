"""The embedded job store: one SQLite file in the server's state directory (WAL, busy timeout).

Every write is one ``BEGIN IMMEDIATE`` transaction: it takes the write lock
first, so the read–check–write of a state change cannot interleave with
another process's, and a process killed mid-transaction leaves nothing
behind (SQLite rolls the open transaction back from the WAL on the next
open). ``synchronous = FULL`` because results "are never lost once
reported": a commit survives an OS crash, not only a process crash, at the
price of one fsync per commit (a few per second at most here).

Claims use ``UPDATE … RETURNING`` on the highest-priority, oldest queued
row; nothing is ever deleted by a claim.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
import uuid
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from .states import JobState, check_transition
from .store import Job, JobBusy, JobEvent, JobNotFound, JobStore, LeaseLost, Reaped, ResultRow

#: How long a write waits for another process's transaction before giving up (sqlite3.OperationalError).
BUSY_TIMEOUT_MS = 10_000
SCHEMA_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    params TEXT NOT NULL,
    state TEXT NOT NULL CHECK (state IN ('queued', 'running', 'finished', 'failed', 'cancelled')),
    priority INTEGER NOT NULL DEFAULT 0,
    seq INTEGER NOT NULL,
    created REAL NOT NULL,
    started REAL,
    finished REAL,
    updated REAL,
    worker TEXT,
    lease TEXT,
    lease_expires_at REAL,
    attempts INTEGER NOT NULL DEFAULT 0,
    progress TEXT,
    error TEXT
);
CREATE INDEX IF NOT EXISTS jobs_queue ON jobs (state, priority DESC, seq);
CREATE TABLE IF NOT EXISTS job_events (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    at REAL NOT NULL,
    old TEXT,
    new TEXT NOT NULL,
    reason TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS job_events_job ON job_events (job_id, id);
CREATE TABLE IF NOT EXISTS job_checkpoints (
    job_id TEXT PRIMARY KEY REFERENCES jobs (id) ON DELETE CASCADE,
    at REAL NOT NULL,
    data TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS job_results (
    job_id TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    rank INTEGER NOT NULL,
    score REAL NOT NULL,
    data TEXT NOT NULL,
    thumbnail BLOB,
    PRIMARY KEY (job_id, rank)
);
"""

_COLUMNS = ("id, kind, params, state, priority, created, started, finished, updated, worker, lease, "
            "lease_expires_at, attempts, progress, error")


def _dumps(value: Any) -> str:
    # allow_nan=False: NaN/Infinity are not JSON, and a client's strict parser would reject the row later.
    return json.dumps(value, allow_nan=False, separators=(",", ":"))


def _job(row: sqlite3.Row | tuple) -> Job:
    (jid, kind, params, state, priority, created, started, finished, updated, worker, lease, expires, attempts,
     progress, error) = row
    return Job(id=jid, kind=kind, params=json.loads(params), state=JobState(state), priority=priority,
               created=created, started=started, finished=finished, updated=updated, worker=worker, lease=lease,
               lease_expires_at=expires, attempts=attempts,
               progress=None if progress is None else json.loads(progress), error=error)


class SqliteJobStore(JobStore):
    """:class:`JobStore` on one SQLite file; one connection per store object, shared by its threads under a lock.

    ``clock`` returns seconds since the epoch (tests pass a fake one to expire leases).
    """

    def __init__(self, path: str | Path, clock: Callable[[], float] = time.time) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.clock = clock
        self._lock = threading.Lock()
        self._db = sqlite3.connect(self.path, timeout=BUSY_TIMEOUT_MS / 1000, isolation_level=None,
                                   check_same_thread=False)
        self._db.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
        self._db.execute("PRAGMA journal_mode = WAL")
        self._db.execute("PRAGMA synchronous = FULL")
        self._db.execute("PRAGMA foreign_keys = ON")
        with self._tx() as db:
            for stmt in filter(None, (s.strip() for s in _SCHEMA.split(";"))):
                db.execute(stmt)
            version = db.execute("PRAGMA user_version").fetchone()[0]
            if version not in (0, SCHEMA_VERSION):
                raise RuntimeError(f"{self.path}: job store schema {version} is newer than this server's")
            db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                yield self._db
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            else:
                self._db.execute("COMMIT")

    def close(self) -> None:
        with self._lock:
            self._db.close()

    # -- helpers (inside a transaction) -------------------------------------------------------------------------
    def _row(self, db: sqlite3.Connection, job_id: str) -> Job:
        row = db.execute(f"SELECT {_COLUMNS} FROM jobs WHERE id = ?", (job_id,)).fetchone()
        if row is None:
            raise JobNotFound(job_id)
        return _job(row)

    def _event(self, db: sqlite3.Connection, job_id: str, old: JobState | None, new: JobState, reason: str,
               at: float) -> None:
        db.execute("INSERT INTO job_events (job_id, at, old, new, reason) VALUES (?, ?, ?, ?, ?)",
                   (job_id, at, None if old is None else old.value, new.value, reason))

    def _leased(self, db: sqlite3.Connection, job_id: str, lease: str) -> Job:
        job = self._row(db, job_id)
        if job.state is not JobState.RUNNING or job.lease != lease:
            raise LeaseLost(f"job {job_id}: the lease is no longer held (job is {job.state.value})")
        return job

    def _move(self, db: sqlite3.Connection, job: Job, new: JobState, reason: str, now: float,
              **columns: Any) -> None:
        check_transition(job.state, new, job.id)
        sets = {"state": new.value, "updated": now, **columns}
        db.execute(f"UPDATE jobs SET {', '.join(f'{k} = ?' for k in sets)} WHERE id = ? AND state = ?",
                   (*sets.values(), job.id, job.state.value))
        self._event(db, job.id, job.state, new, reason, now)

    def _replace_results(self, db: sqlite3.Connection, job_id: str, rows: Iterable[ResultRow]) -> None:
        db.execute("DELETE FROM job_results WHERE job_id = ?", (job_id,))
        for r in rows:
            db.execute("INSERT INTO job_results (job_id, rank, score, data, thumbnail) VALUES (?, ?, ?, ?, ?)",
                       (job_id, int(r.rank), float(r.score), _dumps(r.data), r.thumbnail))

    # -- interface ----------------------------------------------------------------------------------------------
    def submit(self, kind: str, params: dict[str, Any], priority: int = 0) -> Job:
        job_id = f"j-{uuid.uuid4().hex}"   # unguessable, and recognisable as a job's in logs
        now = self.clock()
        with self._tx() as db:
            seq = db.execute("SELECT COALESCE(MAX(seq), 0) + 1 FROM jobs").fetchone()[0]
            db.execute("INSERT INTO jobs (id, kind, params, state, priority, seq, created, updated) "
                       "VALUES (?, ?, ?, 'queued', ?, ?, ?, ?)",
                       (job_id, kind, _dumps(params), int(priority), seq, now, now))
            self._event(db, job_id, None, JobState.QUEUED, "submitted", now)
            return self._row(db, job_id)

    def get(self, job_id: str) -> Job:
        with self._lock:
            return self._row(self._db, job_id)

    def list(self, state: JobState | str | None = None) -> list[Job]:
        with self._lock:
            if state is None:
                rows = self._db.execute(f"SELECT {_COLUMNS} FROM jobs ORDER BY seq").fetchall()
            else:
                rows = self._db.execute(f"SELECT {_COLUMNS} FROM jobs WHERE state = ? ORDER BY seq",
                                        (JobState(state).value,)).fetchall()
        return [_job(r) for r in rows]

    def claim(self, worker: str, lease_s: float) -> Job | None:
        now = self.clock()
        lease = uuid.uuid4().hex
        with self._tx() as db:
            row = db.execute(
                f"UPDATE jobs SET state = 'running', worker = ?, lease = ?, lease_expires_at = ?, "
                f"attempts = attempts + 1, started = COALESCE(started, ?), updated = ? "
                f"WHERE id = (SELECT id FROM jobs WHERE state = 'queued' ORDER BY priority DESC, seq LIMIT 1) "
                f"RETURNING {_COLUMNS}", (worker, lease, now + lease_s, now, now)).fetchone()
            if row is None:
                return None
            job = _job(row)
            self._event(db, job.id, JobState.QUEUED, JobState.RUNNING,
                        f"claimed by {worker} (attempt {job.attempts})", now)
            return job

    def heartbeat(self, job_id: str, lease: str, lease_s: float, progress: dict[str, Any] | None = None) -> bool:
        now = self.clock()
        with self._tx() as db:
            if progress is None:
                cur = db.execute("UPDATE jobs SET lease_expires_at = ?, updated = ? "
                                 "WHERE id = ? AND state = 'running' AND lease = ?", (now + lease_s, now, job_id, lease))
            else:
                cur = db.execute("UPDATE jobs SET lease_expires_at = ?, updated = ?, progress = ? "
                                 "WHERE id = ? AND state = 'running' AND lease = ?",
                                 (now + lease_s, now, _dumps(progress), job_id, lease))
            if cur.rowcount == 0:
                self._row(db, job_id)            # JobNotFound for an unknown id; False for a lost lease
            return cur.rowcount == 1

    def _save_checkpoint(self, db: sqlite3.Connection, job_id: str, text: str, now: float) -> None:
        db.execute("INSERT INTO job_checkpoints (job_id, at, data) VALUES (?, ?, ?) "
                   "ON CONFLICT (job_id) DO UPDATE SET at = excluded.at, data = excluded.data", (job_id, now, text))

    def save_checkpoint(self, job_id: str, lease: str, data: dict[str, Any]) -> None:
        now = self.clock()
        text = _dumps(data)
        with self._tx() as db:
            self._leased(db, job_id, lease)
            self._save_checkpoint(db, job_id, text, now)

    def checkpoint(self, job_id: str) -> dict[str, Any] | None:
        with self._lock:
            self._row(self._db, job_id)
            row = self._db.execute("SELECT data FROM job_checkpoints WHERE job_id = ?", (job_id,)).fetchone()
        return None if row is None else json.loads(row[0])

    def put_results(self, job_id: str, lease: str, rows: Iterable[ResultRow],
                    progress: dict[str, Any] | None = None, checkpoint: dict[str, Any] | None = None,
                    lease_s: float | None = None) -> None:
        now = self.clock()
        text = None if checkpoint is None else _dumps(checkpoint)
        with self._tx() as db:
            self._leased(db, job_id, lease)
            self._replace_results(db, job_id, rows)
            if text is not None:
                self._save_checkpoint(db, job_id, text, now)
            if progress is not None:
                db.execute("UPDATE jobs SET progress = ?, updated = ? WHERE id = ?", (_dumps(progress), now, job_id))
            if lease_s is not None:
                db.execute("UPDATE jobs SET lease_expires_at = ?, updated = ? WHERE id = ?",
                           (now + lease_s, now, job_id))

    def finish(self, job_id: str, lease: str, rows: Iterable[ResultRow] | None = None,
               progress: dict[str, Any] | None = None) -> Job:
        now = self.clock()
        with self._tx() as db:
            job = self._row(db, job_id)
            check_transition(job.state, JobState.FINISHED, job_id)
            self._leased(db, job_id, lease)
            if rows is not None:
                self._replace_results(db, job_id, rows)
            extra = {} if progress is None else {"progress": _dumps(progress)}
            self._move(db, job, JobState.FINISHED, "finished", now, finished=now, lease=None,
                       lease_expires_at=None, **extra)
            return self._row(db, job_id)

    def fail(self, job_id: str, lease: str, error: str) -> Job:
        now = self.clock()
        with self._tx() as db:
            job = self._row(db, job_id)
            check_transition(job.state, JobState.FAILED, job_id)
            self._leased(db, job_id, lease)
            self._move(db, job, JobState.FAILED, f"failed: {error}", now, finished=now, error=error, lease=None,
                       lease_expires_at=None)
            return self._row(db, job_id)

    def cancel(self, job_id: str, reason: str = "cancelled") -> Job:
        now = self.clock()
        with self._tx() as db:
            job = self._row(db, job_id)
            self._move(db, job, JobState.CANCELLED, reason, now, finished=now, lease=None, lease_expires_at=None)
            return self._row(db, job_id)

    def delete(self, job_id: str) -> None:
        with self._tx() as db:
            job = self._row(db, job_id)
            if job.state is JobState.RUNNING:
                raise JobBusy(f"job {job_id} is running; cancel it first")
            db.execute("DELETE FROM jobs WHERE id = ?", (job_id,))

    def results(self, job_id: str) -> list[ResultRow]:
        with self._lock:
            self._row(self._db, job_id)
            rows = self._db.execute("SELECT rank, score, data, thumbnail FROM job_results WHERE job_id = ? "
                                    "ORDER BY rank", (job_id,)).fetchall()
        return [ResultRow(rank, score, json.loads(data), thumb) for rank, score, data, thumb in rows]

    def thumbnail(self, job_id: str, rank: int) -> bytes | None:
        with self._lock:
            self._row(self._db, job_id)
            row = self._db.execute("SELECT thumbnail FROM job_results WHERE job_id = ? AND rank = ?",
                                   (job_id, int(rank))).fetchone()
        return None if row is None else row[0]

    def events(self, job_id: str) -> list[JobEvent]:
        with self._lock:
            self._row(self._db, job_id)
            rows = self._db.execute("SELECT at, old, new, reason FROM job_events WHERE job_id = ? ORDER BY id",
                                    (job_id,)).fetchall()
        return [JobEvent(job_id, at, None if old is None else JobState(old), JobState(new), reason)
                for at, old, new, reason in rows]

    def reap(self, max_attempts: int = 3) -> list[Reaped]:
        now = self.clock()
        out = []
        with self._tx() as db:
            rows = db.execute(f"SELECT {_COLUMNS} FROM jobs WHERE state = 'running' AND lease_expires_at < ? "
                              "ORDER BY seq", (now,)).fetchall()
            for row in rows:
                job = _job(row)
                why = (f"lease of {job.worker} expired {now - job.lease_expires_at:.1f} s ago "
                       f"(attempt {job.attempts} of {max_attempts})")
                if job.attempts < max_attempts:
                    self._move(db, job, JobState.QUEUED, f"requeued: {why}", now, worker=None, lease=None,
                               lease_expires_at=None)
                    out.append(Reaped(job.id, JobState.QUEUED, why))
                else:
                    error = f"gave up: {why}"
                    self._move(db, job, JobState.FAILED, error, now, finished=now, error=error, lease=None,
                               lease_expires_at=None)
                    out.append(Reaped(job.id, JobState.FAILED, error))
        return out
