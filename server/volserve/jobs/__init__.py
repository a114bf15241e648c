"""Durable jobs: the state machine of a job, the store interface and its SQLite backend."""

from .states import JobState, IllegalTransition, check_transition
from .store import Job, JobBusy, JobEvent, JobNotFound, JobStore, JobStoreError, LeaseLost, Reaped, ResultRow

__all__ = ["IllegalTransition", "Job", "JobBusy", "JobEvent", "JobNotFound", "JobState", "JobStore",
           "JobStoreError", "LeaseLost", "Reaped", "ResultRow", "check_transition"]
