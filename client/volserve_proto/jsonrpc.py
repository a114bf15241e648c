"""JSON-RPC 2.0 text messages of the volserve protocol: strict parsing, compact dumps, builders.

The method table is the server's (``volserve.net.handlers.METHODS``); clients learn it from
``server.hello`` (``capabilities.methods``) instead of keeping a copy.

Sans-I/O and standard library only, so the thin client imports it without the server's stack.
The server's dispatcher (``volserve.net.protocol``) parses with the same :func:`loads`, so a
message one side refuses the other side refuses too.
"""

from __future__ import annotations

import json
import math
from typing import Any

from .errors import ParseError, RpcError

__all__ = [
    "JSONRPC", "RequestId", "loads", "dumps", "request_message",
    "notification_message", "result_message", "error_message",
]

JSONRPC = "2.0"
RequestId = str | int | None


# -- parsing -------------------------------------------------------------------------------

class _NonFinite(ValueError):
    pass


def _reject_constant(name: str) -> Any:
    raise _NonFinite(name)


def _finite_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):  # "1e999" parses to inf without passing through parse_constant
        raise _NonFinite(text)
    return v


def loads(text: str | bytes) -> Any:
    """Strict JSON: NaN, Infinity and overflowing numbers are parse errors, not floats.

    Raises:
        ParseError: with ``data.reason`` ``non-finite number``, ``depth`` or ``syntax``.
    """
    try:
        return json.loads(text, parse_constant=_reject_constant, parse_float=_finite_float)
    except _NonFinite as e:
        raise ParseError(f"{e} is not a JSON number; send a finite number (or leave the field out)",
                         {"reason": "non-finite number"}) from None
    except RecursionError:
        raise ParseError("message nests too deeply", {"reason": "depth"}) from None
    except (ValueError, UnicodeDecodeError) as e:  # JSONDecodeError is a ValueError
        raise ParseError(f"message is not valid JSON: {e}", {"reason": "syntax"}) from None


# -- encoding ------------------------------------------------------------------------------

def dumps(msg: Any) -> str:
    """Compact JSON; refuses NaN so neither side sends what the other would refuse to read."""
    return json.dumps(msg, allow_nan=False, separators=(",", ":"))


def request_message(rid: RequestId, method: str, params: Any | None = None) -> dict:
    """A request (``rid`` None: a notification, which gets no reply)."""
    msg: dict[str, Any] = {"jsonrpc": JSONRPC, "method": method}
    if params is not None:
        msg["params"] = params
    if rid is not None:
        msg["id"] = rid
    return msg


def notification_message(method: str, params: dict) -> dict:
    return {"jsonrpc": JSONRPC, "method": method, "params": params}


def result_message(rid: RequestId, result: Any) -> dict:
    return {"jsonrpc": JSONRPC, "id": rid, "result": result}


def error_message(rid: RequestId, error: RpcError) -> dict:
    return {"jsonrpc": JSONRPC, "id": rid, "error": error.to_wire()}
