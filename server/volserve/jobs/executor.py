"""The gateway side of job execution: N supervised worker processes that claim jobs, and the reaper.

Each *slot* is one :class:`~volserve.proc.Supervisor` running
:class:`~volserve.jobs.worker.JobEngine` in a child process (its own EGL
context, lower priority, ``LP_NUM_THREADS``). A slot idles until woken (a
submit, a reaped job, a finished job) or until ``poll_s`` passes, looks whether
anything is queued, and if so asks its child to ``work``: the child claims the
most urgent job itself (priority order, then age: the store's claim) and runs
it to the end, sending events (claimed, progress) that the executor turns into
bus notifications through the :class:`Hooks`.

Nothing here blocks the event loop: store calls run in threads, workers in
processes. A child that dies mid-job leaves the job running under a lease
nobody renews; the reaper requeues it once the lease expires, and a slot
resumes it from its checkpoint. The same happens after a kill -9 of the whole
server: the restarted gateway reaps at start and then every ``reap_s``.
"""

from __future__ import annotations

import asyncio
import logging
import os
import socket
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from ..proc import Call, Cancelled, ChildSpec, Supervisor, WorkerError
from .config import JobsConfig
from .store import JobStore

log = logging.getLogger("volserve.jobs.executor")

DEFAULT_ENGINE = "volserve.jobs.worker:JobEngine"


class Hooks(Protocol):
    """What the executor tells the job service (which publishes notifications)."""

    def claimed(self, job_id: str) -> None: ...
    def progress(self, job_id: str, progress: dict) -> None: ...
    async def ended(self, job_id: str) -> None: ...
    async def changed(self, job_id: str) -> None: ...


@dataclass
class _Slot:
    index: int
    name: str
    supervisor: Supervisor
    job: str | None = None
    call: Call | None = None
    task: asyncio.Task | None = None
    wake: asyncio.Event = field(default_factory=asyncio.Event)


class JobExecutor:
    """Runs queued jobs in ``config.workers`` worker processes; see the module docstring.

    Args:
        store: the gateway's handle on the job store (for queue checks and the reaper).
        store_path: the same store's file, opened again by each worker process.
        data_dir: where job paths resolve.
        hooks: notified of claims, progress and ends.
        engine_factory, engine_kwargs: the worker engine (tests inject a synthetic evaluator through
            ``engine_kwargs={"evaluator": "module:function"}``).
    """

    def __init__(self, store: JobStore, store_path: Path, data_dir: Path, config: JobsConfig, hooks: Hooks, *,
                 engine_factory: str = DEFAULT_ENGINE, engine_kwargs: dict | None = None,
                 start_timeout: float = 120.0) -> None:
        self.store = store
        self.config = config
        self.hooks = hooks
        kwargs = {"store_path": str(store_path), "data_dir": str(data_dir), "nice": config.nice,
                  "settings": {"lease_s": config.lease_s, "report_s": config.report_s}, **(engine_kwargs or {})}
        host = f"{socket.gethostname()}:{os.getpid()}"
        self.slots = [
            _Slot(i, f"{host}:w{i}", Supervisor(ChildSpec(engine_factory, kwargs, config.worker_env(), name="jobs"),
                                                start_timeout=start_timeout, request_timeout=None))
            for i in range(config.workers)]
        self._reaper: asyncio.Task | None = None
        self._closing = False

    # -- lifecycle -----------------------------------------------------------------------------------------
    async def start(self) -> None:
        """Reap what a previous server left (expired leases), then start the slots and the periodic reaper."""
        await self.reap()
        for slot in self.slots:
            slot.task = asyncio.ensure_future(self._run_slot(slot))
        self._reaper = asyncio.ensure_future(self._reap_loop())
        self.wake()

    async def close(self) -> None:
        self._closing = True
        for task in [self._reaper, *(s.task for s in self.slots)]:
            if task is not None:
                task.cancel()
        for slot in self.slots:
            slot.wake.set()
        await asyncio.gather(*(s.supervisor.close() for s in self.slots), return_exceptions=True)
        for task in [self._reaper, *(s.task for s in self.slots)]:
            if task is not None:
                try:
                    await task
                except (asyncio.CancelledError, Exception):  # noqa: BLE001 - shutting down
                    pass

    # -- control --------------------------------------------------------------------------------------------
    def wake(self) -> None:
        """Something may be queued: idle slots look now instead of at their next poll."""
        for slot in self.slots:
            slot.wake.set()

    def cancel(self, job_id: str) -> bool:
        """Tell the worker running ``job_id`` to stop (it checks between evaluations); False if none runs it."""
        for slot in self.slots:
            if slot.job == job_id and slot.call is not None and not slot.call.done():
                slot.call.cancel()
                return True
        return False

    def running(self) -> dict[str, int]:
        """job id -> worker process id, for the jobs running here now."""
        return {s.job: s.supervisor.pid for s in self.slots if s.job is not None}  # type: ignore[misc]

    def health(self) -> list[dict[str, Any]]:
        return [{"slot": s.index, "job": s.job, **s.supervisor.health(), "info": s.supervisor.info}
                for s in self.slots]

    async def reap(self) -> None:
        try:
            reaped = await asyncio.to_thread(self.store.reap, self.config.max_attempts)
        except Exception:  # noqa: BLE001 - a locked or broken store: try again next pass
            log.exception("job reaper pass failed")
            return
        for r in reaped:
            log.warning("job %s %s: %s", r.job_id, "requeued" if r.new.value == "queued" else "failed", r.reason)
            await self.hooks.changed(r.job_id)
        if reaped:
            self.wake()

    # -- internals -------------------------------------------------------------------------------------------
    async def _reap_loop(self) -> None:
        while not self._closing:
            await asyncio.sleep(self.config.reap_s)
            await self.reap()

    async def _queued(self) -> bool:
        try:
            return bool(await asyncio.to_thread(self.store.list, "queued"))
        except Exception:  # noqa: BLE001
            log.exception("cannot read the job queue")
            return False

    async def _run_slot(self, slot: _Slot) -> None:
        busy = False
        while not self._closing:
            if not busy:
                try:
                    await asyncio.wait_for(slot.wake.wait(), self.config.poll_s)
                except asyncio.TimeoutError:
                    pass
            slot.wake.clear()
            if self._closing:
                return
            busy = False
            if not await self._queued():
                continue
            call = slot.supervisor.submit("work", slot.name, timeout=None,
                                          on_event=lambda e, slot=slot: self._on_event(slot, e))
            slot.call = call
            result = None
            try:
                result = await call
            except Cancelled:
                pass
            except WorkerError as e:
                log.error("job worker %s: %s", slot.name, e)
                await asyncio.sleep(min(5.0, self.config.poll_s))
            finally:
                job, slot.job, slot.call = slot.job, None, None
            if job is not None:
                await self.hooks.ended(job)
            # A worker that just ran a job looks at the queue again at once.
            busy = result is not None or job is not None

    def _on_event(self, slot: _Slot, event: Any) -> None:
        if not isinstance(event, dict):
            return
        if event.get("kind") == "claimed":
            slot.job = str(event["job"])
            self.hooks.claimed(slot.job)
        elif event.get("kind") == "progress" and event.get("job"):
            self.hooks.progress(str(event["job"]), dict(event.get("progress") or {}))
