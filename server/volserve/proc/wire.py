"""The messages between a supervisor and its child, in one place (pickled tuples over a Pipe).

Parent -> child::

    ("call", rid, op, args)      run engine.<op>(*args)
    ("cancel", rid)              set that request's cancel flag (a queued one is answered at once)
    ("stop",)                    finish: the child exits after the requests it is running

Child -> parent::

    ("ready", info, meta)        once, after the engine was built; meta: {"lanes", "op_lanes", "pid"}
    ("failed", message)          instead of ready: the engine could not be built (message + traceback)
    ("event", rid, payload)      zero or more per request, before its answer (progress, log)
    ("ok", rid, value)           the answer
    ("ok+bytes", rid, value)     the answer is (value, buffer): the buffer follows via send_bytes
    ("value_error", rid, (message, path, kind))
    ("error", rid, (message, traceback, kind))
    ("cancelled", rid)

Events of one request are sent by the thread that runs it, before its answer, on one
pipe under one lock: they arrive in order and before the result.
"""

from __future__ import annotations

CALL, CANCEL, STOP = "call", "cancel", "stop"
READY, FAILED = "ready", "failed"
EVENT, OK, OK_BYTES, VALUE_ERROR, ERROR, CANCELLED = "event", "ok", "ok+bytes", "value_error", "error", "cancelled"

#: Answers that end a request.
FINAL = frozenset({OK, OK_BYTES, VALUE_ERROR, ERROR, CANCELLED})

#: The lane every op runs in unless the engine says otherwise: the child's main thread
#: (where the engine was built, so a GL context made there stays current for its ops).
MAIN_LANE = "main"
