"""The sans-I/O protocol core, against proto/vectors/ and its own contracts — no sockets.

Two layers, as in the server:
* the core (:class:`Dispatcher.parse`: JSON, envelope, method table, params schema, stateless
  limits) must answer every ``layer: core`` vector exactly, and accept all others;
* a :class:`Session` driven directly (in-process fake renderer, no socket) must answer every
  vector, valid and invalid, with the expected result keys or error code and path.
"""

from __future__ import annotations

import asyncio
import json
import logging
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
for sub in ("server", "client", "tests"):
    if str(ROOT / sub) not in sys.path:
        sys.path.insert(0, str(ROOT / sub))

from jsonschema import Draft202012Validator  # noqa: E402

from volserve.net import schemas  # noqa: E402
from volserve.net.errors import (ERRORS_BY_CODE, InternalError, InvalidParams, LimitExceeded, RpcError,  # noqa: E402
                                 UnknownId, from_wire)
from volserve.net.framing import unpack_binary  # noqa: E402
from volserve.net.limits import Limits  # noqa: E402
from volserve.net.handlers import METHODS  # noqa: E402
from volserve.net.protocol import (Dispatcher, MethodSpec, MethodTable, Request, loads, parse_message,  # noqa: E402
                                   validate_params)

VECTORS = ROOT / "proto" / "vectors"
DUMMY_STATE = {"scene": "s-dummy", "volume": "v-dummy", "subscription": "f-dummy", "upload": "u-dummy",
               "job": "j-dummy"}


def load_vectors(kind: str) -> list[tuple[str, dict]]:
    return [(p.stem, json.loads(p.read_text())) for p in sorted((VECTORS / kind).glob("*.json"))]


VALID = load_vectors("valid")
INVALID = load_vectors("invalid")


def substitute(message: object, state: dict[str, str]) -> str:
    """The vector's message as text with ``"$name"`` placeholders replaced (see proto/vectors/README.md)."""
    if isinstance(message, str):
        return re.sub(r'"\$(\w+)"', lambda m: json.dumps(state[m.group(1)]), message)

    def walk(v: object) -> object:
        if isinstance(v, str) and v.startswith("$") and v[1:] in state:
            return state[v[1:]]
        if isinstance(v, dict):
            return {k: walk(x) for k, x in v.items()}
        if isinstance(v, list):
            return [walk(x) for x in v]
        return v

    return json.dumps(walk(message))


def check_error(reply: dict, expect: dict, name: str) -> None:
    assert "error" in reply, f"{name}: expected an error, got {reply}"
    err = reply["error"]
    assert err["code"] == expect["error_code"], f"{name}: {err}"
    assert err["message"], f"{name}: errors need a message a person can act on"
    if expect.get("path") is None:
        assert "path" not in err.get("data", {}), f"{name}: unexpected path in {err}"
    else:
        assert err.get("data", {}).get("path") == expect["path"], f"{name}: {err}"
    Draft202012Validator({"$ref": schemas.absolute("envelope.json#/$defs/failure")},
                         registry=schemas.registry()).validate(reply)


# -- the vectors themselves ----------------------------------------------------------------

def test_vector_files_are_well_formed():
    assert len(VALID) >= 20 and len(INVALID) >= 60
    for name, v in VALID + INVALID:
        assert set(v) >= {"description", "message", "expect"}, name
        assert isinstance(v["message"], (str, dict, list)), name
    for name, v in INVALID:
        assert v["expect"]["error_code"] in ERRORS_BY_CODE, name
        assert v["layer"] in ("core", "session"), name
    for name, v in VALID:
        assert isinstance(v["expect"]["result_keys"], list), name


@pytest.mark.parametrize("name,vector", INVALID, ids=[n for n, _ in INVALID])
def test_core_invalid_vectors(name, vector):
    parsed = Dispatcher(METHODS, Limits()).parse(substitute(vector["message"], DUMMY_STATE))
    if vector["layer"] == "core":
        assert isinstance(parsed, dict), f"{name}: the core accepted it"
        check_error(parsed, vector["expect"], name)
    else:
        # Stateful checks belong to the session: the core must let the message through.
        assert isinstance(parsed, Request), f"{name}: the core refused a message only the session can judge: {parsed}"


@pytest.mark.parametrize("name,vector", VALID, ids=[n for n, _ in VALID])
def test_core_valid_vectors(name, vector):
    parsed = Dispatcher(METHODS, Limits()).parse(substitute(vector["message"], DUMMY_STATE))
    assert isinstance(parsed, Request), f"{name}: {parsed}"
    assert parsed.notification == bool(vector["expect"].get("no_response")), name


# -- the vectors through a Session (no socket) ---------------------------------------------

@pytest.fixture(scope="module")
def data_dir(tmp_path_factory) -> Path:
    """The vectors' data-directory fixture (proto/vectors/README.md): broken.nrrd, escape/, sub/."""
    from gateway_helpers import make_data_dir
    return make_data_dir(tmp_path_factory.mktemp("vectors"))


async def _session_run(vector: dict, data_dir: Path, state_dir: Path) -> tuple[dict | None, list, dict]:
    from fake_engine import InlineBackend
    from volserve.net.scheduler import FrameScheduler
    from volserve.net.session import Services, Session

    backend = InlineBackend()
    scheduler = FrameScheduler(backend.render)
    scheduler.start()
    services = Services(limits=Limits(), data_dir=data_dir, state_dir=state_dir, backend=backend,
                        scheduler=scheduler, check_results=True)
    out: list = []
    session = Session(services, out.append)
    try:
        vol = await session.request("volume.open", {"synthetic": {"kind": "sphere", "size": 16}})
        scene = await session.request("scene.create", {"volume": vol["id"]})
        sub = await session.request("frames.subscribe", {"scene": scene["id"], "width": 8, "height": 8,
                                                         "format": "raw"})
        up = await session.request("volume.upload", {"name": "partial", "dims": [512, 512, 8], "dtype": "u1"})
        from jobs_fakes import finished_job
        from volserve.net.handlers.jobs import service as job_service
        state = {"volume": vol["id"], "scene": scene["id"], "subscription": sub["subscription"],
                 "upload": up["upload"], "job": finished_job(job_service(session))}
        await asyncio.sleep(0.01)  # let the subscription's first frame go out before we count
        out.clear()
        await session.handle_text(substitute(vector["message"], state))
        while session._tasks:
            await asyncio.gather(*session._tasks, return_exceptions=True)
        await asyncio.sleep(0.01)
        texts = [json.loads(m) for m in out if isinstance(m, str)]
        binaries = [unpack_binary(m)[0] for m in out if isinstance(m, bytes)]
        replies = [t for t in texts if "id" in t]
        assert len(replies) <= 1, replies
        return (replies[0] if replies else None), binaries, state
    finally:
        await session.close()
        await scheduler.stop()


@pytest.mark.parametrize("name,vector", INVALID, ids=[n for n, _ in INVALID])
def test_session_invalid_vectors(name, vector, data_dir, tmp_path):
    reply, _, _ = asyncio.run(_session_run(vector, data_dir, tmp_path))
    assert reply is not None, f"{name}: no reply"
    check_error(reply, vector["expect"], name)


@pytest.mark.parametrize("name,vector", VALID, ids=[n for n, _ in VALID])
def test_session_valid_vectors(name, vector, data_dir, tmp_path):
    reply, binaries, _ = asyncio.run(_session_run(vector, data_dir, tmp_path))
    expect = vector["expect"]
    if expect.get("no_response"):
        assert reply is None, f"{name}: a notification was answered: {reply}"
        return
    assert reply is not None and "result" in reply, f"{name}: {reply}"
    assert set(expect["result_keys"]) <= set(reply["result"]), f"{name}: {reply['result']}"
    frames = [h for h in binaries if h.get("request") == reply["id"]]
    assert len(frames) == expect.get("binary_frames", 0), f"{name}: {binaries}"
    header_schema = {"frame": schemas.validator("binary.json#/$defs/frame"),
                     "thumbnail": schemas.validator("jobs.json#/$defs/thumbnail_header")}
    for h in frames:
        header_schema[h["type"]].validate(h)
        assert h["width"] == reply["result"]["width"] and h["height"] == reply["result"]["height"]


# -- the method table and the dispatcher ---------------------------------------------------

def test_every_method_has_resolvable_schemas_and_a_handler():
    d = Dispatcher(METHODS, Limits())
    assert d.methods == frozenset(METHODS) and len(METHODS) >= 16
    for name, spec in METHODS.items():
        assert spec.name == name and spec.handler is not None, name
        assert schemas.schema_at(spec.params) is not None, name
        assert schemas.schema_at(spec.result) is not None, name


def test_handlers_live_in_the_module_of_their_noun():
    module_of = {"server": "server", "volume": "volumes", "scene": "scenes", "frames": "frames", "tf": "tf",
                 "jobs": "jobs"}
    for name, spec in METHODS.items():
        noun = name.split(".")[0] if "." in name else "scene"
        assert spec.handler.__module__ == f"volserve.net.handlers.{module_of[noun]}", name


def _table(*names: str, handler=None) -> MethodTable:
    t = MethodTable()
    for n in names:
        spec = METHODS[n]
        t.register(MethodSpec(n, spec.params, spec.result, handler, spec.concurrent, spec.checks))
    return t


def test_registering_twice_raises():
    t = MethodTable()

    async def h(ctx, params):
        return {}

    t.method("tf.presets", params="scene.json#/$defs/presets_params", result="scene.json#/$defs/presets_result")(h)
    with pytest.raises(ValueError, match="already registered"):
        t.method("tf.presets", params="scene.json#/$defs/presets_params",
                 result="scene.json#/$defs/presets_result")(h)
    with pytest.raises(ValueError, match="already registered"):
        METHODS.register(MethodSpec("server.hello", "server.json#/$defs/hello_params",
                                    "server.json#/$defs/hello_result"))
    with pytest.raises(ValueError, match="noun.verb"):
        t.register(MethodSpec("Frames-Ack", "frames.json#/$defs/ack_params", "frames.json#/$defs/empty_result"))
    with pytest.raises(ValueError, match="unknown check"):
        t.register(MethodSpec("frames.ack", "frames.json#/$defs/ack_params", "frames.json#/$defs/empty_result",
                              checks=("imgae",)))


def test_a_declared_method_without_handler_is_not_available():
    reply = asyncio.run(Dispatcher(_table("tf.presets")).handle(
        '{"jsonrpc":"2.0","id":3,"method":"tf.presets","params":{}}', None))
    assert reply["error"]["code"] == -32601 and "not available" in reply["error"]["message"]


def test_internal_error_sends_an_id_not_a_traceback(caplog):
    async def boom(ctx, params):
        raise KeyError("secret detail")

    d = Dispatcher(_table("tf.presets", handler=boom))
    with caplog.at_level(logging.ERROR, logger="volserve.net"):
        reply = asyncio.run(d.handle('{"jsonrpc":"2.0","id":7,"method":"tf.presets","params":{}}', None))
    err = reply["error"]
    assert err["code"] == InternalError.code and reply["id"] == 7
    error_id = err["data"]["error_id"]
    assert "secret" not in json.dumps(reply) and "Traceback" not in json.dumps(reply)
    logged = [r for r in caplog.records if error_id in r.getMessage()]
    assert logged and logged[0].exc_info is not None  # the traceback is in the log, under that id


def test_rpc_errors_from_handlers_keep_code_and_data():
    async def missing(ctx, params):
        raise UnknownId("scene", "s-x", path="/params/id")

    d = Dispatcher(_table("scene.get", handler=missing))
    reply = asyncio.run(d.handle('{"jsonrpc":"2.0","id":"a","method":"scene.get","params":{"id":"s-x"}}', None))
    assert reply == {"jsonrpc": "2.0", "id": "a", "error": UnknownId("scene", "s-x", path="/params/id").to_wire()}


def test_check_results_catches_handlers_drifting_from_the_schema():
    async def bad(ctx, params):
        return {"presets": "not a list"}

    d = Dispatcher(_table("tf.presets", handler=bad), check_results=True)
    reply = asyncio.run(d.handle('{"jsonrpc":"2.0","id":1,"method":"tf.presets"}', None))
    assert reply["error"]["code"] == InternalError.code


def test_notifications_are_never_answered():
    calls = []

    async def h(ctx, params):
        calls.append(params)
        raise UnknownId("subscription", "x")

    d = Dispatcher(_table("frames.ack", handler=h))
    assert asyncio.run(d.handle('{"jsonrpc":"2.0","method":"frames.ack","params":{"subscription":"x","seq":1}}', None)) is None
    assert calls == [{"subscription": "x", "seq": 1}]
    # invalid params of a notification: dropped (logged), not answered
    assert asyncio.run(d.handle('{"jsonrpc":"2.0","method":"frames.ack","params":{"seq":-1}}', None)) is None


def test_parse_errors_echo_the_id_when_readable():
    with pytest.raises(RpcError) as e:
        parse_message('{"jsonrpc":"1.0","id":"x9","method":"server.hello"}', METHODS)
    assert e.value.request_id == "x9"
    with pytest.raises(RpcError) as e:
        parse_message('{"jsonrpc":"2.0","id":true,"method":"server.hello"}', METHODS)
    assert e.value.request_id is None


def test_strict_json():
    assert loads('{"a": 1.5, "b": [1, 2]}') == {"a": 1.5, "b": [1, 2]}
    for bad in ("NaN", "[Infinity]", '{"x": -Infinity}', "[1e400]", "[" * 100000):
        with pytest.raises(RpcError) as e:
            loads(bad)
        assert e.value.code == -32700


def test_limits_checked_after_schema_and_configurable():
    small = Limits(max_image_side=256, max_image_pixels=256 * 128)
    validate_params(METHODS, "scene.render", {"scene": "s", "width": 256, "height": 128}, small)
    with pytest.raises(LimitExceeded) as e:
        validate_params(METHODS, "scene.render", {"scene": "s", "width": 256, "height": 129}, small)
    assert e.value.data == {"limit": "max_image_pixels", "value": 256 * 129, "max": 256 * 128, "path": "/params/width"}
    with pytest.raises(InvalidParams):  # the schema comes first: a string is not "too big"
        validate_params(METHODS, "scene.render", {"scene": "s", "width": "9999", "height": 1}, small)


def test_errors_round_trip_through_the_wire_form():
    for code, cls in ERRORS_BY_CODE.items():
        exc = cls()
        exc.data.update(path="/params/x")
        back = from_wire(exc.to_wire())
        assert type(back) is cls and back.code == code and back.message == exc.message and back.data == exc.data
    unknown = from_wire({"code": -32099, "message": "newer server"})
    assert type(unknown) is RpcError and unknown.code == -32099


def test_limits_from_files_and_overrides(tmp_path):
    toml = tmp_path / "volserve.toml"
    toml.write_text("[limits]\nmax_image_side = 2048\nframes_in_flight = 3\n")
    lim = Limits.load(toml, ["max_connections=8"])
    assert (lim.max_image_side, lim.frames_in_flight, lim.max_connections) == (2048, 3, 8)
    assert lim.max_message_bytes == Limits().max_message_bytes
    js = tmp_path / "limits.json"
    js.write_text(json.dumps({"max_scenes_per_connection": 2}))
    assert Limits.from_file(js).max_scenes_per_connection == 2
    with pytest.raises(ValueError, match="unknown limit"):
        Limits.load(None, ["max_imagesize=1"])
    with pytest.raises(ValueError):
        Limits(frames_in_flight=0)
    hello_limits = schemas.validator("server.json#/$defs/limits")
    hello_limits.validate(lim.to_json())


def test_schema_files_are_valid_2020_12_with_ids():
    files = schemas.schema_files()
    assert set(files) >= {"envelope.json", "server.json", "volume.json", "scene.json", "render.json",
                          "frames.json", "binary.json"}
    for name, doc in files.items():
        Draft202012Validator.check_schema(doc)
        assert doc["$id"] == schemas.BASE_URI + name


def test_asyncapi_references_existing_schemas():
    text = (ROOT / "proto" / "asyncapi.yaml").read_text()
    assert text.startswith("asyncapi: 3.0.0") or "\nasyncapi: 3.0.0" in text or "asyncapi: '3.0.0'" in text
    refs = re.findall(r"\$ref: '?\"?(\./schemas/[\w.]+\.json)#([^'\"\s]+)", text)
    assert refs, "asyncapi.yaml should reference the JSON schemas"
    for file, fragment in refs:
        schemas.schema_at(f"{Path(file).name}#{fragment}")


def _yaml_blocks(section: str, indent: int) -> dict[str, str]:
    """``key: block`` of the mapping at ``indent`` spaces in a (regular, hand-written) YAML section."""
    pad = " " * indent
    parts = re.split(rf"^{pad}([\w.-]+):\n", section, flags=re.M)
    return {parts[i]: parts[i + 1] for i in range(1, len(parts) - 1, 2)}


def asyncapi_methods() -> dict[str, tuple[str, str]]:
    """method -> (params ref, result ref) as proto/asyncapi.yaml's operations and messages say."""
    text = (ROOT / "proto" / "asyncapi.yaml").read_text()
    operations = text.split("\noperations:\n", 1)[1].split("\ncomponents:\n", 1)[0]
    messages = _yaml_blocks(text.split("\n  messages:\n", 2)[-1], 4)

    def ref(message: str, field: str) -> str:
        m = re.search(rf"^\s+{field}:\n\s+\$ref: '\./schemas/([\w.]+#[^']+)'", messages[message], re.M)
        assert m, f"asyncapi.yaml: message {message} has no {field} $ref"
        return m.group(1)

    out = {}
    for block in _yaml_blocks(operations, 2).values():
        title = re.search(r"^    title: (.+)$", block, re.M).group(1)
        if "action: receive" not in block or "." not in title:
            continue  # binary upload chunks, server -> client messages
        request, result = re.findall(r"#/channels/ws/messages/(\w+)'", block)[:2]
        out[title] = (ref(request, "params"), ref(result, "result"))
    return out


def readme_methods() -> dict[str, str]:
    """method -> its ``runs`` column (concurrent / in order) in proto/README.md's method table."""
    readme = (ROOT / "proto" / "README.md").read_text()
    table = readme.split("## Methods", 1)[1].split("###", 1)[0]
    return {m.group(1): m.group(2).strip() for m in re.finditer(r"^\| `([\w.]+)` \|.*\|([^|]+)\|$", table, re.M)}


def test_readme_asyncapi_and_registry_agree():
    registry = {name: (spec.params, spec.result) for name, spec in METHODS.items()}
    assert asyncapi_methods() == registry
    runs = {name: "concurrent" if spec.concurrent else "in order" for name, spec in METHODS.items()}
    assert readme_methods() == runs


def test_the_protocol_core_imports_no_io():
    """Sans-I/O: the core parses, validates and dispatches without asyncio, sockets or GL."""
    import subprocess
    code = ("import sys; import volserve.net.protocol; "
            "print(sorted(m for m in ('asyncio', 'socket', 'websockets', 'moderngl', 'pyopencl', "
            "'volserve.net.handlers', 'volserve.net.session', 'volserve.net.gateway') if m in sys.modules))")
    env_path = f"{ROOT / 'server'}:{ROOT / 'client'}"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": env_path, "PATH": "/usr/bin:/bin"}).stdout.strip()
    assert out == "[]"
