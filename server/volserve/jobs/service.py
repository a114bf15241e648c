"""The server's job service: the store, the executor and the notification topics, as the handlers use them.

Job notifications go through the server-wide bus (:mod:`volserve.net.bus`), one
topic per job (``job.<id>``), retained, so any number of connections can watch
one job, a late subscriber gets the latest state at once, and a slow reader
gets the newest progress instead of a backlog:

* ``job.progress {id, state, progress}`` whenever a worker commits a report
  (every ``report_s``, at least every 2 s while the job runs) and on every
  state change short of the end (queued again after a crash);
* ``job.finished {id, state, progress, error?, results}`` once it ends
  (finished, failed or cancelled).

Every store call runs in a thread: the SQLite commits fsync.
"""

from __future__ import annotations

import asyncio
import logging
from pathlib import Path
from typing import Any

from .config import JobsConfig
from .executor import JobExecutor
from .spec import SearchJob
from .sqlite_store import SqliteJobStore
from .states import TERMINAL, JobState
from .store import Job, ResultRow

log = logging.getLogger("volserve.jobs")

#: The store's file inside the server's state directory.
STORE_FILE = "jobs.sqlite"

EMPTY_PROGRESS = {"fraction": 0.0, "evaluations": 0, "best_score": None, "eta_s": None, "budget_exhausted": False}


def topic(job_id: str) -> str:
    return f"job.{job_id}"


def job_json(job: Job) -> dict[str, Any]:
    """``jobs.get``'s view of a job: progress always present (zeros before the first report)."""
    out = job.to_json()
    out["progress"] = {**EMPTY_PROGRESS, **(job.progress or {})}
    return out


class JobService:
    """Args:
        state_dir: the store lives in ``state_dir/jobs.sqlite``.
        bus: the server's notification bus (:class:`volserve.net.bus.Bus`).
        data_dir, config: for the executor; ``config.workers == 0`` or ``run=False`` queues without running
            (protocol tests, a gateway that only accepts jobs).
    """

    def __init__(self, state_dir: Path, bus: Any, data_dir: Path | None = None, config: JobsConfig | None = None,
                 *, run: bool = True, engine_factory: str | None = None, engine_kwargs: dict | None = None) -> None:
        self.path = Path(state_dir) / STORE_FILE
        self.store = SqliteJobStore(self.path)
        self.bus = bus
        self.config = config or JobsConfig()
        self.executor: JobExecutor | None = None
        if run and self.config.workers > 0 and data_dir is not None:
            kw = {} if engine_factory is None else {"engine_factory": engine_factory}
            self.executor = JobExecutor(self.store, self.path, Path(data_dir), self.config, self,
                                        engine_kwargs=engine_kwargs, **kw)
        self._ended: set[str] = set()
        #: topics this process published (retained): a subscriber to any other job gets its state published
        self._published: set[str] = set()

    async def start(self) -> None:
        if self.executor is not None:
            await self.executor.start()

    async def close(self) -> None:
        if self.executor is not None:
            await self.executor.close()
        self.store.close()

    # -- requests --------------------------------------------------------------------------------------------
    async def submit(self, spec: SearchJob, priority: int = 0) -> Job:
        job = await asyncio.to_thread(self.store.submit, "tf_search", spec.to_json(), priority)
        self._publish(job)
        if self.executor is not None:
            self.executor.wake()
        return job

    async def get(self, job_id: str) -> Job:
        return await asyncio.to_thread(self.store.get, job_id)

    async def list(self, state: str | None = None) -> list[Job]:
        return await asyncio.to_thread(self.store.list, state)

    async def cancel(self, job_id: str, reason: str = "cancelled by a client") -> Job:
        """Cancel a queued or running job (idempotent for ended jobs: returns them as they are).

        The store's state changes at once (the job leaves the queue, and its worker's next report finds
        the lease gone); the worker is also told directly, so it stops within one evaluation.
        """
        def move() -> Job:
            job = self.store.get(job_id)
            if job.state in TERMINAL:
                return job
            try:
                return self.store.cancel(job_id, reason)
            except ValueError:  # it ended between the two reads
                return self.store.get(job_id)

        job = await asyncio.to_thread(move)
        if self.executor is not None:
            self.executor.cancel(job_id)
        self._publish(job)
        return job

    async def delete(self, job_id: str) -> None:
        """Raises JobBusy (running: cancel first), JobNotFound."""
        await asyncio.to_thread(self.store.delete, job_id)
        self.bus.forget(topic(job_id))
        self._ended.discard(job_id)
        self._published.discard(topic(job_id))

    async def results(self, job_id: str) -> tuple[Job, list[ResultRow]]:
        def read() -> tuple[Job, list[ResultRow]]:
            return self.store.get(job_id), self.store.results(job_id)
        return await asyncio.to_thread(read)

    async def thumbnail(self, job_id: str, rank: int) -> bytes | None:
        return await asyncio.to_thread(self.store.thumbnail, job_id, rank)

    # -- notifications ---------------------------------------------------------------------------------------
    def ensure_published(self, job: Job) -> None:
        """Give a new subscriber the job's state: retained on the bus unless this process never published it
        (a job from before a restart, or one that never changed since)."""
        if topic(job.id) not in self._published:
            self._publish(job)

    def _publish(self, job: Job) -> None:
        self._published.add(topic(job.id))
        data = job_json(job)
        if job.state in TERMINAL:
            self._ended.add(job.id)
            params = {"id": job.id, "state": job.state.value, "progress": data["progress"]}
            if job.error is not None:
                params["error"] = job.error
            self.bus.publish(topic(job.id), "job.finished", params, retain=True)
        else:
            self._ended.discard(job.id)
            self.bus.publish(topic(job.id), "job.progress",
                             {"id": job.id, "state": job.state.value, "progress": data["progress"]}, retain=True)

    async def publish_current(self, job_id: str) -> None:
        try:
            job = await asyncio.to_thread(self.store.get, job_id)
        except KeyError:
            return
        self._publish(job)

    # Hooks of the executor.
    def claimed(self, job_id: str) -> None:
        asyncio.ensure_future(self.publish_current(job_id))

    def progress(self, job_id: str, progress: dict) -> None:
        if job_id in self._ended:
            return  # a report committed just before a cancel arrived after it: the job is over
        self._published.add(topic(job_id))
        self.bus.publish(topic(job_id), "job.progress",
                         {"id": job_id, "state": JobState.RUNNING.value, "progress": {**EMPTY_PROGRESS, **progress}},
                         retain=True)

    async def ended(self, job_id: str) -> None:
        await self.publish_current(job_id)

    async def changed(self, job_id: str) -> None:
        await self.publish_current(job_id)
