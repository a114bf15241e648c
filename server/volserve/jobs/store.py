"""The job store interface: durable jobs, leases, checkpoints and results, independent of the backend.

A worker :meth:`~JobStore.claim`\\ s the most urgent queued job and gets a
*lease*: a token valid until ``lease_expires_at``. Every worker-side call
(heartbeat, checkpoint, results, finish, fail) names the lease, so a worker
whose lease the reaper took back (and maybe handed to another worker) can no
longer write: its calls raise :class:`LeaseLost`. The heartbeat extends the
lease only while the job is running under that lease. :meth:`~JobStore.reap`
requeues (or, out of attempts, fails) jobs whose lease expired and records why.

Guarantees every backend keeps (``tests/test_job_store.py`` is the contract
suite): state changes follow :mod:`.states`; a result set and the state change
that goes with it commit together or not at all; a claim never deletes or
copies a job; all data is JSON (never pickle); queued jobs run in priority
order (higher first), equal priorities first come, first served.

Backends: :class:`volserve.jobs.sqlite_store.SqliteJobStore` (embedded, WAL).
A server-based backend (PostgreSQL, ``SELECT … FOR UPDATE SKIP LOCKED``
claims) implements the same interface.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from .states import JobState


class JobStoreError(Exception):
    """Base of the store's errors."""


class JobNotFound(JobStoreError, KeyError):
    def __init__(self, job_id: str) -> None:
        super().__init__(f"no job {job_id!r}")
        self.job_id = job_id

    def __str__(self) -> str:
        return self.args[0]


class LeaseLost(JobStoreError):
    """The caller's lease is no longer the job's: it expired and was taken back, or the job left ``running``."""


class JobBusy(JobStoreError):
    """The operation needs a job that is not running (e.g. delete: cancel it first)."""


@dataclass(frozen=True)
class Job:
    id: str
    kind: str
    params: dict[str, Any]
    state: JobState
    priority: int
    created: float
    started: float | None = None
    finished: float | None = None
    updated: float | None = None
    worker: str | None = None
    lease: str | None = None
    lease_expires_at: float | None = None
    attempts: int = 0
    progress: dict[str, Any] | None = None
    error: str | None = None

    def to_json(self) -> dict[str, Any]:
        """The ``jobs.get`` view (no lease token: that is the worker's secret)."""
        out = {"id": self.id, "kind": self.kind, "params": self.params, "state": self.state.value,
               "priority": self.priority, "created": self.created, "started": self.started,
               "finished": self.finished, "attempts": self.attempts, "progress": self.progress}
        if self.error is not None:
            out["error"] = self.error
        return out


@dataclass(frozen=True)
class ResultRow:
    """One ranked result: ``data`` is JSON (TF, parameters, group, …), ``thumbnail`` encoded image bytes."""

    rank: int
    score: float
    data: dict[str, Any] = field(default_factory=dict)
    thumbnail: bytes | None = None


@dataclass(frozen=True)
class JobEvent:
    """One recorded state change and why it happened."""

    job_id: str
    at: float
    old: JobState | None
    new: JobState
    reason: str


@dataclass(frozen=True)
class Reaped:
    job_id: str
    new: JobState
    reason: str


class JobStore(ABC):
    """See the module docstring. Every method is safe to call from several processes at once."""

    @abstractmethod
    def submit(self, kind: str, params: dict[str, Any], priority: int = 0) -> Job: ...

    @abstractmethod
    def get(self, job_id: str) -> Job:
        """Raises JobNotFound."""

    @abstractmethod
    def list(self, state: JobState | str | None = None) -> list[Job]:
        """Jobs (optionally in one state), oldest first."""

    @abstractmethod
    def claim(self, worker: str, lease_s: float) -> Job | None:
        """Move the most urgent queued job to running under a new lease; None when the queue is empty."""

    @abstractmethod
    def heartbeat(self, job_id: str, lease: str, lease_s: float, progress: dict[str, Any] | None = None) -> bool:
        """Extend the lease to now + ``lease_s`` (and record progress) if the job still runs under ``lease``."""

    @abstractmethod
    def save_checkpoint(self, job_id: str, lease: str, data: dict[str, Any]) -> None:
        """Replace the job's checkpoint. Raises LeaseLost."""

    @abstractmethod
    def checkpoint(self, job_id: str) -> dict[str, Any] | None: ...

    @abstractmethod
    def put_results(self, job_id: str, lease: str, rows: Iterable[ResultRow],
                    progress: dict[str, Any] | None = None, checkpoint: dict[str, Any] | None = None,
                    lease_s: float | None = None) -> None:
        """Replace the job's (partial) results while it runs. Raises LeaseLost.

        A ``checkpoint`` given here commits in the same transaction, so a job resumed after a crash
        never restarts from a state older than the results it had reported; ``lease_s`` extends the
        lease in it too (a report is also a heartbeat: one commit, one fsync).
        """

    @abstractmethod
    def finish(self, job_id: str, lease: str, rows: Iterable[ResultRow] | None = None,
               progress: dict[str, Any] | None = None) -> Job:
        """running → finished; ``rows`` (if given) replace the results in the same transaction.

        Raises LeaseLost, IllegalTransition (e.g. the job was cancelled meanwhile).
        """

    @abstractmethod
    def fail(self, job_id: str, lease: str, error: str) -> Job:
        """running → failed with ``error``. Raises LeaseLost, IllegalTransition."""

    @abstractmethod
    def cancel(self, job_id: str, reason: str = "cancelled") -> Job:
        """queued|running → cancelled, keeping partial results. Raises IllegalTransition for terminal jobs."""

    @abstractmethod
    def delete(self, job_id: str) -> None:
        """Remove a job that is not running, with its results, checkpoint and events. Raises JobBusy."""

    @abstractmethod
    def results(self, job_id: str) -> list[ResultRow]:
        """Results by rank (thumbnails included)."""

    @abstractmethod
    def thumbnail(self, job_id: str, rank: int) -> bytes | None: ...

    @abstractmethod
    def events(self, job_id: str) -> list[JobEvent]: ...

    @abstractmethod
    def reap(self, max_attempts: int = 3) -> list[Reaped]:
        """Requeue running jobs whose lease expired (failed after ``max_attempts`` claims), recording why."""

    def close(self) -> None:
        """Release the backend's connections."""
