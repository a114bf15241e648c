"""``jobs.*``: durable TF-search jobs — submit, watch, cancel, read results and thumbnails.

Jobs are server-wide, not per connection: their ids are durable (the store in the
state directory) and any connection may read, watch or cancel any job, so a page
that reloads lists and fetches its jobs again. The service
(:mod:`volserve.jobs.service`) does the work; here we only validate what the
schema cannot, map the store's errors to the wire and route notifications:
``jobs.subscribe`` puts the connection on the job's bus topic (``job.<id>``).
"""

from __future__ import annotations

from typing import Any

from ...jobs import JobBusy, JobNotFound
from ...jobs.spec import JobSpecError, SearchJob
from ..errors import InvalidParams, LimitExceeded, UnknownId
from ..protocol import current_request
from ..session import Session
from ..volumes import resolve_data_path
from . import method

#: Jobs one connection may watch at once: the bus keeps at most one pending notification per topic
#: for at most DEFAULT_BACKLOG (64) topics per connection; more would drop notifications.
MAX_JOB_SUBSCRIPTIONS = 64


def service(session: Session) -> Any:
    """The server's job service; a queue-only one in the state directory when the server made none."""
    svc = session.services.jobs
    if svc is None:
        from ...jobs.service import JobService
        svc = session.services.jobs = JobService(session.services.state_dir, session.services.bus, run=False)
    return svc


def _unknown(job_id: str) -> UnknownId:
    return UnknownId("job", job_id, path="/params/id",
                     message=f"no job {job_id!r} (jobs.list shows the jobs this server holds)")


async def _job(session: Session, job_id: str) -> Any:
    try:
        return await service(session).get(job_id)
    except JobNotFound:
        raise _unknown(job_id) from None


@method("jobs.submit", params="jobs.json#/$defs/submit_params", result="jobs.json#/$defs/submit_result")
async def jobs_submit(session: Session, params: dict) -> dict:
    """Queue a TF search of a data-directory file or a synthetic volume (never a connection's volume id)."""
    from ...jobs.service import job_json
    if "path" in params:
        resolve_data_path(session.services.data_dir, params["path"])   # -32003/-32004 now, not at run time
    try:
        spec = SearchJob.from_json(params)
    except JobSpecError as e:
        raise InvalidParams(f"/params{e.path}: {e}", path=f"/params{e.path}", reason="job") from None
    job = await service(session).submit(spec, int(params.get("priority", 0)))
    return {"id": job.id, "job": job_json(job)}


@method("jobs.get", params="jobs.json#/$defs/id_params", result="jobs.json#/$defs/job")
async def jobs_get(session: Session, params: dict) -> dict:
    from ...jobs.service import job_json
    return job_json(await _job(session, params["id"]))


@method("jobs.list", params="jobs.json#/$defs/list_params", result="jobs.json#/$defs/list_result")
async def jobs_list(session: Session, params: dict) -> dict:
    from ...jobs.service import job_json
    return {"jobs": [job_json(j) for j in await service(session).list(params.get("state"))]}


@method("jobs.cancel", params="jobs.json#/$defs/id_params", result="jobs.json#/$defs/job")
async def jobs_cancel(session: Session, params: dict) -> dict:
    """Cancel a queued or running job; its partial results stay. An ended job is returned unchanged."""
    from ...jobs.service import job_json
    try:
        job = await service(session).cancel(params["id"])
    except JobNotFound:
        raise _unknown(params["id"]) from None
    return job_json(job)


@method("jobs.delete", params="jobs.json#/$defs/id_params", result="jobs.json#/$defs/delete_result")
async def jobs_delete(session: Session, params: dict) -> dict:
    try:
        await service(session).delete(params["id"])
    except JobNotFound:
        raise _unknown(params["id"]) from None
    except JobBusy:
        raise InvalidParams(f"/params/id: job {params['id']!r} is running; cancel it first (jobs.cancel)",
                            path="/params/id", reason="running") from None
    return {}


@method("jobs.results", params="jobs.json#/$defs/id_params", result="jobs.json#/$defs/results_result")
async def jobs_results(session: Session, params: dict) -> dict:
    """The ranked results; partial (no groups, no thumbnails) while the job runs."""
    try:
        job, rows = await service(session).results(params["id"])
    except JobNotFound:
        raise _unknown(params["id"]) from None
    return {"id": job.id, "state": job.state.value, "results": [r.data for r in rows]}


@method("jobs.thumbnail", params="jobs.json#/$defs/thumbnail_params", result="jobs.json#/$defs/thumbnail_result",
        concurrent=True)
async def jobs_thumbnail(session: Session, params: dict) -> dict:
    """A result's thumbnail as a binary PNG message (header ``type: thumbnail``) before the result."""
    job_id, rank = params["id"], int(params["rank"])
    try:
        job, rows = await service(session).results(job_id)
    except JobNotFound:
        raise _unknown(job_id) from None
    row = next((r for r in rows if r.rank == rank), None)
    if row is None:
        raise UnknownId(message=f"job {job_id!r} has no result of rank {rank} ({len(rows)} results)",
                        path="/params/rank")
    png = await service(session).thumbnail(job_id, rank)
    if not png:
        raise UnknownId(message=f"result {rank} of job {job_id!r} has no thumbnail yet: thumbnails are made "
                        f"when the job finishes (it is {job.state.value})", path="/params/rank")
    meta = row.data.get("thumbnail") or {}
    width, height = int(meta.get("width", 0)) or 1, int(meta.get("height", 0)) or 1
    req = current_request.get(None)
    if req is not None and not req.notification:
        session.send_frame({"type": "thumbnail", "request": req.id, "job": job_id, "rank": rank, "format": "png",
                            "width": width, "height": height}, png)
    return {"id": job_id, "rank": rank, "format": "png", "width": width, "height": height, "bytes": len(png)}


@method("jobs.subscribe", params="jobs.json#/$defs/id_params", result="jobs.json#/$defs/subscribe_result")
async def jobs_subscribe(session: Session, params: dict) -> dict:
    """Watch a job: ``job.progress`` and ``job.finished`` notifications; the latest state comes at once."""
    from ...jobs.service import job_json, topic
    job = await _job(session, params["id"])
    name = topic(job.id)
    if name not in session.subscriber.topics:
        watched = sum(1 for t in session.subscriber.topics if t.startswith("job."))
        if watched >= MAX_JOB_SUBSCRIPTIONS:
            raise LimitExceeded("job subscriptions", watched + 1, MAX_JOB_SUBSCRIPTIONS, path="/params/id")
        session.subscriber.subscribe(name)
    service(session).ensure_published(job)
    return {"id": job.id, "job": job_json(job)}


@method("jobs.unsubscribe", params="jobs.json#/$defs/id_params", result="jobs.json#/$defs/unsubscribe_result")
async def jobs_unsubscribe(session: Session, params: dict) -> dict:
    """Stop watching (also fine for a job that was deleted meanwhile)."""
    from ...jobs.service import topic
    session.subscriber.unsubscribe(topic(params["id"]))
    return {}
