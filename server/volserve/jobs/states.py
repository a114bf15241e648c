"""Job states and the legal moves between them: the one place that says which transition is allowed.

::

    queued ──claim──▶ running ──▶ finished
      │                 │ ├────▶ failed
      │                 │ └────▶ cancelled
      │                 └─lease expired──▶ queued   (the reaper; or failed when out of attempts)
      └──cancel──▶ cancelled

finished, failed and cancelled are terminal. A move not in :data:`TRANSITIONS`
raises :class:`IllegalTransition` (rq's unchecked status setter is the example
not to copy).
"""

from __future__ import annotations

from enum import Enum


class JobState(str, Enum):
    QUEUED = "queued"
    RUNNING = "running"
    FINISHED = "finished"
    FAILED = "failed"
    CANCELLED = "cancelled"


TRANSITIONS: dict[JobState, frozenset[JobState]] = {
    JobState.QUEUED: frozenset({JobState.RUNNING, JobState.CANCELLED}),
    JobState.RUNNING: frozenset({JobState.FINISHED, JobState.FAILED, JobState.CANCELLED, JobState.QUEUED}),
    JobState.FINISHED: frozenset(),
    JobState.FAILED: frozenset(),
    JobState.CANCELLED: frozenset(),
}

TERMINAL: frozenset[JobState] = frozenset(s for s, nxt in TRANSITIONS.items() if not nxt)


class IllegalTransition(ValueError):
    """A state change that :data:`TRANSITIONS` does not allow."""

    def __init__(self, old: JobState | str, new: JobState | str, job_id: str | None = None) -> None:
        self.old, self.new, self.job_id = JobState(old), JobState(new), job_id
        who = f"job {job_id}: " if job_id else ""
        super().__init__(f"{who}cannot move from {self.old.value} to {self.new.value}")


def check_transition(old: JobState | str, new: JobState | str, job_id: str | None = None) -> JobState:
    """Return ``new`` as a JobState if ``old → new`` is legal; raise :class:`IllegalTransition` otherwise."""
    o, n = JobState(old), JobState(new)
    if n not in TRANSITIONS[o]:
        raise IllegalTransition(o, n, job_id)
    return n
