"""Protocol errors: one class per JSON-RPC error code, with a round trip to the wire form.

The server raises these from anywhere below the dispatcher; the dispatcher turns them
into ``{"code", "message", "data"}``. The Python client turns a wire error back into
the same class with :func:`from_wire`, so ``except UnknownId`` works on both sides.

Class tree::

    RpcError                      (base; code -32000 for codes this table does not know)
    ├── ParseError                -32700  not JSON, NaN/Infinity literals, garbage binary header
    ├── InvalidRequest            -32600  not a JSON-RPC 2.0 request object (batches too)
    ├── MethodNotFound            -32601  unknown method
    ├── InvalidParams             -32602  schema violation; data.path, data.reason
    ├── InternalError             -32603  bug; data.error_id (also in the server log)
    ├── UnknownId                 -32001  volume, scene, subscription or upload id
    ├── LimitExceeded             -32002  data.limit, data.value, data.max
    ├── PathOutsideDataDir        -32003  path resolves outside the data directory
    ├── FileNotFound              -32004  no such file in the data directory
    ├── BadVolume                 -32005  file exists but is not a readable volume
    ├── RenderFailed              -32006  the renderer could not produce the frame
    ├── UploadError               -32007  upload incomplete or inconsistent
    └── Cancelled                 -32008  the client cancelled the call (volume.cancel)

Messages are meant for a person: they say what was wrong and, where it helps, what to do.
Internal errors never carry a traceback to the client (the error id links to the log).
"""

from __future__ import annotations

from typing import Any, ClassVar

__all__ = [
    "RpcError", "ParseError", "InvalidRequest", "MethodNotFound", "InvalidParams", "InternalError",
    "UnknownId", "LimitExceeded", "PathOutsideDataDir", "FileNotFound", "BadVolume", "RenderFailed",
    "UploadError", "Cancelled", "StorageFull", "ERRORS_BY_CODE", "from_wire",
]


class RpcError(Exception):
    """Base of every error that travels to the client as a JSON-RPC error object.

    Args:
        message: text a person can act on; defaults to the class's ``default_message``.
        data: extra machine-readable fields (``limit``, ``error_id``...).
        path: JSON pointer of the offending field (``data.path``).
        reason: a short machine-readable cause (``data.reason``).
    """

    code: ClassVar[int] = -32000
    default_message: ClassVar[str] = "server error"
    #: JSON pointer used when the raiser gives none (e.g. ``/params/path`` for file errors).
    default_path: ClassVar[str | None] = None

    def __init__(self, message: str | None = None, data: dict[str, Any] | None = None, *,
                 path: str | None = None, reason: str | None = None) -> None:
        self.message = message or self.default_message
        self.data: dict[str, Any] = dict(data or {})
        path = path if path is not None else self.default_path
        if path is not None:
            self.data["path"] = path
        if reason is not None:
            self.data["reason"] = reason
        #: id of the request this error answers, when the parser could read it.
        self.request_id: str | int | None = None
        super().__init__(self.message)

    @property
    def path(self) -> str | None:
        """JSON pointer of the offending field, if known."""
        return self.data.get("path")

    def to_wire(self) -> dict[str, Any]:
        """The JSON-RPC error object."""
        out: dict[str, Any] = {"code": self.code, "message": self.message}
        if self.data:
            out["data"] = self.data
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.message!r}, data={self.data!r})"


class ParseError(RpcError):
    code = -32700
    default_message = "message is not valid JSON"


class InvalidRequest(RpcError):
    code = -32600
    default_message = "not a JSON-RPC 2.0 request"



class MethodNotFound(RpcError):
    code = -32601
    default_message = "unknown method"

    def __init__(self, method: str | None = None, message: str | None = None,
                 data: dict[str, Any] | None = None) -> None:
        d = dict(data or {})
        d.setdefault("path", "/method")
        if message is None and method is not None:
            message = f"unknown method {method!r}; server.hello lists the protocol version, see proto/README.md"
        super().__init__(message, d)


class InvalidParams(RpcError):
    """A parameter failed validation; ``path`` points at it from the message root."""

    code = -32602
    default_message = "invalid params"


class InternalError(RpcError):
    """A bug on the server; only the error id goes to the client, the traceback to the log."""

    code = -32603
    default_message = "internal server error"

    def __init__(self, error_id: str | None = None, message: str | None = None,
                 data: dict[str, Any] | None = None) -> None:
        d = dict(data or {})
        if error_id is not None:
            d["error_id"] = error_id
            message = message or f"internal server error (error id {error_id} in the server log)"
        super().__init__(message, d)

    @property
    def error_id(self) -> str | None:
        return self.data.get("error_id")


class UnknownId(RpcError):
    code = -32001
    default_message = "unknown id"

    def __init__(self, kind: str | None = None, ident: Any = None, path: str | None = None,
                 message: str | None = None, data: dict[str, Any] | None = None) -> None:
        if message is None and kind is not None:
            message = f"unknown {kind} id {ident!r} (ids belong to the connection that created them)"
        super().__init__(message, data, path=path)


class LimitExceeded(RpcError):
    code = -32002
    default_message = "limit exceeded"

    def __init__(self, limit: str | None = None, value: Any = None, maximum: Any = None,
                 path: str | None = None, message: str | None = None,
                 data: dict[str, Any] | None = None) -> None:
        d = dict(data or {})
        if limit is not None:
            d.update(limit=limit, value=value, max=maximum)
        if message is None and limit is not None:
            message = f"{limit} exceeded: {value} > {maximum} (server.hello lists the limits)"
        super().__init__(message, d, path=path)


class PathOutsideDataDir(RpcError):
    code = -32003
    default_message = "path is outside the data directory"

    default_path = "/params/path"


class FileNotFound(RpcError):
    code = -32004
    default_message = "file not found in the data directory"

    default_path = "/params/path"


class BadVolume(RpcError):
    code = -32005
    default_message = "volume could not be read"



class RenderFailed(RpcError):
    code = -32006
    default_message = "render failed"



class UploadError(RpcError):
    code = -32007
    default_message = "upload incomplete or inconsistent"


class Cancelled(RpcError):
    """A volume.open or volume.commit that volume.cancel stopped; ``data.path`` names the call's field."""

    code = -32008
    default_message = "cancelled"


class StorageFull(RpcError):
    """The server's disk for uploads is full or its upload quota is spent (``data.upload``, ``data.offset``
    name the upload and chunk when a chunk could not be stored); retry after closing uploaded volumes."""

    code = -32009
    default_message = "the server's upload storage is full"


ERRORS_BY_CODE: dict[int, type[RpcError]] = {
    cls.code: cls
    for cls in (ParseError, InvalidRequest, MethodNotFound, InvalidParams, InternalError, UnknownId,
                LimitExceeded, PathOutsideDataDir, FileNotFound, BadVolume, RenderFailed, UploadError,
                Cancelled, StorageFull)
}


def from_wire(error: dict[str, Any]) -> RpcError:
    """Rebuild the exception from a JSON-RPC error object (client side).

    Unknown codes give a plain :class:`RpcError` carrying that code, so a newer
    server's errors still surface with their number.
    """
    code = error.get("code")
    message = str(error.get("message") or "")
    data = error.get("data") if isinstance(error.get("data"), dict) else {}
    cls = ERRORS_BY_CODE.get(code) if isinstance(code, int) else None
    # Bypass the subclasses' convenience constructors: the wire form already holds the
    # final message and data, and rebuilding them would reword the message.
    exc = (cls or RpcError).__new__(cls or RpcError)
    Exception.__init__(exc, message)
    exc.message, exc.data, exc.request_id = message or exc.default_message, dict(data), None
    if cls is None:
        exc.code = code if isinstance(code, int) else RpcError.code  # type: ignore[misc]
    return exc
