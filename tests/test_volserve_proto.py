"""volserve_proto, the protocol package the server and the thin client share: JSON, errors, validation."""

from __future__ import annotations

import json

import pytest

from volserve_proto import validation
from volserve_proto.errors import (ERRORS_BY_CODE, InternalError, InvalidParams, LimitExceeded, ParseError, RpcError,
                                   UnknownId, from_wire)
from volserve_proto.jsonrpc import dumps, error_message, loads, notification_message, request_message


@pytest.mark.parametrize("text,reason", [
    ('{"a": NaN}', "non-finite number"),
    ('{"a": -Infinity}', "non-finite number"),
    ('{"a": 1e999}', "non-finite number"),            # overflows to inf without a NaN literal
    ('{"a": ', "syntax"),
    (b'\xff\xfe', "syntax"),
    ("[" * 100000, "depth"),
])
def test_strict_loads_refuses_what_json_is_not(text, reason):
    with pytest.raises(ParseError) as e:
        loads(text)
    assert e.value.code == -32700 and e.value.data["reason"] == reason


def test_loads_and_dumps_round_trip_exactly():
    msg = request_message(7, "scene.render", {"scene": "s-1", "width": 64, "height": 48, "q": 0.1 + 0.2})
    text = dumps(msg)
    assert " " not in text and loads(text) == msg == {"jsonrpc": "2.0", "id": 7, "method": "scene.render",
                                                      "params": {"scene": "s-1", "width": 64, "height": 48,
                                                                 "q": 0.30000000000000004}}
    assert request_message(None, "frames.ack", {"seq": 1}) == {"jsonrpc": "2.0", "method": "frames.ack",
                                                               "params": {"seq": 1}}   # notification: no id
    assert notification_message("server.shutdown", {}) == {"jsonrpc": "2.0", "method": "server.shutdown", "params": {}}
    with pytest.raises(ValueError):
        dumps({"x": float("nan")})


def test_errors_round_trip_through_the_wire():
    for code, cls in ERRORS_BY_CODE.items():
        wire = {"code": code, "message": "what to fix", "data": {"path": "/params/x"}}
        back = from_wire(json.loads(dumps(wire)))
        assert type(back) is cls and back.code == code and back.message == "what to fix"
        assert back.path == "/params/x" and back.to_wire() == wire
        assert json.loads(dumps(error_message(3, back))) == {"jsonrpc": "2.0", "id": 3, "error": wire}
    lim = from_wire(LimitExceeded("width", 9000, 4096, path="/params/width").to_wire())
    assert isinstance(lim, LimitExceeded) and lim.data == {"limit": "width", "value": 9000, "max": 4096,
                                                           "path": "/params/width"}
    assert from_wire(InternalError("abc123").to_wire()).error_id == "abc123"
    newer = from_wire({"code": -32099, "message": "from a newer server"})
    assert type(newer) is RpcError and newer.code == -32099 and str(newer) == "from a newer server"
    assert isinstance(from_wire({"code": -32001, "message": ""}), UnknownId)


def test_validation_reports_the_servers_paths():
    assert validation.available(), "the dev venv has jsonschema and the checkout has proto/schemas"
    # The table as server.hello lists it (capabilities.methods -> params references).
    from volserve.net.handlers import METHODS
    table = {name: spec.params for name, spec in METHODS.items()}
    ok = {"scene": "s-1", "width": 64, "height": 48}
    assert validation.validate_params("scene.render", ok, table) is ok
    cases = [
        ({"scene": "s-1", "width": 64}, "/params/height"),                         # required: the missing key
        ({**ok, "colour": 1}, "/params/colour"),                                   # additionalProperties: the extra key
        ({**ok, "width": 0}, "/params/width"),
    ]
    for params, path in cases:
        with pytest.raises(InvalidParams) as e:
            validation.validate_params("scene.render", params, table)
        assert e.value.path == path and e.value.message.startswith(path + ": ")
    assert validation.validate_params("job.submit", {"anything": 1}, table) == {"anything": 1}   # unknown: the server decides
