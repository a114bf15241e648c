"""The job worker: the engine a supervised child process runs to claim and execute TF-search jobs.

One process per concurrent job (``[jobs] workers``), each with its own EGL
context (built lazily by the evaluator, on the lane thread that runs the jobs),
started by :class:`~volserve.jobs.executor.JobExecutor` through the process
supervisor. It runs at a lower OS priority than the render worker
(``os.nice``), and its llvmpipe thread count comes from ``LP_NUM_THREADS`` in
its environment, so a person orbiting a volume stays interactive while a search
runs.

The child claims from the store itself (the SQLite file is shared by every
process of the server): the parent only says "work" when it believes a job is
queued, and learns which job was claimed from the first event. Cancellation
arrives as the supervisor's cancel flag (checked between evaluations) or as a
lost lease at the next report.
"""

from __future__ import annotations

import logging
import os
import threading
from pathlib import Path
from typing import Any

from ..proc import Request, load_factory, with_request
from .runner import RunnerSettings, run_search_job
from .spec import KIND, SearchJob
from .sqlite_store import SqliteJobStore

log = logging.getLogger("volserve.jobs.worker")

#: The product evaluator factory; tests inject a synthetic one (``module:function``).
DEFAULT_EVALUATOR = "volserve.jobs.worker:render_evaluator"

_core_lock = threading.Lock()
_core: Any = None
_volumes: dict[str, Any] = {}


def render_evaluator(job: SearchJob, volume_spec: dict) -> Any:
    """A GL :class:`~volserve.search.evaluate.CandidateEvaluator` for the job (one render core per process).

    The last volume stays loaded, so consecutive jobs on one dataset read it once.
    """
    import json

    from ..render.engine import load_volume
    from ..search.evaluate import CandidateEvaluator, RenderCore
    from ..search.space import space
    global _core
    with _core_lock:
        if _core is None:
            _core = RenderCore()
        key = json.dumps(volume_spec, sort_keys=True)
        vol = _volumes.get(key)
        if vol is None:
            vol = load_volume(volume_spec)
            _volumes.clear()
            _volumes[key] = vol
    return CandidateEvaluator(vol, space(job.basis), views=job.views, size=job.resolution, core=_core)


class JobEngine:
    """Engine of a job worker process (served by :mod:`volserve.proc.child`).

    Args:
        store_path: the SQLite job store of the server's state directory.
        data_dir: where job paths are resolved.
        nice: added to the process's niceness (lower priority than the render worker).
        evaluator: ``module:function`` of the evaluator factory.
        settings: :class:`RunnerSettings` fields (lease, report interval).
    """

    #: one job at a time, on the thread that built the engine (GL contexts are per thread)
    concurrency = 1

    def __init__(self, store_path: str, data_dir: str, nice: int = 10, evaluator: str = DEFAULT_EVALUATOR,
                 settings: dict | None = None) -> None:
        if nice:
            try:
                os.nice(int(nice))
            except OSError as e:  # not permitted (a container's policy): still run, at normal priority
                log.warning("job worker could not lower its priority: %s", e)
        self.store = SqliteJobStore(Path(store_path))
        self.data_dir = str(data_dir)
        self.factory = load_factory(evaluator)
        self.settings = RunnerSettings(**(settings or {}))

    def info(self) -> dict:
        return {"pid": os.getpid(), "nice": os.nice(0), "threads": os.environ.get("LP_NUM_THREADS")}

    @with_request
    def work(self, worker: str, *, request: Request) -> dict | None:
        """Claim the most urgent queued job and run it to its end; None when the queue was empty."""
        job = self.store.claim(worker, self.settings.lease_s)
        if job is None:
            return None
        request.emit({"kind": "claimed", "job": job.id, "attempts": job.attempts})
        if job.kind != KIND:
            self.store.fail(job.id, job.lease, f"unknown job kind {job.kind!r}")  # type: ignore[arg-type]
            return {"job": job.id, "state": "failed"}
        state = run_search_job(self.store, job, self.data_dir, self.factory, settings=self.settings,
                               cancelled=lambda: request.cancelled, emit=request.emit)
        return {"job": job.id, "state": state.value}

    def close(self) -> None:
        self.store.close()
