"""Binary message framing (volserve_proto.framing): 4-byte big-endian header length, JSON header, payload."""

from __future__ import annotations

import json
import struct
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT / "client") not in sys.path:
    sys.path.insert(0, str(ROOT / "client"))

# The one implementation (volserve.net.framing re-exports it for the server).
from volserve_proto import schemas  # noqa: E402
from volserve_proto.errors import ParseError  # noqa: E402
from volserve_proto.framing import MAX_HEADER_BYTES, pack_binary, unpack_binary  # noqa: E402


def test_round_trip_and_layout():
    header = {"type": "upload", "upload": "u-1", "offset": 1048576}
    payload = bytes(range(256)) * 5
    msg = pack_binary(header, payload)
    (n,) = struct.unpack(">I", msg[:4])
    assert json.loads(msg[4:4 + n]) == header      # big-endian length, then UTF-8 JSON
    assert msg[4 + n:] == payload
    assert unpack_binary(msg) == (header, payload)
    assert unpack_binary(bytearray(msg)) == (header, payload)
    assert unpack_binary(memoryview(msg)) == (header, payload)


def test_empty_payload_and_unicode_header():
    h = {"type": "frame", "scene": "s", "name": "Schädel \u2603"}
    assert unpack_binary(pack_binary(h)) == (h, b"")


def test_large_payload_not_mangled():
    payload = bytes(8 * 1024 * 1024)
    h, p = unpack_binary(pack_binary({"k": 1}, memoryview(payload)))
    assert len(p) == len(payload) and h == {"k": 1}


@pytest.mark.parametrize("data,reason", [
    (b"", "truncated"),
    (b"\x00\x00\x00", "truncated"),
    (struct.pack(">I", 100) + b"{}", "truncated"),                       # length past the end
    (struct.pack(">I", MAX_HEADER_BYTES + 1) + b"x" * 10, "header too long"),
    (struct.pack(">I", 0xFFFFFFFF), "header too long"),
    (struct.pack(">I", 2) + b"\xff\xfe", "header syntax"),               # not UTF-8
    (struct.pack(">I", 3) + b"{x}", "header syntax"),                     # not JSON
    (struct.pack(">I", 0), "header syntax"),                              # empty header
    (struct.pack(">I", 2) + b"[]", "header type"),                        # not an object
    (struct.pack(">I", 11) + b'{"a": NaN} ', "header syntax"),            # NaN is not JSON
])
def test_garbage_raises_parse_error(data, reason):
    with pytest.raises(ParseError) as e:
        unpack_binary(data)
    assert e.value.code == -32700 and e.value.data["reason"] == reason


def test_pack_refuses_what_unpack_would_refuse():
    with pytest.raises(ValueError):
        pack_binary({"x": float("nan")}, b"")
    with pytest.raises(TypeError):
        pack_binary(["not", "a", "dict"], b"")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        pack_binary({"x": "y" * MAX_HEADER_BYTES}, b"")


def test_headers_match_binary_schema():
    upload = schemas.validator("binary.json#/$defs/upload")
    upload.validate(unpack_binary(pack_binary({"type": "upload", "upload": "u-1", "offset": 0}, b"abc"))[0])
    assert list(upload.iter_errors({"type": "upload", "upload": "u-1", "offset": -1}))
    frame = schemas.validator("binary.json#/$defs/frame")
    base = {"type": "frame", "scene": "s-1", "seq": 1, "format": "raw", "width": 2, "height": 2, "channels": 4,
            "dtype": "float32", "render_ms": 1.0, "encode_ms": 0.0, "quality": "still"}
    frame.validate({**base, "request": 3})
    frame.validate({**base, "subscription": "f-1", "dropped": 2})
    assert list(frame.iter_errors(base))                                        # neither request nor subscription
    assert list(frame.iter_errors({**base, "request": 3, "subscription": "f-1"}))  # both
