"""What a supervised request can fail with, as the parent side raises it.

::

    WorkerError                      the supervisor's own failures
    ├── WorkerUnavailable            no child could be started (or it is shutting down)
    ├── WorkerCrashed                the child died while serving the request (and its retries)
    │   └── RequestTimeout           the request ran past its timeout: the child was killed
    ├── Cancelled                    the request was cancelled (cancel(rid) or the caller gave up)
    └── EngineFailure                an unexpected exception in the child's engine (a bug)
    EngineValueError (ValueError)    the engine refused the request's content

``EngineValueError`` is a ValueError, not a WorkerError: it is the request's fault, and
callers map it to a client error with the path the engine gave.
"""

from __future__ import annotations


class WorkerError(RuntimeError):
    """Base of the supervisor's failures."""


class WorkerUnavailable(WorkerError):
    """The child could not be started (engine import failed, no GL, start timed out) or is closing."""


class WorkerCrashed(WorkerError):
    """The child died (or was killed) while serving a request."""


class RequestTimeout(WorkerCrashed):
    """A request ran past its timeout; the child was killed (it may be stuck in a system call)."""

    def __init__(self, message: str, timeout_s: float) -> None:
        super().__init__(message)
        self.timeout_s = timeout_s


class Cancelled(WorkerError):
    """The request was cancelled before it finished."""


class EngineValueError(ValueError):
    """The engine refused the request's content (a ValueError in the child).

    ``path`` is the JSON pointer the engine gave (relative to what it was sent), if any;
    ``kind`` the child's exception class name (``VolumeError``, ``SceneError``, ...).
    """

    def __init__(self, message: str, path: str | None = None, kind: str = "ValueError") -> None:
        super().__init__(message)
        self.path = path
        self.kind = kind


class EngineFailure(WorkerError):
    """An unexpected exception in the engine; ``child_traceback`` is for the log only."""

    def __init__(self, message: str, child_traceback: str, kind: str = "Exception") -> None:
        super().__init__(message)
        self.child_traceback = child_traceback
        self.kind = kind
