"""Binary websocket messages: 4-byte big-endian header length N, N bytes of JSON, payload.

Sans-I/O (no sockets, no event loop); the gateway and the Python client both use it. The
header is a JSON object (``binary.json``: frame or upload). Garbage raises
:class:`~.errors.ParseError` with a reason, never an IndexError or a UnicodeError.
"""

from __future__ import annotations

import json
import struct
from typing import Any

from .errors import ParseError

_LEN = struct.Struct(">I")
#: Headers are a few hundred bytes; 64 KiB bounds what a forged length makes us decode.
MAX_HEADER_BYTES = 64 * 1024


def pack_binary(header: dict[str, Any], payload: bytes | bytearray | memoryview = b"") -> bytes:
    """Build one binary message. The header must be a JSON object with finite numbers."""
    if not isinstance(header, dict):
        raise TypeError("binary header must be a dict")
    head = json.dumps(header, allow_nan=False, separators=(",", ":")).encode("utf-8")
    if len(head) > MAX_HEADER_BYTES:
        raise ValueError(f"binary header is {len(head)} bytes, more than {MAX_HEADER_BYTES}")
    return b"".join((_LEN.pack(len(head)), head, bytes(payload) if isinstance(payload, memoryview) else payload))


def unpack_binary(data: bytes | bytearray | memoryview) -> tuple[dict[str, Any], bytes]:
    """Split one binary message into (header, payload).

    Raises:
        ParseError: too short, header length beyond the message or above
            :data:`MAX_HEADER_BYTES`, header not UTF-8 JSON, or not an object.
    """
    buf = memoryview(data)
    if len(buf) < _LEN.size:
        raise ParseError(f"binary message of {len(buf)} bytes is shorter than its 4-byte header length",
                         {"reason": "truncated"})
    (n,) = _LEN.unpack_from(buf, 0)
    if n > MAX_HEADER_BYTES:
        raise ParseError(f"binary header length {n} exceeds {MAX_HEADER_BYTES} bytes", {"reason": "header too long"})
    end = _LEN.size + n
    if end > len(buf):
        raise ParseError(f"binary header length {n} runs past the end of the {len(buf)}-byte message",
                         {"reason": "truncated"})
    try:
        header = json.loads(bytes(buf[_LEN.size:end]).decode("utf-8"),
                            parse_constant=_reject_constant)
    except RecursionError:
        raise ParseError("binary header nests too deeply", {"reason": "depth"}) from None
    except (UnicodeDecodeError, ValueError) as e:
        raise ParseError(f"binary header is not UTF-8 JSON: {e}", {"reason": "header syntax"}) from None
    if not isinstance(header, dict):
        raise ParseError("binary header must be a JSON object", {"reason": "header type"})
    return header, bytes(buf[end:])


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")
