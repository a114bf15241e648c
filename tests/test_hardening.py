"""Issue 12, holes 1-3 and 9, each driven through the real server subprocess (``volserve serve``).

The server runs the fake engine (``--engine fake_engine:FakeEngine``): frames cost no GL
time, so a non-reading client can pile them up as fast as the real thing would on a GPU.
Clients here are raw sockets speaking websockets' sans-I/O protocol, so they can do what
the client library never does: stop reading, send any Origin and Host, nest 5,000 deep.
"""

from __future__ import annotations

import json
import os
import re
import socket
import ssl
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from websockets.client import ClientProtocol
from websockets.frames import Frame, Opcode
from websockets.http11 import Response
from websockets.uri import parse_uri

from conftest import ROOT
from gateway_helpers import make_data_dir

TOKEN = "hardening-token-0123456789"
OUTBOX = 8 << 20          # --limit max_outbox_bytes
STALL_S = 3               # --limit send_stall_timeout_s
PENDING = 4               # --limit max_pending_requests
FRAME = 512 * 512 * 16    # one 512^2 raw float32 RGBA frame
EXTRA_ORIGIN = "https://viz.example.org"


# -- the server --------------------------------------------------------------------------------

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """``python -m volserve serve`` with the fake engine; log in ``self.log``."""

    def __init__(self, tmp: Path, *args: str, env: dict | None = None,
                 ssl_client: ssl.SSLContext | None = None) -> None:
        self.port = _free_port()
        self.tmp = tmp
        self.log = tmp / "server.log"
        self.scheme = "https" if ssl_client else "http"
        self.ssl_client = ssl_client
        pythonpath = os.pathsep.join(str(ROOT / p) for p in ("server", "client", "tests"))
        cmd = [sys.executable, "-m", "volserve", "serve", "--host", "127.0.0.1", "--port", str(self.port),
               "--state-dir", str(tmp / "state"), "--engine", "fake_engine:FakeEngine", *args]
        full_env = {k: v for k, v in os.environ.items() if not k.startswith("VOLSERVE_TOKEN")}
        full_env.update({"PYTHONPATH": pythonpath, **(env or {})})
        self._log_fh = open(self.log, "wb")
        self.proc = subprocess.Popen(cmd, env=full_env, stdout=self._log_fh, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                pytest.fail(f"server exited {self.proc.returncode}:\n{self.log.read_text()[-3000:]}")
            try:
                if self.health().get("ok"):
                    return
            except OSError:
                pass
            time.sleep(0.2)
        self.stop()
        pytest.fail(f"server not healthy in 60 s:\n{self.log.read_text()[-3000:]}")

    def health(self, token: str | None = None) -> dict:
        url = f"{self.scheme}://127.0.0.1:{self.port}/healthz" + (f"?token={token}" if token else "")
        try:
            with urllib.request.urlopen(url, timeout=5, context=self.ssl_client) as r:
                return json.loads(r.read())
        except urllib.error.HTTPError as e:
            return json.loads(e.read() or b"{}")

    def rss_mib(self) -> float:
        for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
        raise AssertionError("no VmRSS")

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self._log_fh.close()


def attack_data_dir(tmp: Path) -> Path:
    """The protocol fixture's data dir plus side-file and listing attacks."""
    data = make_data_dir(tmp)
    outside = tmp / "outside"
    (outside / "secret.raw").write_bytes(bytes(range(8)))
    nhdr = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: {}\n"
    (data / "passwd.nhdr").write_text(nhdr.format("../../../../../../../../etc/passwd"))
    (data / "abs.nhdr").write_text(nhdr.format(outside / "secret.raw"))
    (data / "link.raw").symlink_to(outside / "secret.raw")
    (data / "link.nhdr").write_text(nhdr.format("link.raw"))
    (data / "evil.dat").write_text(f"ObjectFileName: ../outside/secret.raw\nResolution: 2 2 2\nFormat: UCHAR\n")
    (data / "loop").symlink_to(".", target_is_directory=True)
    (data / "spin").symlink_to("spin")
    return data


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("hardening")
    data = attack_data_dir(tmp)
    token_file = tmp / "token"
    token_file.write_text(TOKEN + "\n")
    token_file.chmod(0o600)
    srv = Server(tmp, "--data-dir", str(data), "--token-file", str(token_file), "--allow-origin", EXTRA_ORIGIN,
                 "--limit", f"max_outbox_bytes={OUTBOX}", "--limit", f"send_stall_timeout_s={STALL_S}",
                 "--limit", f"max_pending_requests={PENDING}")
    yield srv
    srv.stop()


# -- a raw websocket client -----------------------------------------------------------------------

class RawClient:
    """A blocking websocket client over a plain socket that reads only when asked to."""

    def __init__(self, port: int, *, headers: dict[str, str] | None = None, token: str | None = TOKEN,
                 rcvbuf: int | None = None, tls: ssl.SSLContext | None = None) -> None:
        self.sock = socket.socket()
        if rcvbuf:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.settimeout(10)
        self.sock.connect(("127.0.0.1", port))
        if tls is not None:
            self.sock = tls.wrap_socket(self.sock, server_hostname="localhost")
        query = f"?token={token}" if token else ""
        self.proto = ClientProtocol(parse_uri(f"{'wss' if tls else 'ws'}://127.0.0.1:{port}/ws{query}"), max_size=None)
        request = self.proto.connect()
        for k, v in (headers or {}).items():
            if k in request.headers:
                del request.headers[k]
            request.headers[k] = v
        self.proto.send_request(request)
        self._flush()
        self.response: Response | None = None
        self._events: list = []
        while self.response is None:
            self._pump()
        self.status = self.response.status_code
        self._next_id = 0

    def _flush(self) -> None:
        for data in self.proto.data_to_send():
            if data:
                self.sock.sendall(data)

    def _pump(self) -> None:
        data = self.sock.recv(1 << 20)
        if not data:
            self.proto.receive_eof()
        else:
            self.proto.receive_data(data)
        for ev in self.proto.events_received():
            if isinstance(ev, Response):
                self.response = ev
            else:
                self._events.append(ev)
        self._flush()
        if not data and self.response is None:
            raise ConnectionError("closed during handshake")
        if not data:
            raise ConnectionError("closed")

    def send(self, message: str | bytes) -> None:
        if isinstance(message, str):
            self.proto.send_text(message.encode())
        else:
            self.proto.send_binary(message)
        self._flush()

    def call(self, method: str, params: dict | None = None) -> dict:
        self._next_id += 1
        rid = self._next_id
        self.send(json.dumps({"jsonrpc": "2.0", "id": rid, "method": method, "params": params or {}}))
        return self.reply(rid)

    def reply(self, rid=None, timeout: float = 10.0) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            while self._events:
                ev = self._events.pop(0)
                if isinstance(ev, Frame) and ev.opcode is Opcode.TEXT:
                    msg = json.loads(ev.data)
                    if "id" in msg and (rid is None or msg["id"] == rid):
                        return msg
                elif isinstance(ev, Frame) and ev.opcode is Opcode.CLOSE:
                    raise ConnectionError("server closed the connection")
            self._pump()
        raise TimeoutError(f"no reply to {rid}")

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass


def error_code(reply: dict) -> int | None:
    return reply.get("error", {}).get("code")


# -- hole 1: the outbox ----------------------------------------------------------------------------

def test_non_reading_client_is_bounded_then_dropped_and_freed(server):
    """Renders queued by a client that never reads: memory stays bounded, the stall drops it, bytes return."""
    warm = RawClient(server.port)
    assert warm.call("server.hello")["result"]["capabilities"]["limits"]["max_outbox_bytes"] == OUTBOX
    vol = warm.call("volume.open", {"synthetic": {"kind": "sphere", "size": 16}})["result"]["id"]
    scene = warm.call("scene.create", {"volume": vol})["result"]["id"]
    for _ in range(3):  # warm the allocator with a few frames the same size, read in full
        assert "result" in warm.call("scene.render", {"scene": scene, "width": 512, "height": 512, "format": "raw"})
    warm.close()
    time.sleep(1.0)
    baseline = server.rss_mib()

    slow = RawClient(server.port, rcvbuf=64 << 10)
    vol = slow.call("volume.open", {"synthetic": {"kind": "sphere", "size": 16}})["result"]["id"]
    scene = slow.call("scene.create", {"volume": vol})["result"]["id"]
    slow.sock.settimeout(0.5)
    sent = 0
    t0 = time.monotonic()
    peak = baseline
    # 150 frames of 4 MiB would be 600 MiB if the server queued them all.
    while time.monotonic() - t0 < 2 * STALL_S + 4:
        if sent < 150:
            try:
                for _ in range(10):
                    slow.send(json.dumps({"jsonrpc": "2.0", "id": 1000 + sent, "method": "scene.render",
                                          "params": {"scene": scene, "width": 512, "height": 512, "format": "raw"}}))
                    sent += 1
            except (socket.timeout, OSError):
                pass  # our own send buffer is full: the server stopped reading us (back-pressure)
        peak = max(peak, server.rss_mib())
        if server.health(TOKEN)["connections"] == 0:
            break
        time.sleep(0.2)
    dropped_after = time.monotonic() - t0
    details = server.health(TOKEN)
    slow.close()
    bound_mib = (OUTBOX + PENDING * FRAME) / (1 << 20) + 40   # the documented bound, plus slack
    assert peak - baseline < bound_mib, (peak, baseline, sent)
    assert details["connections"] == 0, f"not dropped after {dropped_after:.1f} s"
    assert dropped_after < STALL_S + 8
    assert details["outbox_bytes"] == 0
    assert "dropped: nothing sent for" in server.log.read_text()
    time.sleep(1.0)
    assert server.rss_mib() - baseline < 40, (server.rss_mib(), baseline)


def test_slow_but_reading_client_is_not_dropped(server):
    """Back-pressure is not a punishment: a client that reads, late, gets every reply."""
    c = RawClient(server.port)
    vol = c.call("volume.open", {"synthetic": {"kind": "sphere", "size": 16}})["result"]["id"]
    scene = c.call("scene.create", {"volume": vol})["result"]["id"]
    for i in range(PENDING):
        c.send(json.dumps({"jsonrpc": "2.0", "id": 50 + i, "method": "scene.render",
                           "params": {"scene": scene, "width": 512, "height": 512, "format": "raw"}}))
    time.sleep(STALL_S / 2)
    got = {c.reply(50 + i)["id"] for i in range(PENDING)}
    assert got == {50 + i for i in range(PENDING)}
    assert "result" in c.call("server.hello")
    c.close()


# -- hole 2: Origin ----------------------------------------------------------------------------------

@pytest.mark.parametrize("origin,host,status", [
    (None, None, 101),                                   # scripts send no Origin
    ("http://127.0.0.1:{port}", None, 101),              # the page this server served
    ("http://localhost:{port}", "localhost:{port}", 101),
    ("http://[::1]:5173", None, 101),                    # a loopback dev server
    (EXTRA_ORIGIN, None, 101),                           # --allow-origin
    ("https://evil.example", None, 403),
    ("null", None, 403),                                 # sandboxed iframe / file://
    ("http://127.0.0.1.evil.example:{port}", None, 403),
    ("http://evil.example:{port}", "evil.example:{port}", 403),  # DNS rebinding: Host matches Origin
    ("https://viz.example.org:8443", None, 403),         # the allowed origin is exact, port included
])
def test_origin_allow_list(server, origin, host, status):
    headers = {}
    if origin is not None:
        headers["Origin"] = origin.format(port=server.port)
    if host is not None:
        headers["Host"] = host.format(port=server.port)
    c = RawClient(server.port, headers=headers)
    assert c.status == status, c.response.body
    if status == 101:
        assert "result" in c.call("server.hello")
    c.close()


# -- hole 3: side files and listing ----------------------------------------------------------------

@pytest.mark.parametrize("name", ["passwd.nhdr", "abs.nhdr", "link.nhdr", "evil.dat"])
def test_detached_headers_do_not_read_outside(server, name):
    c = RawClient(server.port)
    reply = c.call("volume.open", {"path": name})
    c.close()
    assert error_code(reply) == -32005, reply
    assert "outside the folder" in reply["error"]["message"]
    assert "root:" not in json.dumps(reply)


def test_list_stays_in_the_data_dir(server):
    c = RawClient(server.port)
    listing = c.call("volume.list")["result"]["datasets"]
    c.close()
    paths = [d["path"] for d in listing]
    assert not [p for p in paths if p.startswith(("escape", "loop", "spin"))], paths
    assert len(paths) == len(set(paths)) and "tiny.npy" in paths
    data = server.tmp / "data"
    # Headers naming files outside are sized as the header alone (no stat of the outside file).
    for d in listing:
        if d["path"] in ("passwd.nhdr", "abs.nhdr", "link.nhdr"):
            assert d["bytes"] == (data / d["path"]).stat().st_size, d


# -- hole 9 --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("where", ["id", "params", "binary"])
def test_deep_nesting_is_an_error_not_a_closed_connection(server, where):
    """On main one window of depths (~970 here: where validation's repr overflows the stack) closed
    the connection with 1011; the window moves with the stack depth, so sweep across it."""
    c = RawClient(server.port)
    # Never -32700: past the parser's ~1000 levels the text is still JSON, just too deep (-32600, id unknown)
    codes = {"id": (-32600,), "params": (-32602, -32600), "binary": (-32602,)}[where]
    for depth in [33, 100, 500, *range(900, 1001, 2), 5000]:
        inner = "[" * depth + "]" * depth
        if where == "binary":
            header = f'{{"upload":"u-1","offset":0,"x":{inner}}}'.encode()
            c.send(len(header).to_bytes(4, "big") + header + b"\x00" * 8)
        else:
            params = inner if where == "params" else "{}"
            rid = inner if where == "id" else "7"
            c.send(f'{{"jsonrpc":"2.0","method":"server.hello","id":{rid},"params":{params}}}')
        reply = c.reply(None)
        assert error_code(reply) in codes, (depth, reply)
        if depth < 900:
            assert reply["error"]["code"] == codes[0] and reply["error"]["data"]["reason"] == "depth", reply
    assert "result" in c.call("server.hello")  # the connection is still usable
    c.close()


@pytest.mark.parametrize("path,codes", [
    ("x" * 256, (-32602,)), ("a/" * 2047, (-32602,)), ("spin", (-32004,)), ("spin/x.nrrd", (-32004,)),
    ("\ud800.nrrd", (-32602,)), ("ok\x00.nrrd", (-32602,)), ("loop/loop/loop/tiny.npy", None),
])
def test_bad_paths_are_client_errors(server, path, codes):
    c = RawClient(server.port)
    reply = c.call("volume.open", {"path": path})
    c.close()
    if codes is None:
        assert "result" in reply, reply   # a link that loops back inside is still inside
    else:
        assert error_code(reply) in codes, reply


def _http(server, path: str, headers: dict | None = None) -> tuple[int, bytes]:
    import http.client
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)
    conn.putrequest("GET", path, skip_accept_encoding=True)
    for k, v in (headers or {}).items():
        conn.putheader(k, v)
    conn.endheaders()
    resp = conn.getresponse()
    body = resp.read()
    conn.close()
    return resp.status, body


def test_long_static_paths_without_traceback(server):
    before = server.log.read_text()
    assert _http(server, "/" + "a" * 5000)[0] == 414
    assert _http(server, "/" + "b" * 300 + ".js")[0] == 404         # one component over NAME_MAX
    assert _http(server, "/" + "c/" * 900)[0] == 404
    assert _http(server, "/%ff%fe.js")[0] == 404                     # not UTF-8
    new = server.log.read_text()[len(before):]
    assert "Traceback" not in new and " 500 " not in new


def test_hello_client_cannot_forge_log_lines(server):
    c = RawClient(server.port)
    forged = "2026-01-01 00:00:00,000 ERROR volserve.net.gateway: FORGED admin logged in"
    assert "result" in c.call("server.hello", {"client": f"evil\n{forged}\r\n{forged}\u2028x"})
    c.close()
    time.sleep(0.3)
    lines = server.log.read_text().splitlines()
    assert not [ln for ln in lines if ln.startswith("2026-01-01") or "FORGED" in ln.split(":", 1)[0]]
    assert any("evil\\n2026-01-01" in ln for ln in lines)


def test_healthz_details_need_the_token(server):
    public = server.health()
    assert set(public) == {"ok", "worker_alive"} and public["ok"] is True
    assert server.health("wrong") == public
    details = server.health(TOKEN)
    assert details["worker"]["pid"] and "gl" in details["worker"] and "outbox_bytes" in details


def test_token_file_keeps_the_token_out_of_the_process_list(server):
    cmdline = Path(f"/proc/{server.proc.pid}/cmdline").read_bytes().decode()
    assert TOKEN not in cmdline and "--token-file" in cmdline
    assert RawClient(server.port, token=None).status == 401
    assert RawClient(server.port, token="wrong").status == 401


def test_env_token_and_tls(tmp_path):
    """VOLSERVE_TOKEN and --certfile/--keyfile: https page, wss websocket, nothing on argv."""
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj", "/CN=localhost",
                    "-addext", "subjectAltName=DNS:localhost,IP:127.0.0.1", "-keyout", str(key), "-out", str(cert)],
                   check=True, capture_output=True)
    (tmp_path / "data").mkdir()
    srv_tmp = tmp_path / "srv"
    srv_tmp.mkdir()
    ctx = ssl.create_default_context(cafile=str(cert))
    srv = None
    try:
        srv = Server(srv_tmp, "--data-dir", str(tmp_path / "data"), "--certfile", str(cert), "--keyfile", str(key),
                     env={"VOLSERVE_TOKEN": "env-token-xyz"}, ssl_client=ctx)
        assert "env-token-xyz" not in Path(f"/proc/{srv.proc.pid}/cmdline").read_bytes().decode()
        assert srv.health("env-token-xyz")["worker"]["pid"]
        with urllib.request.urlopen(f"https://127.0.0.1:{srv.port}/", context=ctx, timeout=5) as r:
            assert r.status == 200 and b"<" in r.read(100)
        c = RawClient(srv.port, token="env-token-xyz", tls=ctx)
        assert c.status == 101 and "result" in c.call("server.hello")
        c.close()
        assert RawClient(srv.port, token=None, tls=ctx).status == 401
        with pytest.raises(Exception):   # plain ws:// to a TLS port does not get through
            RawClient(srv.port, token="env-token-xyz")
        assert "https://127.0.0.1" in srv.log.read_text()
    finally:
        if srv is not None:
            srv.stop()
