"""The sans-I/O JSON-RPC core: method table, envelope parsing, params validation, dispatch.

Text in, dicts out; no sockets and no event loop here (handlers are coroutines, but the
dispatcher only awaits them). The gateway pumps websocket messages through
:class:`Dispatcher`; the Python client reuses the table, the encoders and the errors.

Order of checks for one message (each failure answers with its code; the connection
stays usable):

1. JSON text, no NaN/Infinity/overflowing numbers            -> -32700
2. one JSON-RPC 2.0 request object (``envelope.json``)       -> -32600 (batches too)
3. a method in :data:`METHODS`                               -> -32601
4. params against the method's schema, first error by best_match -> -32602 with data.path
5. stateless limits (image size, upload size)                -> -32002 with data.path
6. the handler (domain errors: -32001, -32003 ... -32007; a bug: -32603 with an error id)
"""

from __future__ import annotations

import logging
import uuid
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


@dataclass(frozen=True)
class MethodSpec:
    """One protocol method: schema references (relative to schemas.BASE_URI) and stateless checks."""

    params_schema_ref: str
    result_schema_ref: str
    #: names of stateless limit checks run after schema validation: "image", "volume_bytes"
    checks: tuple[str, ...] = ()


#: The one method table: ``noun.verb`` -> schemas. Keep in step with proto/README.md.
METHODS: dict[str, MethodSpec] = {}

#: Server -> client notifications and their params schemas.
NOTIFICATIONS: dict[str, str] = {
    "frames.error": "frames.json#/$defs/error_notification_params",
}


def register_method(name: str, spec: MethodSpec) -> None:
    """Add a method to :data:`METHODS`; a name registered twice is a programming error."""
    if name in METHODS:
        raise ValueError(f"method {name!r} is already registered")
    METHODS[name] = spec


for _name, _spec in {
    "server.hello": MethodSpec("server.json#/$defs/hello_params", "server.json#/$defs/hello_result"),
    "volume.list": MethodSpec("volume.json#/$defs/list_params", "volume.json#/$defs/list_result"),
    "volume.open": MethodSpec("volume.json#/$defs/open_params", "volume.json#/$defs/opened"),
    "volume.upload": MethodSpec("volume.json#/$defs/upload_params", "volume.json#/$defs/upload_result",
                                ("volume_bytes",)),
    "volume.commit": MethodSpec("volume.json#/$defs/commit_params", "volume.json#/$defs/opened"),
    "volume.info": MethodSpec("volume.json#/$defs/id_params", "volume.json#/$defs/info"),
    "volume.close": MethodSpec("volume.json#/$defs/id_params", "volume.json#/$defs/close_result"),
    "tf.presets": MethodSpec("scene.json#/$defs/presets_params", "scene.json#/$defs/presets_result"),
    "scene.create": MethodSpec("scene.json#/$defs/create_params", "scene.json#/$defs/scene_result"),
    "scene.update": MethodSpec("scene.json#/$defs/update_params", "scene.json#/$defs/update_result"),
    "scene.get": MethodSpec("scene.json#/$defs/id_params", "scene.json#/$defs/scene_result"),
    "scene.delete": MethodSpec("scene.json#/$defs/id_params", "scene.json#/$defs/delete_result"),
    "render": MethodSpec("render.json#/$defs/params", "render.json#/$defs/result", ("image",)),
    "frames.subscribe": MethodSpec("frames.json#/$defs/subscribe_params", "frames.json#/$defs/subscribe_result",
                                   ("image",)),
    "frames.ack": MethodSpec("frames.json#/$defs/ack_params", "frames.json#/$defs/empty_result"),
    "frames.unsubscribe": MethodSpec("frames.json#/$defs/unsubscribe_params", "frames.json#/$defs/empty_result"),
}.items():
    register_method(_name, _spec)

ITEMSIZE = {"u1": 1, "u2": 2, "i2": 2, "f4": 4}


@dataclass(frozen=True)
class Request:
    """A parsed, envelope-valid request. ``notification`` requests (no id) get no reply."""

    id: RequestId
    method: str
    params: Any
    notification: bool = False


#: The request whose handler is running (set by :meth:`Dispatcher.call`), for the few handlers
#: that need its id (``render`` tags its binary frame with it). A ContextVar, so concurrent
#: calls in separate tasks each see their own.
current_request: ContextVar[Request] = ContextVar("current_request")


# -- parsing ---------------------------------------------------------------------------

def parse_message(text: str | bytes) -> Request:
    """Parse one text message into a :class:`Request`.

    Raises:
        ParseError, InvalidRequest, MethodNotFound: with ``request_id`` set when the id
        could be read, so the reply can echo it.
    """
    obj = loads(text)
    if isinstance(obj, list):
        raise InvalidRequest("batches are not supported: send one request per message", path="")
    if not isinstance(obj, dict):
        raise InvalidRequest("a request is a JSON object {jsonrpc, method, params?, id?}", path="")
    rid = obj.get("id")
    readable_id = rid if isinstance(rid, (str, int)) and not isinstance(rid, bool) else None
    err = best_match(schemas.validator("envelope.json#/$defs/request").iter_errors(obj))
    if err is not None:
        exc = InvalidRequest(_describe(err, ""), path=pointer(err, ""), data={"reason": str(err.validator)})
        exc.request_id = readable_id
        raise exc
    method = obj["method"]
    if method not in METHODS:
        exc2 = MethodNotFound(method)
        exc2.request_id = readable_id
        raise exc2
    return Request(id=rid, method=method, params=obj.get("params", {}), notification="id" not in obj)


def validate_params(method: str, params: Any, limits: Limits | None = None) -> Any:
    """Check ``params`` against the method's schema, then its stateless limits.

    Returns the params unchanged. Note that JSON Schema counts ``512.0`` as an integer:
    handlers convert with ``int()`` where they need one.

    Raises:
        MethodNotFound, InvalidParams (data.path = first error by best_match), LimitExceeded.
    """
    spec = METHODS.get(method)
    if spec is None:
        raise MethodNotFound(method)
    err = best_match(schemas.validator(spec.params_schema_ref).iter_errors(params))
    if err is not None:
        raise InvalidParams(_describe(err, "/params"), path=pointer(err, "/params"), reason=str(err.validator))
    if limits is not None:
        if "image" in spec.checks:
            limits.check_image(int(params["width"]), int(params["height"]))
        if "volume_bytes" in spec.checks:
            x, y, z = (int(d) for d in params["dims"])
            limits.check_volume_bytes(x * y * z * ITEMSIZE[params["dtype"]], path="/params/dims")
    return params


def validate_result(method: str, result: Any) -> None:
    """Check a handler's result against the method's result schema (tests, strict servers)."""
    err = best_match(schemas.validator(METHODS[method].result_schema_ref).iter_errors(result))
    if err is not None:
        raise AssertionError(f"{method} result violates its schema: {_describe(err, '/result')}")


# -- dispatch ----------------------------------------------------------------------------

Handler = Callable[[Any, Any], Awaitable[Any]]


class Dispatcher:
    """Maps methods to async handlers ``handler(context, params)`` and errors to wire form.

    Args:
        limits: stateless limits checked after schema validation (None: skip).
        check_results: validate every result against its schema (tests run with it on,
            so a handler drifting from the contract fails loudly).
    """

    def __init__(self, limits: Limits | None = None, check_results: bool = False) -> None:
        self.limits = limits
        self.check_results = check_results
        self._handlers: dict[str, Handler] = {}

    def register(self, method: str, handler: Handler) -> None:
        if method not in METHODS:
            raise ValueError(f"{method!r} is not in the protocol's method table")
        if method in self._handlers:
            raise ValueError(f"a handler for {method!r} is already registered")
        self._handlers[method] = handler

    def method(self, name: str) -> Callable[[Handler], Handler]:
        """Decorator form of :meth:`register`."""
        def deco(fn: Handler) -> Handler:
            self.register(name, fn)
            return fn
        return deco

    @property
    def methods(self) -> frozenset[str]:
        return frozenset(self._handlers)

    def parse(self, text: str | bytes) -> Request | dict:
        """Parse and validate one message: a :class:`Request` ready for :meth:`call`, or the error reply.

        A broken envelope is always answered (we cannot tell it was meant as a
        notification); a well-formed notification with invalid params gives ``{}``: nothing
        to send, the problem is only logged.
        """
        try:
            req = parse_message(text)
        except RpcError as e:
            return error_message(e.request_id, e)
        try:
            params = validate_params(req.method, req.params, self.limits)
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
            handler = self._handlers.get(req.method)
            if handler is None:
                raise MethodNotFound(req.method, message=f"method {req.method!r} is not available on this server")
            result = await handler(context, req.params)
            if self.check_results:
                validate_result(req.method, result)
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
