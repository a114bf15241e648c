"""Running one claimed ``tf_search`` job: search steps, reports, cancellation, results — no GL, no processes.

The worker process (:mod:`.worker`) hands :func:`run_search_job` a claimed job,
its lease and an evaluator factory; tests hand it a synthetic objective. The
loop:

* restore the search from the job's checkpoint if it has one (a job resumed
  after a crash or kill continues where its last report left it), else start
  it from the job's seed;
* step the search in short steps (about :attr:`RunnerSettings.step_s` each,
  sized from the measured evaluation time), checking between evaluations
  whether the job was cancelled;
* every :attr:`RunnerSettings.report_s` seconds **report**: the partial top
  list, the progress, the search checkpoint and a lease extension commit in one
  transaction (:meth:`JobStore.put_results`), and only then is the progress
  emitted to watchers — so a best score anyone saw is always covered by a
  checkpoint, and a resumed job can only match or beat it;
* at the end render a thumbnail per result, group them (Eqs. 3.30–3.31) and
  commit the final rows with the state change (:meth:`JobStore.finish`).

A job stops early when it is cancelled (the parent's cancel flag, or a
report finding its lease gone: cancelled by another process or taken back by
the reaper); its partial results are what its last report committed, at most
``report_s`` old. A dataset that cannot be opened any more fails the job with
a message naming it.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np

from ..search.results import result_rows
from ..search.run import Progress, SearchRun
from ..search.space import ParameterSpace
from .spec import JobSpecError, SearchJob
from .states import JobState
from .store import Job, JobStore, LeaseLost, ResultRow

log = logging.getLogger("volserve.jobs.runner")

#: Thumbnail side in pixels: what the gallery shows (thesis Fig. 3.5) and what Eqs. 3.30–3.31 group by.
THUMBNAIL_SIZE = 96


class Evaluator(Protocol):
    """What the runner needs from a candidate evaluator (:class:`volserve.search.evaluate.CandidateEvaluator`)."""

    space: ParameterSpace
    domain: tuple[float, float]

    def __call__(self, points: np.ndarray) -> np.ndarray: ...

    def thumbnail_image(self, u: np.ndarray, size: int) -> tuple[np.ndarray, bytes]:
        """8-bit gray thumbnail (H, W) for the grouping and its PNG for the gallery."""


#: ``factory(job, volume_spec) -> Evaluator``; raises OSError/ValueError when the dataset cannot be opened.
EvaluatorFactory = Callable[[SearchJob, dict], Evaluator]


class JobStopped(Exception):
    """The job was cancelled (or its lease lost) between two evaluations."""


@dataclass(frozen=True)
class RunnerSettings:
    #: lease granted per report (a worker silent for this long is presumed dead and its job requeued)
    lease_s: float = 10.0
    #: seconds between reports (progress, partial results, checkpoint); the issue asks for <= 2 s
    report_s: float = 1.0
    #: target duration of one search step: bounds how late a cancel or a report can be
    step_s: float = 0.2
    thumbnail_size: int = THUMBNAIL_SIZE


def progress_json(p: Progress, state: str = "running") -> dict[str, Any]:
    """The protocol's progress object (``jobs.get``, ``job.progress``)."""
    return {"fraction": float(p.fraction), "evaluations": int(p.evaluations),
            "best_score": None if p.best_score is None else float(p.best_score),
            "eta_s": None if p.eta_s is None else round(float(p.eta_s), 3),
            "budget_exhausted": bool(p.budget_exhausted), "phase": p.phase, "active_seeds": int(p.active_seeds)}


def partial_rows(run: SearchRun, spec: SearchJob, domain: tuple[float, float]) -> list[ResultRow]:
    """The current top list as store rows (no thumbnails or groups yet: those come at the end)."""
    rows = result_rows(run, domain, colormap=spec.colormap or "grayscale", color=spec.color)
    return [ResultRow(r["rank"], r["score"], r) for r in rows]


class _Objective:
    """The evaluator, one point at a time, with the cancel check between points and a running time per point."""

    def __init__(self, evaluator: Evaluator, stopped: Callable[[], bool]) -> None:
        self.evaluator = evaluator
        self.stopped = stopped
        self.seconds = 0.0
        self.count = 0
        #: points handed to the evaluator at once (a multi-candidate evaluator renders them together)
        self.batch = max(1, int(getattr(evaluator, "batch", 1)))

    def __call__(self, points: np.ndarray) -> np.ndarray:
        pts = np.atleast_2d(points)
        out = np.empty(len(pts))
        for i in range(0, len(pts), self.batch):
            if self.stopped():
                raise JobStopped()
            t = time.perf_counter()
            out[i:i + self.batch] = self.evaluator(pts[i:i + self.batch])
            self.seconds += time.perf_counter() - t
            self.count += len(pts[i:i + self.batch])
        return out

    def points_per_step(self, step_s: float) -> int:
        if not self.count:
            return self.batch
        per_point = self.seconds / self.count
        return max(self.batch, int(step_s / max(per_point, 1e-6)))


def run_search_job(store: JobStore, job: Job, data_dir: str, factory: EvaluatorFactory, *,
                   settings: RunnerSettings = RunnerSettings(), cancelled: Callable[[], bool] = lambda: False,
                   emit: Callable[[dict], None] = lambda e: None,
                   clock: Callable[[], float] = time.monotonic) -> JobState:
    """Run a job claimed under ``job.lease`` to its end; returns the state it ended in.

    ``emit`` gets ``{"kind": "progress", "job", "progress"}`` after each committed report.
    """
    lease = job.lease
    assert lease is not None, "run_search_job needs a claimed job"
    try:
        spec = SearchJob.from_json(job.params)
    except JobSpecError as e:
        return _fail(store, job, f"bad job parameters at /params{e.path}: {e}")
    try:
        evaluator = factory(spec, spec.volume_spec(data_dir))
    except FileNotFoundError as e:
        return _fail(store, job, str(e))
    except (OSError, ValueError) as e:
        return _fail(store, job, f"cannot open dataset {spec.dataset!r}: {e}")

    stop_flag = {"lost": False}
    objective = _Objective(evaluator, lambda: stop_flag["lost"] or cancelled())
    checkpoint = store.checkpoint(job.id)
    if checkpoint is not None:
        run = SearchRun.restore(checkpoint, objective, evaluator.space)
        log.info("job %s resumes at %d evaluations (attempt %d)", job.id, run.evaluations, job.attempts)
    else:
        run = SearchRun(evaluator.space, objective, spec.config())

    def report() -> None:
        progress = progress_json(run.progress())
        try:
            store.put_results(job.id, lease, partial_rows(run, spec, evaluator.domain), progress=progress,
                              checkpoint=run.checkpoint(), lease_s=settings.lease_s)
        except LeaseLost:
            stop_flag["lost"] = True
            raise JobStopped() from None
        emit({"kind": "progress", "job": job.id, "progress": progress})

    try:
        report()                          # running, at 0 (or where the checkpoint left it)
        last = clock()
        while not run.finished:
            if cancelled():
                raise JobStopped()
            run.step(limit=objective.points_per_step(settings.step_s))
            if clock() - last >= settings.report_s:
                report()
                last = clock()
        report()                          # the finished search, before the thumbnails
        last = clock()

        def tick() -> None:              # progress keeps coming while the thumbnails render
            nonlocal last
            if clock() - last >= settings.report_s:
                report()
                last = clock()

        rows = _final_rows(run, spec, evaluator, settings, objective.stopped, tick)
    except JobStopped:
        state = store.get(job.id).state
        log.info("job %s stopped (%s) at %d evaluations", job.id, state.value, run.evaluations)
        return state
    except Exception as e:  # noqa: BLE001 - a bug or a renderer failure fails this job, not the worker
        log.exception("job %s failed", job.id)
        return _fail(store, job, f"{type(e).__name__}: {e}")
    final = progress_json(run.progress(), "finished")
    try:
        store.finish(job.id, lease, rows, progress=final)
    except (LeaseLost, ValueError):      # cancelled while the thumbnails rendered: the partial rows stay
        return store.get(job.id).state
    emit({"kind": "progress", "job": job.id, "progress": final})
    return JobState.FINISHED


def _final_rows(run: SearchRun, spec: SearchJob, evaluator: Evaluator, settings: RunnerSettings,
                cancelled: Callable[[], bool], tick: Callable[[], None]) -> list[ResultRow]:
    """Thumbnails (rendered from each result's single-colour opacity TF), groups, then the rows."""
    results = run.results()
    grays, pngs = [], []
    for r in results:
        if cancelled():
            raise JobStopped()
        gray, png = evaluator.thumbnail_image(np.array(r["unit"]), settings.thumbnail_size)
        grays.append(gray)
        pngs.append(png)
        tick()
    rows = result_rows(run, evaluator.domain, colormap=spec.colormap or "grayscale", color=spec.color,
                       thumbnails=grays)
    out = []
    for r, png, gray in zip(rows, pngs, grays):
        r["thumbnail"] = {"format": "png", "width": int(gray.shape[1]), "height": int(gray.shape[0])}
        out.append(ResultRow(r["rank"], r["score"], r, png))
    return out


def _fail(store: JobStore, job: Job, error: str) -> JobState:
    log.warning("job %s failed: %s", job.id, error)
    try:
        store.fail(job.id, job.lease, error)  # type: ignore[arg-type]
    except (LeaseLost, ValueError):
        return store.get(job.id).state
    return JobState.FAILED


__all__ = ["Evaluator", "EvaluatorFactory", "JobStopped", "RunnerSettings", "THUMBNAIL_SIZE", "partial_rows",
           "progress_json", "run_search_job"]
