"""``volserve bench fuzz --messages N --seed S``: a seeded protocol fuzzer against one server.

Every message is a mutation of a protocol test vector (``proto/vectors/{valid,invalid}``, with
their placeholders bound to live objects of the connection), of the envelope, or a binary
upload frame; the mutators:

* **values** — a field replaced by another type, a boundary number (0, -1, 2^31, 2^63, 1e308,
  -0.0, 0.5), a long, empty, control-character, ``../``, NUL or lone-surrogate string, an id of
  another kind; **structure** — a field dropped, an unknown field added, params as an array;
* **nesting** — a value replaced by arrays/objects 2 .. 5000 deep (past the parser's recursion);
* **text** — non-finite literals (``NaN``, ``1e999``), truncation, a random byte flipped,
  duplicated keys, a 40-digit integer, a batch, a bare scalar, invalid UTF-8 (sent as binary);
* **binary** — upload frames with a wrong header length (short, past the end, above the
  limit), a header that is not JSON, not an object, too deep, with wrong types or extra keys,
  payloads of the wrong size, offsets off the chunk grid, unknown upload ids.

Replies are checked: a request with an id must be answered (an error or a result), never
with ``-32603`` (an internal error: a bug) and never by the connection closing with 1011;
notifications must not be answered. The server's RSS is sampled. The report counts
messages, replies by code, internal errors (with the message that caused each), crashes
and closes, and the RSS range. The same seed gives the same messages.

The server is started with the fake engine (no GL: the fuzzer exercises parsing,
validation, the session and the scheduler; renders cost nothing) unless ``--url`` names one.
"""

from __future__ import annotations

import asyncio
import copy
import json
import os
import random
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections import Counter
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[3]
VECTORS = ROOT / "proto" / "vectors"
TOKEN = "fuzz-token-0123456789abcdef"

STRINGS = ["", "x" * 5000, "\n\r\t\x00", "../../../etc/passwd", "\ud800", "é☃😀", "$scene", "null", "s-000000000000",
           "%2e%2e/", "a" * 257, " ", "\u2028FORGED"]
NUMBERS = [0, -1, 1, 2**31, 2**63, -(2**63), 1e308, -0.0, 0.5, 4097, 65536, 1e-9, 3.0]
FIELDS = ["width", "height", "format", "quality", "scene", "volume", "id", "subscription", "seq", "camera", "render",
          "tf", "lights", "path", "synthetic", "upload", "dims", "dtype", "interacting", "preset", "x"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def load_vectors() -> list[dict]:
    out = []
    for kind in ("valid", "invalid"):
        for p in sorted((VECTORS / kind).glob("*.json")):
            v = json.loads(p.read_text())
            if "$job" in json.dumps(v):
                continue   # needs a finished search job; the jobs' own tests cover those
            out.append(v["message"])
    return out


def deep(depth: int, rng: random.Random) -> Any:
    v: Any = 0
    for _ in range(depth):
        v = [v] if rng.random() < 0.7 else {"a": v}
    return v


def deep_text(depth: int) -> str:
    return "[" * depth + "]" * depth


class Mutator:
    """Seeded message generator (see the module docstring)."""

    def __init__(self, seed: int, vectors: list[Any]) -> None:
        self.rng = random.Random(seed)
        self.vectors = vectors

    def value(self) -> Any:
        r = self.rng.random()
        if r < 0.25:
            return self.rng.choice(STRINGS)
        if r < 0.5:
            return self.rng.choice(NUMBERS)
        if r < 0.6:
            return self.rng.choice([None, True, False, [], {}, [1, 2, 3], {"x": 1}])
        if r < 0.75:
            return deep(self.rng.choice([2, 8, 31, 32, 33, 100, 500, 980, 1200, 5000]), self.rng)
        return self.rng.choice([[0.0] * 3, [1e308] * 4, {"min": [0, 0, 0], "max": [1, 1, 1]}, "jpeg", "raw", "png"])

    def mutate_obj(self, obj: Any, budget: int = 3) -> Any:
        obj = copy.deepcopy(obj)
        for _ in range(self.rng.randint(1, budget)):
            paths = list(_paths(obj))
            if not paths:
                break
            path = self.rng.choice(paths)
            parent, key = _at(obj, path)
            op = self.rng.random()
            if parent is None:
                obj = self.value()
            elif op < 0.45:
                parent[key] = self.value()
            elif op < 0.6 and isinstance(parent, dict):
                parent.pop(key, None)
            elif op < 0.75 and isinstance(parent, dict):
                parent[self.rng.choice(FIELDS)] = self.value()
            elif op < 0.85:
                parent[key] = [parent[key]] if self.rng.random() < 0.5 else {"value": parent[key]}
            else:
                parent[key] = deep(self.rng.choice([33, 990, 1100, 3000]), self.rng)
        return obj

    def text(self, state: dict[str, str]) -> tuple[str | bytes, bool]:
        """One message and whether it expects a reply (False: a notification or a binary frame)."""
        r = self.rng.random()
        base = substitute(self.rng.choice(self.vectors), state)
        if isinstance(base, str):
            try:
                base_obj: Any = json.loads(base)
            except (ValueError, RecursionError):
                return base, True
        else:
            base_obj = base
        if r < 0.55:
            try:
                msg = self.mutate_obj(base_obj)
            except RecursionError:   # a vector that is itself a nesting bomb: send it as it is
                return base if isinstance(base, str) else _dumps(base_obj), True
            return _dumps(msg), _wants_reply(msg)
        if r < 0.7:
            env = dict(base_obj) if isinstance(base_obj, dict) else {"jsonrpc": "2.0", "id": 1, "method": "server.hello"}
            k = self.rng.choice(["jsonrpc", "id", "method", "params"])
            env[k] = self.value() if self.rng.random() < 0.8 else deep(self.rng.choice([40, 1500]), self.rng)
            if self.rng.random() < 0.2:
                env.pop("id", None)
            return _dumps(env), _wants_reply(env)
        text = base if isinstance(base, str) else _dumps(base_obj)
        choice = self.rng.randrange(9)
        if choice == 0:
            return _text_wants(text[: self.rng.randrange(max(1, len(text)))])
        if choice == 1:
            i = self.rng.randrange(max(1, len(text)))
            return _text_wants(text[:i] + chr(self.rng.randrange(32, 127)) + text[i + 1:])
        if choice == 2:
            return _text_wants(re.sub(r"(-?\d+(\.\d+)?)(?=[,}\]])", lambda m: self.rng.choice(
                ["NaN", "1e999", "-Infinity", "1" * 40, m.group(0)]), text, count=1))
        if choice == 3:
            return text[:-1] + ',"id":2,"id":{"x":1}}' if text.endswith("}") else text, True
        if choice == 4:
            return "[" + text + "," + text + "]", True
        if choice == 5:
            return self.rng.choice(["1", '"x"', "null", "true", "[]", "{}"]), True
        if choice == 6:
            return '{"jsonrpc":"2.0","id":' + deep_text(self.rng.choice([100, 995, 1005, 4000])) + \
                ',"method":"server.hello"}', True
        if choice == 7:
            return '{"jsonrpc":"2.0","id":9,"method":"scene.update","params":{"id":' + json.dumps(state["scene"]) + \
                ',"camera":' + deep_text(self.rng.choice([20, 990, 1010, 6000])) + "}}", True
        return _BadText(text.encode("utf-8")[:-1] + b"\xff\xfe"), False   # a text frame that is not UTF-8

    def binary(self, state: dict[str, str]) -> bytes:
        header: Any = {"type": "upload", "upload": state["upload"], "offset": 0}
        payload = b"\x00" * self.rng.choice([0, 1, 8, 1024, 1 << 20])
        r = self.rng.randrange(8)
        if r == 0:
            header = self.mutate_obj(header)
        elif r == 1:
            header = {"type": "upload", "upload": state["upload"], "offset": self.rng.choice([1, -1, 2**40, 3 << 20])}
        elif r == 2:
            header = {"type": "upload", "upload": "u-000000000000", "offset": 0}
        elif r == 3:
            header = {"type": "upload", "upload": state["upload"], "offset": 0, "x": deep(self.rng.choice([33, 1200]),
                                                                                      self.rng)}
        raw = _dumps(header).encode() if r != 4 else b"not json" + bytes([self.rng.randrange(256)])
        n = len(raw)
        if r == 5:
            n = self.rng.choice([0, n + 100, 1 << 31, 70000])
        if r == 6:
            return self.rng.randbytes(self.rng.randrange(0, 8))
        return n.to_bytes(4, "big") + raw + payload

    def message(self, state: dict[str, str]) -> tuple[str | bytes, bool]:
        if self.rng.random() < 0.15:
            return self.binary(state), False
        return self.text(state)


class _BadText(bytes):
    """Bytes sent as a *text* frame (invalid UTF-8): the server must close with 1007, nothing worse."""


def _dumps(obj: Any) -> str:
    try:
        return json.dumps(obj)
    except (ValueError, RecursionError):
        return '{"jsonrpc":"2.0","id":1,"method":"server.hello"}'


def _text_wants(text: str) -> tuple[str, bool]:
    """A text mutation and whether it expects a reply: one that still parses as an object without
    ``id`` is a notification (a changed character in a notification's params, e.g.), which may
    get an error with id null or nothing; anything else must be answered."""
    try:
        return text, _wants_reply(json.loads(text))
    except (ValueError, RecursionError):
        return text, True


def _wants_reply(msg: Any) -> bool:
    # A JSON-RPC notification (an object without "id") gets no reply, even a wrong one.
    return not (isinstance(msg, dict) and "id" not in msg)


def _paths(obj: Any, max_depth: int = 8) -> Any:
    """Paths to the values of ``obj`` down to ``max_depth`` (iterative: vectors may nest 5000 deep)."""
    todo: list[tuple[Any, tuple]] = [(obj, ())]
    while todo:
        v, prefix = todo.pop()
        yield prefix
        if len(prefix) >= max_depth:
            continue
        if isinstance(v, dict):
            todo.extend((x, prefix + (k,)) for k, x in v.items())
        elif isinstance(v, list):
            todo.extend((x, prefix + (i,)) for i, x in enumerate(v))


def _at(obj: Any, path: tuple) -> tuple[Any, Any]:
    if not path:
        return None, None
    parent = obj
    for k in path[:-1]:
        parent = parent[k]
    return parent, path[-1]


def substitute(message: Any, state: dict[str, str]) -> Any:
    if isinstance(message, str):
        return re.sub(r'"\$(\w+)"', lambda m: json.dumps(state.get(m.group(1), m.group(0))), message)

    def walk(v: Any) -> Any:
        if isinstance(v, str) and v.startswith("$") and v[1:] in state:
            return state[v[1:]]
        if isinstance(v, dict):
            return {k: walk(x) for k, x in v.items()}
        if isinstance(v, list):
            return [walk(x) for x in v]
        return v
    return walk(message)


# -- the run ---------------------------------------------------------------------------------------

class Report:
    def __init__(self) -> None:
        self.sent = 0
        self.codes: Counter = Counter()
        self.internal: list[dict] = []
        self.closes: Counter = Counter()
        self.unanswered = 0
        self.unexpected_closes: list[dict] = []
        self.unanswered_examples: list[str] = []
        self.rss_mib: list[float] = []
        self.connections = 0

    def to_json(self, seconds: float, seed: int, server: str) -> dict:
        return {"bench": "fuzz", "seed": seed, "messages": self.sent, "seconds": round(seconds, 1), "server": server,
                "connections": self.connections, "replies_by_code": dict(sorted(self.codes.items(), key=str)),
                "internal_errors": len(self.internal), "internal_examples": self.internal[:5],
                "closes_by_code": dict(self.closes), "crashes": self.closes.get(1011, 0),
                "unexpected_closes": self.unexpected_closes[:5],
                "unanswered": self.unanswered, "unanswered_examples": self.unanswered_examples[:5],
                "rss_mib": {"min": min(self.rss_mib, default=None), "max": max(self.rss_mib, default=None),
                            "last": self.rss_mib[-1] if self.rss_mib else None}}


async def _setup(ws) -> dict[str, str]:
    async def call(method: str, params: dict) -> dict:
        await ws.send(json.dumps({"jsonrpc": "2.0", "id": "setup", "method": method, "params": params}))
        while True:
            msg = await ws.recv()
            if isinstance(msg, str):
                m = json.loads(msg)
                if m.get("id") == "setup":
                    if "error" in m:
                        raise RuntimeError(f"setup {method}: {m['error']}")
                    return m["result"]
    state: dict[str, str] = {}
    state["volume"] = (await call("volume.open", {"synthetic": {"kind": "sphere", "size": 16}}))["id"]
    state["scene"] = (await call("scene.create", {"volume": state["volume"]}))["id"]
    state["subscription"] = (await call("frames.subscribe", {"scene": state["scene"], "width": 8, "height": 8,
                                                             "format": "raw"}))["subscription"]
    state["upload"] = (await call("volume.upload", {"name": "partial", "dims": [64, 64, 8], "dtype": "u1"}))["upload"]
    return state


async def fuzz(url: str, messages: int, seed: int, token: str | None, rss=lambda: None,
               per_connection: int = 500) -> Report:
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed
    mut = Mutator(seed, load_vectors())
    rep = Report()
    headers = {"Authorization": f"Bearer {token}"} if token else None
    while rep.sent < messages:
        rep.connections += 1
        async with connect(url, additional_headers=headers, max_size=None, compression=None) as ws:
            state = await _setup(ws)
            closed = False
            for _ in range(min(per_connection, messages - rep.sent)):
                msg, wants = mut.message(state)
                rep.sent += 1
                try:
                    await ws.send(msg, text=True) if isinstance(msg, _BadText) else await ws.send(msg)
                    if wants:
                        replies = [await _reply(ws)]
                    else:
                        # Binary frames and notifications may get an error (id null) or nothing: a
                        # sentinel request tells when whatever they caused has arrived.
                        sentinel = f"sentinel-{rep.sent}"
                        await ws.send(json.dumps({"jsonrpc": "2.0", "id": sentinel, "method": "server.hello"}))
                        replies = []
                        while True:
                            r = await _reply(ws)
                            if r is None or r.get("id") == sentinel:
                                break
                            replies.append(r)
                        if r is None:
                            replies.append(None)
                    for reply in replies:
                        if reply is None:
                            rep.unanswered += 1
                            rep.unanswered_examples.append((msg if isinstance(msg, str) else repr(msg))[:300])
                            continue
                        err = reply.get("error")
                        code = err.get("code") if isinstance(err, dict) else "result"
                        rep.codes[code] += 1
                        if code == -32603:
                            rep.internal.append({"message": (msg if isinstance(msg, str) else repr(msg))[:300],
                                                 "error": err})
                except ConnectionClosed as e:
                    code = e.rcvd.code if e.rcvd is not None else 1006
                    rep.closes[code] += 1
                    if code not in (1007, 1009):   # invalid UTF-8, a message above max_message_bytes: the rules
                        rep.unexpected_closes.append({"code": code, "message": repr(msg)[:300]})
                    closed = True
                    break
                if rep.sent % 1000 == 0:
                    v = rss()
                    if v is not None:
                        rep.rss_mib.append(v)
            if not closed:
                await ws.close()
    v = rss()
    if v is not None:
        rep.rss_mib.append(v)
    return rep


async def _reply(ws, timeout: float = 30.0) -> dict | None:
    """The next text reply that answers a request (frames and notifications are skipped)."""
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        try:
            msg = await asyncio.wait_for(ws.recv(), left)
        except asyncio.TimeoutError:
            return None
        if isinstance(msg, str):
            m = json.loads(msg)
            if isinstance(m, dict) and ("result" in m or "error" in m):
                return m


def tree_rss_mib(pid: int) -> float:
    """RSS of a process and its descendants (MiB)."""
    total = 0
    for p in [pid, *descendants(pid)]:
        try:
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1])
        except OSError:
            pass
    return round(total / 1024, 1)


def descendants(pid: int) -> list[int]:
    children: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                ppid = int(Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def start_server(engine: str | None, extra: list[str] = (), env: dict | None = None,
                 state_dir: str | None = None) -> tuple[subprocess.Popen, str, str]:
    """``volserve serve`` on a free port with a token; (process, ws url, log path)."""
    port = _free_port()
    state = state_dir or tempfile.mkdtemp(prefix="volserve-bench-")
    tok = Path(state) / "token"
    tok.write_text(TOKEN)
    tok.chmod(0o600)
    log = Path(state) / "server.log"
    cmd = [sys.executable, "-m", "volserve", "serve", "--host", "127.0.0.1", "--port", str(port),
           "--state-dir", state, "--token-file", str(tok), *extra]
    if engine:
        cmd += ["--engine", engine]
    full_env = dict(os.environ)
    full_env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "server"), str(ROOT / "client"), str(ROOT / "tests"),
                                              full_env.get("PYTHONPATH", "")])
    full_env.update(env or {})
    proc = subprocess.Popen(cmd, stdout=open(log, "wb"), stderr=subprocess.STDOUT, env=full_env,
                            start_new_session=True)
    for _ in range(600):
        if proc.poll() is not None:
            raise RuntimeError(f"server exited {proc.returncode}: {log.read_text()[-2000:]}")
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=1) as r:
                if json.loads(r.read()).get("ok"):
                    return proc, f"ws://127.0.0.1:{port}/ws", str(log)
        except OSError:
            pass
        time.sleep(0.2)
    proc.kill()
    raise RuntimeError("server did not start")


def stop_server(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(20)
    except subprocess.TimeoutExpired:
        proc.kill()


def main(args) -> int:
    engine = getattr(args, "engine", None) or "fake_engine:FakeEngine"
    if engine == "gl":
        engine = None
    seed = int(getattr(args, "seed", 0) or 0)
    n = int(getattr(args, "messages", 1000) or 1000)
    proc = None
    url, token = args.url, os.environ.get("VOLSERVE_TOKEN")
    if url is None:
        proc, url, _ = start_server(engine)
        token = TOKEN
    t0 = time.monotonic()
    try:
        rss = (lambda: tree_rss_mib(proc.pid)) if proc is not None else (lambda: None)
        rep = asyncio.run(fuzz(url, n, seed, token, rss=rss))
        alive = proc is None or proc.poll() is None
    finally:
        if proc is not None:
            stop_server(proc)
    row = rep.to_json(time.monotonic() - t0, seed, "gl" if engine is None else engine)
    row["server_alive"] = alive
    print(json.dumps(row) if args.json else
          f"fuzz seed {seed}: {rep.sent} messages on {rep.connections} connections in {row['seconds']} s; "
          f"internal errors {row['internal_errors']}, crashes {row['crashes']}, closes {row['closes_by_code']}, "
          f"unanswered {rep.unanswered}, server alive {alive}; replies {row['replies_by_code']}; "
          f"RSS {row['rss_mib']} MiB", flush=True)
    ok = (row["internal_errors"] == 0 and row["crashes"] == 0 and alive and rep.unanswered == 0
          and not rep.unexpected_closes)
    return 0 if ok else 1
