"""Issue 12 holes 7 and 8 (disk, stuck file I/O), through the real server subprocess where it matters.

* uploads left by a kill -9 (and any stale upload) are removed when the server starts;
* SIGTERM mid-upload stops the server cleanly and leaves no upload behind;
* a chunk that meets a full disk answers -32009 naming the upload and the offset (on main:
  -32603 with nothing to act on); the connection goes on;
* the uploads of all connections are bounded (max_upload_bytes_total), and so is what they may
  leave free on the disk (upload_free_reserve_bytes): -32009 before a byte is written;
* static files and the data-dir listing no longer share asyncio's default executor: with the
  file threads stuck, the page still loads and volume.list answers -32002 in load_timeout_s.

The full disk is ``/dev/full`` standing in for the upload's file (its writes fail with ENOSPC),
so no test needs a small file system; ``volserve bench faults`` fills a real one.
"""

from __future__ import annotations

import asyncio
import http.client
import os
import signal
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from gateway_helpers import FAKE_ENGINE, ServerThread, make_data_dir
from test_hardening import Server

from volserve.net.gateway import ServerConfig
from volserve.net.limits import Limits
from volserve_client import AsyncClient
from volserve_client.client import ConnectError
from volserve_proto.errors import LimitExceeded, StorageFull
from volserve_proto.framing import pack_binary

TOKEN = "faults-token-0123456789"


def _server(tmp, *args, state=None):
    token = tmp / "token"
    token.write_text(TOKEN)
    token.chmod(0o600)
    data = tmp / "data"
    data.mkdir(exist_ok=True)
    srv = Server(tmp, "--data-dir", str(data), "--token-file", str(token), *args)
    return srv


def connect(srv, **kw):
    return AsyncClient.connect(f"ws://127.0.0.1:{srv.port}/ws", token=TOKEN, timeout=60, **kw)


async def _begin_upload(c: AsyncClient, nbytes: int = 4 << 20) -> dict:
    side = round((nbytes) ** (1 / 3))
    return await c.call("volume.upload", {"name": "half.raw", "dims": [side, side, side], "dtype": "u1"})


async def _quietly(coro) -> None:
    try:
        await coro
    except Exception:  # noqa: BLE001 - the server is gone: closing may fail
        pass


def _uploads(srv) -> list[str]:
    d = srv.tmp / "state" / "uploads"
    return sorted(os.listdir(d)) if d.exists() else []


def test_stale_uploads_are_removed_at_start(tmp_path):
    uploads = tmp_path / "state" / "uploads"
    (uploads / "u-0123456789ab").mkdir(parents=True)
    (uploads / "u-0123456789ab" / "IM-0001.dcm").write_bytes(b"\0" * 4096)
    (uploads / "u-ba9876543210.raw").write_bytes(b"\1" * 8192)
    srv = _server(tmp_path)
    try:
        assert _uploads(srv) == []
        assert "stale upload(s)" in srv.log.read_text()
    finally:
        srv.stop()


def test_kill9_mid_upload_then_restart_leaves_no_upload(tmp_path):
    srv = _server(tmp_path)
    loop = asyncio.new_event_loop()
    try:
        async def go():
            c = await connect(srv)
            up = await _begin_upload(c)
            await c._ws.send(pack_binary({"type": "upload", "upload": up["upload"], "offset": 0},
                                         b"\7" * up["chunk_bytes"]))
            await c.call("server.hello", {})                # the chunk is on disk
            return c, up["upload"]
        c, uid = loop.run_until_complete(go())
        assert any(n.startswith(uid) for n in _uploads(srv))
        srv.proc.send_signal(signal.SIGKILL)               # no cleanup runs
        srv.proc.wait(10)
        assert any(n.startswith(uid) for n in _uploads(srv))
        loop.run_until_complete(_quietly(c.close()))
    finally:
        loop.close()
        srv.stop()
    again = _server(tmp_path)                              # the same state dir
    try:
        assert _uploads(again) == []
    finally:
        again.stop()


def test_sigterm_mid_upload_stops_cleanly_and_removes_it(tmp_path):
    srv = _server(tmp_path)
    try:
        async def go():
            c = await connect(srv)
            up = await _begin_upload(c)
            await c._ws.send(pack_binary({"type": "upload", "upload": up["upload"], "offset": 0},
                                         b"\7" * up["chunk_bytes"]))
            await c.call("server.hello", {})
            return c
        loop = asyncio.new_event_loop()
        c = loop.run_until_complete(go())
        assert _uploads(srv)
        t0 = time.monotonic()
        srv.proc.send_signal(signal.SIGTERM)
        code = srv.proc.wait(20)
        took = time.monotonic() - t0
        loop.run_until_complete(_quietly(c.close()))
        loop.close()
    finally:
        srv.stop()
    assert code == 0 and took < 15, (code, took)
    assert _uploads(srv) == []


def test_a_chunk_on_a_full_disk_names_the_upload_and_offset(tmp_path):
    srv = _server(tmp_path)
    try:
        async def go():
            async with connect(srv) as c:
                up = await _begin_upload(c)
                uid, chunk = up["upload"], up["chunk_bytes"]
                path = srv.tmp / "state" / "uploads" / f"{uid}.raw"
                path.unlink()
                path.symlink_to("/dev/full")                 # the disk fills under the upload
                reply = await c.send_raw(pack_binary({"type": "upload", "upload": uid, "offset": chunk},
                                                     b"\7" * chunk))
                hello = await c.call("server.hello", {})     # the connection goes on
                return uid, chunk, reply, hello
        uid, chunk, reply, hello = asyncio.run(go())
    finally:
        srv.stop()
    err = reply["error"]
    assert reply["id"] is None and err["code"] == -32009, reply
    assert err["data"]["upload"] == uid and err["data"]["offset"] == chunk and err["data"]["errno"] == "ENOSPC"
    assert uid in err["message"] and hello["protocol"]


def test_uploads_of_all_connections_are_bounded(tmp_path):
    srv = _server(tmp_path, "--limit", f"max_upload_bytes_total={6 << 20}")
    try:
        async def go():
            async with connect(srv) as a, connect(srv) as b:
                await _begin_upload(a, 4 << 20)               # 4 MiB of the 6 MiB
                try:
                    await _begin_upload(b, 4 << 20)
                except StorageFull as e:
                    refused = e
                else:
                    refused = None
                ok = await _begin_upload(b, 1 << 20)          # what fits still goes
                return refused, ok
        refused, ok = asyncio.run(go())
    finally:
        srv.stop()
    assert isinstance(refused, StorageFull) and refused.code == -32009
    assert refused.data["reason"] == "quota" and refused.data["limit"] == "max_upload_bytes_total"
    assert refused.path == "/params/dims" and ok["upload"]


def test_an_upload_that_would_fill_the_disk_is_refused_before_a_byte(tmp_path):
    free = os.statvfs(tmp_path).f_bavail * os.statvfs(tmp_path).f_frsize
    srv = _server(tmp_path, "--limit", f"upload_free_reserve_bytes={free}")
    try:
        async def go():
            async with connect(srv) as c:
                with pytest.raises(StorageFull) as e:
                    await _begin_upload(c, 1 << 20)
                return e.value
        err = asyncio.run(go())
    finally:
        srv.stop()
    assert err.data["reason"] == "disk" and _uploads(srv) == []


def test_stuck_file_threads_hold_neither_the_page_nor_the_listing(tmp_path):
    """Hole 7's remainder: static files, volume.list and uploads shared asyncio's default executor."""
    cfg = ServerConfig(host="127.0.0.1", port=0, data_dir=make_data_dir(tmp_path), state_dir=tmp_path / "state",
                       limits=Limits(load_timeout_s=1), engine_factory=FAKE_ENGINE)
    srv = ServerThread(cfg).start()
    release = threading.Event()
    try:
        gw = srv.gateway
        for _ in range(8):                                   # every file thread stuck (a stalled mount)
            gw.services.files.submit(release.wait, 60)
        conn = http.client.HTTPConnection("127.0.0.1", gw.port, timeout=5)
        conn.request("GET", "/")
        status = conn.getresponse().status
        conn.close()

        async def go():
            async with AsyncClient.connect(srv.url, timeout=30) as c:
                t0 = time.monotonic()
                with pytest.raises(LimitExceeded) as e:
                    await c.list_volumes()
                return e.value, time.monotonic() - t0, await c.hello()
        err, took, hello = asyncio.run(go())
    finally:
        release.set()
        srv.stop()
    assert status == 200
    assert err.data["limit"] == "load_timeout_s" and took < 5, (err, took)
    assert hello.limits


# -- issue 12 hole 10: refused handshakes say when to retry; the Python client comes back -------------

def test_a_full_server_answers_503_with_retry_after(tmp_path):
    srv = _server(tmp_path, "--limit", "max_connections=1")
    try:
        async def go():
            async with connect(srv):
                with pytest.raises(ConnectError) as e:
                    await AsyncClient.connect(f"ws://127.0.0.1:{srv.port}/ws", token=TOKEN)
                return e.value
        err = asyncio.run(go())
    finally:
        srv.stop()
    assert err.status == 503 and err.retry_after == 5


def test_the_python_client_reconnects_and_restores_its_scenes(tmp_path, monkeypatch):
    import test_hardening
    srv = _server(tmp_path)
    port = srv.port
    colour = [0.9, 0.1, 0.4, 1.0]

    async def go():
        nonlocal srv
        c = await AsyncClient.connect(f"ws://127.0.0.1:{port}/ws", token=TOKEN, timeout=60, reconnect=True)
        vol = await c.open_volume(synthetic={"kind": "sphere", "size": 8})
        scene = await c.create_scene(vol, render={"background": colour})
        await c.update_scene(scene, camera={"fov": 25.0})
        sub = await c.subscribe(scene, 8, 8, format="raw")
        before = (await sub.next(30)).array()[0, 0]
        srv.proc.send_signal(signal.SIGKILL)                  # the server dies...
        srv.proc.wait(10)
        monkeypatch.setattr(test_hardening, "_free_port", lambda: port)
        srv = await asyncio.to_thread(_server, tmp_path)      # ...and comes back on the same port
        v = await c.update_scene(scene, camera={"position": [0.0, 0.5, 3.0]})   # the caller's ids still work
        got = await c.get_scene(scene)
        while True:
            f = await sub.next(60)
            if (f.version or 0) >= v.version:
                break
        after = f.array()[0, 0]
        info = await c.volume_info(vol)
        await c.close()
        return c.reconnects, before, after, got, info
    try:
        n, before, after, got, info = asyncio.run(go())
    finally:
        srv.stop()
    assert n == 1
    assert np.allclose(before, after) and np.allclose(after, colour, atol=1e-6)   # the restored scene's colour
    assert got.scene["camera"]["fov"] == 25.0 and got.scene["render"]["background"] == colour
    assert tuple(info.dims) == (8, 8, 8)


# -- the seeded fuzzer, on a small budget (volserve bench fuzz --messages 100000 for the long run) ---------

@pytest.mark.parametrize("seed", [7, 8])
def test_seeded_fuzz_finds_no_internal_error_crash_or_silence(seed):
    from volserve.bench.fuzz import TOKEN as FUZZ_TOKEN, Mutator, fuzz, load_vectors, start_server, stop_server, \
        tree_rss_mib
    # the same seed gives the same messages
    a, b = Mutator(seed, load_vectors()), Mutator(seed, load_vectors())
    state = {"volume": "v-1", "scene": "s-1", "subscription": "f-1", "upload": "u-1"}
    assert [a.message(state) for _ in range(50)] == [b.message(state) for _ in range(50)]
    proc, url, log = start_server("fake_engine:FakeEngine")
    try:
        rep = asyncio.run(fuzz(url, 600, seed, FUZZ_TOKEN, rss=lambda: tree_rss_mib(proc.pid), per_connection=200))
        alive = proc.poll() is None
    finally:
        stop_server(proc)
    out = rep.to_json(0, seed, "fake")
    assert alive and out["internal_errors"] == 0 and out["crashes"] == 0, out
    assert out["unanswered"] == 0 and not out["unexpected_closes"], out
    assert sum(rep.codes.values()) >= 500 and {-32600, -32602, -32700} <= set(rep.codes), rep.codes
    assert "Traceback" not in open(log).read()


def test_what_the_long_fuzz_run_found_is_answered():
    """bench fuzz --messages 100000 --seed 12 found tf.sample with a domain near the float limit
    answering -32603 (np.round overflowed to inf); the samples now come back finite."""
    cfg = ServerConfig(host="127.0.0.1", port=0, data_dir=Path(tempfile.mkdtemp()), state_dir=Path(tempfile.mkdtemp()),
                       engine_factory=FAKE_ENGINE)
    srv = ServerThread(cfg).start()
    try:
        async def go():
            async with AsyncClient.connect(srv.url, timeout=30) as c:
                a = await c.call("tf.sample", {"tf": {"preset": "ramp-grayscale"}, "domain": [3.0, 1e308]})
                b = await c.call("tf.sample", {"tf": {"preset": "ramp-grayscale", "domain": [-1, 1e308]}})
                return a, b
        a, b = asyncio.run(go())
    finally:
        srv.stop()
    assert a["values"][-1] == 1e308 and all(np.isfinite(a["values"])) and all(np.isfinite(b["values"]))
