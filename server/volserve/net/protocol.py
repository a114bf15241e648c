"""The sans-I/O JSON-RPC core: method table, envelope parsing, params validation, dispatch.

Text in, dicts out; no sockets and no event loop here (handlers are coroutines, but the
dispatcher only awaits them). The gateway pumps websocket messages through
:class:`Dispatcher`. The handlers register themselves in a :class:`MethodTable`
(``volserve.net.handlers.METHODS``); this module never imports them. The encoders and
errors come from ``volserve_proto``, which the Python client shares.

Order of checks for one message (each failure answers with its code; the connection
stays usable):

1. JSON text, no NaN/Infinity/overflowing numbers            -> -32700
2. one JSON-RPC 2.0 request object (``envelope.json``)       -> -32600 (batches too)
3. a method in the :class:`MethodTable`                     -> -32601
4. params against the method's schema, first error by best_match -> -32602 with data.path
5. stateless limits (image size, upload size)                -> -32002 with data.path
6. the handler (domain errors: -32001, -32003 ... -32007; a bug: -32603 with an error id)
"""

from __future__ import annotations

import logging
import math
import re
import uuid
from collections.abc import Iterator, Mapping
from contextvars import ContextVar
from dataclasses import dataclass
from typing import Any, Awaitable, Callable

from jsonschema.exceptions import best_match

# The envelope, strict JSON and the error paths are shared with the Python client (one implementation).
from volserve_proto.jsonrpc import (JSONRPC, RequestId, dumps, error_message, loads,  # noqa: F401
                                    notification_message, request_message, result_message)
from volserve_proto.validation import describe as _describe
from volserve_proto.validation import pointer  # noqa: F401

from . import schemas
from .errors import InternalError, InvalidParams, InvalidRequest, MethodNotFound, ParseError, RpcError
from .limits import Limits

log = logging.getLogger("volserve.net")

Handler = Callable[[Any, Any], Awaitable[Any]]

#: Stateless limit checks a method may name (run after its params schema): name -> check(limits, params).
CHECKS: dict[str, Callable[[Limits, Any], None]] = {
    "image": lambda limits, p: limits.check_image(int(p["width"]), int(p["height"])),
    "volume_bytes": lambda limits, p: _check_upload_bytes(limits, p),
}


def _check_upload_bytes(limits: Limits, p: Any) -> None:
    """volume.upload: raw voxels within max_volume_bytes; files within twice it (stored data may
    shrink 2x on load, float64 -> float32, as volume.open assumes) and max_upload_files."""
    if "files" not in p:
        limits.check_volume_bytes(math.prod(int(d) for d in p["dims"]) * ITEMSIZE[p["dtype"]], path="/params/dims")
        return
    limits.check_upload_files(len(p["files"]), sum(int(f["bytes"]) for f in p["files"]), path="/params/files")

_METHOD_NAME = re.compile(r"^[a-z]+\.[a-z_]+$")

#: Deepest JSON nesting a message may have (issue 12). The deepest valid request (a scene
#: update: params/render/interactive/..., params/lights/i/color/k) nests 5 levels; schema
#: validation and its error messages recurse once per level, so ~975 levels exhausted
#: Python's stack and closed the connection. 32 leaves room for any future schema.
MAX_JSON_DEPTH = 32


def json_depth(obj: Any, limit: int = MAX_JSON_DEPTH) -> int:
    """Nesting depth of a parsed JSON value (a scalar is 0), counted without recursion; stops past ``limit``."""
    deepest, stack = 0, [(obj, 0)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, (dict, list)):
            depth += 1
            if depth > deepest:
                deepest = depth
                if deepest > limit:
                    return deepest
            stack.extend((v, depth) for v in (value.values() if isinstance(value, dict) else value))
    return deepest


@dataclass(frozen=True)
class MethodSpec:
    """One protocol method: its schemas (references relative to schemas.BASE_URI), checks and handler.

    Attributes:
        name: ``noun.verb``.
        params, result: schema references, e.g. ``"scene.json#/$defs/update_params"``.
        handler: ``async handler(context, params) -> result`` (None: declared, not served here).
        concurrent: may run while later messages of the connection are handled (slow: disk,
            worker); everything else runs in arrival order.
        checks: names in :data:`CHECKS`, run after the params schema.
    """

    name: str
    params: str
    result: str
    handler: Handler | None = None
    concurrent: bool = False
    checks: tuple[str, ...] = ()


class MethodTable(Mapping[str, MethodSpec]):
    """The one method table: ``noun.verb`` -> :class:`MethodSpec`; registering a name twice raises."""

    def __init__(self) -> None:
        self._specs: dict[str, MethodSpec] = {}

    def register(self, spec: MethodSpec) -> MethodSpec:
        if not _METHOD_NAME.match(spec.name):
            raise ValueError(f"method name {spec.name!r} is not noun.verb")
        if spec.name in self._specs:
            raise ValueError(f"method {spec.name!r} is already registered")
        unknown = [c for c in spec.checks if c not in CHECKS]
        if unknown:
            raise ValueError(f"method {spec.name!r}: unknown check {unknown[0]!r}; known: {sorted(CHECKS)}")
        self._specs[spec.name] = spec
        return spec

    def method(self, name: str, *, params: str, result: str, concurrent: bool = False,
               checks: tuple[str, ...] = ()) -> Callable[[Handler], Handler]:
        """Decorator: register the decorated coroutine function as the handler of ``name``."""
        def deco(fn: Handler) -> Handler:
            self.register(MethodSpec(name, params, result, fn, concurrent, tuple(checks)))
            return fn
        return deco

    def __getitem__(self, name: str) -> MethodSpec:
        return self._specs[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._specs)

    def __len__(self) -> int:
        return len(self._specs)


#: Server -> client notifications and their params schemas.
NOTIFICATIONS: dict[str, str] = {
    "frames.error": "frames.json#/$defs/error_notification_params",
    "server.shutdown": "server.json#/$defs/shutdown_params",
    "job.progress": "jobs.json#/$defs/progress_params",
    "job.finished": "jobs.json#/$defs/finished_params",
}

ITEMSIZE = {"u1": 1, "u2": 2, "i2": 2, "f4": 4}


@dataclass(frozen=True)
class Request:
    """A parsed, envelope-valid request. ``notification`` requests (no id) get no reply."""

    id: RequestId
    method: str
    params: Any
    notification: bool = False


#: The request whose handler is running (set by :meth:`Dispatcher.call`), for the few handlers
#: that need its id (``scene.render`` tags its binary frame with it). A ContextVar, so concurrent
#: calls in separate tasks each see their own.
current_request: ContextVar[Request] = ContextVar("current_request")


# -- parsing ---------------------------------------------------------------------------

def parse_message(text: str | bytes, table: Mapping[str, MethodSpec]) -> Request:
    """Parse one text message into a :class:`Request` for a method of ``table``.

    Raises:
        ParseError, InvalidRequest, MethodNotFound: with ``request_id`` set when the id
        could be read, so the reply can echo it.
    """
    try:
        obj = loads(text)
    except ParseError as e:
        if e.data.get("reason") != "depth":
            raise
        # Valid JSON the parser's recursion cannot hold (~1000 levels): still well-formed text, so
        # not a parse error (-32700) but a request we refuse (issue 12, hole 9); its id is unreadable.
        raise InvalidRequest(f"the message nests deeper than {MAX_JSON_DEPTH} levels", path="",
                             reason="depth") from None
    if isinstance(obj, list):
        raise InvalidRequest("batches are not supported: send one request per message", path="")
    if not isinstance(obj, dict):
        raise InvalidRequest("a request is a JSON object {jsonrpc, method, params?, id?}", path="")
    rid = obj.get("id")
    readable_id = rid if isinstance(rid, (str, int)) and not isinstance(rid, bool) else None
    # Depth before any schema work: validators recurse per level (see MAX_JSON_DEPTH).
    for key, value in obj.items():
        if json_depth(value) > MAX_JSON_DEPTH - 1:
            where = "/" + str(key).replace("~", "~0").replace("/", "~1")
            exc0: RpcError = (InvalidParams if key == "params" else InvalidRequest)(
                f"{where}: nests deeper than {MAX_JSON_DEPTH} levels", path=where, reason="depth")
            exc0.request_id = readable_id
            raise exc0
    err = best_match(schemas.validator("envelope.json#/$defs/request").iter_errors(obj))
    if err is not None:
        exc = InvalidRequest(_describe(err, ""), path=pointer(err, ""), data={"reason": str(err.validator)})
        exc.request_id = readable_id
        raise exc
    method = obj["method"]
    if method not in table:
        exc2 = MethodNotFound(method)
        exc2.request_id = readable_id
        raise exc2
    return Request(id=rid, method=method, params=obj.get("params", {}), notification="id" not in obj)


def validate_params(table: Mapping[str, MethodSpec], method: str, params: Any, limits: Limits | None = None) -> Any:
    """Check ``params`` against the schema of ``method`` in ``table``, then its stateless limits.

    Returns the params unchanged. Note that JSON Schema counts ``512.0`` as an integer:
    handlers convert with ``int()`` where they need one.

    Raises:
        MethodNotFound, InvalidParams (data.path = first error by best_match), LimitExceeded.
    """
    spec = table.get(method)
    if spec is None:
        raise MethodNotFound(method)
    err = best_match(schemas.validator(spec.params).iter_errors(params))
    if err is not None:
        raise InvalidParams(_describe(err, "/params"), path=pointer(err, "/params"), reason=str(err.validator))
    if limits is not None:
        for check in spec.checks:
            CHECKS[check](limits, params)
    return params


def validate_result(table: Mapping[str, MethodSpec], method: str, result: Any) -> None:
    """Check a handler's result against the method's result schema (tests, strict servers)."""
    spec = table[method]
    err = best_match(schemas.validator(spec.result).iter_errors(result))
    if err is not None:
        raise AssertionError(f"{method} result violates its schema: {_describe(err, '/result')}")


# -- dispatch ----------------------------------------------------------------------------

class Dispatcher:
    """Runs the handlers of a :class:`MethodTable` ``handler(context, params)``; errors to wire form.

    Args:
        table: the methods served (the server's is ``volserve.net.handlers.METHODS``).
        limits: stateless limits checked after schema validation (None: skip).
        check_results: validate every result against its schema (tests run with it on,
            so a handler drifting from the contract fails loudly).
    """

    def __init__(self, table: Mapping[str, MethodSpec], limits: Limits | None = None,
                 check_results: bool = False) -> None:
        self.table = table
        self.limits = limits
        self.check_results = check_results

    @property
    def methods(self) -> frozenset[str]:
        """The methods this dispatcher can run (declared and with a handler)."""
        return frozenset(name for name, spec in self.table.items() if spec.handler is not None)

    def parse(self, text: str | bytes) -> Request | dict:
        """Parse and validate one message: a :class:`Request` ready for :meth:`call`, or the error reply.

        A broken envelope is always answered (we cannot tell it was meant as a
        notification); a well-formed notification with invalid params gives ``{}``: nothing
        to send, the problem is only logged.
        """
        try:
            req = parse_message(text, self.table)
        except RpcError as e:
            return error_message(e.request_id, e)
        try:
            params = validate_params(self.table, req.method, req.params, self.limits)
        except RpcError as e:
            if req.notification:
                log.info("dropped invalid notification %s: %s", req.method, e.message)
                return {}
            return error_message(req.id, e)
        return Request(req.id, req.method, params, req.notification)

    async def call(self, req: Request, context: Any) -> dict | None:
        """Run the handler of a validated request; the reply, or None for a notification."""
        token = current_request.set(req)
        try:
            spec = self.table.get(req.method)
            if spec is None or spec.handler is None:
                raise MethodNotFound(req.method, message=f"method {req.method!r} is not available on this server")
            result = await spec.handler(context, req.params)
            if self.check_results:
                validate_result(self.table, req.method, result)
        except RpcError as e:
            if req.notification:
                log.info("notification %s failed: %s", req.method, e.message)
                return None
            return error_message(req.id, e)
        except Exception:
            error_id = uuid.uuid4().hex[:12]
            log.error("internal error %s in %s", error_id, req.method, exc_info=True)
            if req.notification:
                return None
            return error_message(req.id, InternalError(error_id))
        finally:
            current_request.reset(token)
        return None if req.notification else result_message(req.id, result)

    async def handle(self, text: str | bytes, context: Any) -> dict | None:
        """Parse, validate and run one message; the reply (None for notifications)."""
        parsed = self.parse(text)
        if isinstance(parsed, dict):
            return parsed or None
        return await self.call(parsed, context)
