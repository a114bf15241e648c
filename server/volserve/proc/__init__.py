"""Supervised child processes: the render worker now, TF-search job workers next.

* :mod:`.supervisor` — the parent side (:class:`Supervisor`, :class:`Call`, :class:`ChildSpec`);
* :mod:`.child` — the serve loop any engine runs under (:func:`with_request`, :class:`Request`);
* :mod:`.wire` — the messages between them; :mod:`.backoff` — waits after failed starts;
* :mod:`.errors` — what a request can fail with.
"""

from .backoff import Backoff
from .child import Request, load_factory, with_request
from .errors import (Cancelled, EngineFailure, EngineValueError, RequestTimeout, WorkerCrashed, WorkerError,
                     WorkerUnavailable)
from .supervisor import Call, ChildSpec, Supervisor

__all__ = ["Backoff", "Call", "Cancelled", "ChildSpec", "EngineFailure", "EngineValueError", "Request",
           "RequestTimeout", "Supervisor", "WorkerCrashed", "WorkerError", "WorkerUnavailable", "load_factory",
           "with_request"]
