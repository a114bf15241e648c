"""The gateway over a real socket, with the fake engine in a real worker process.

One server (token-protected, small connection limit) serves the module; tests talk to it
with the client library, plain HTTP and raw websockets.
"""

from __future__ import annotations

import asyncio
import http.client
import json
import os
import signal
import threading
import time

import pytest

from gateway_helpers import TOKEN, start_server
from test_protocol import INVALID, VALID, check_error

from volserve.jobs.config import JobsConfig
from volserve.net.errors import InternalError, LimitExceeded, RenderFailed, UnknownId
from volserve.net.limits import Limits
from volserve_client import AsyncClient, ConnectError

FRAMES_IN_FLIGHT = 2
MAX_CONNECTIONS = 8


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    srv = start_server(tmp_path_factory.mktemp("gateway"), token=TOKEN,
                       limits=Limits(frames_in_flight=FRAMES_IN_FLIGHT, max_connections=MAX_CONNECTIONS),
                       still_delay=0.3, jobs=JobsConfig(workers=0))  # jobs stay queued: $job is made here
    yield srv
    srv.stop()


def connect(server, **kw):
    return AsyncClient.connect(server.url, token=TOKEN, **kw)


def http_get(server, path: str) -> tuple[int, dict, bytes]:
    conn = http.client.HTTPConnection(*server.http, timeout=10)
    conn.putrequest("GET", path, skip_accept_encoding=True)  # path sent exactly as given (no normalising)
    conn.endheaders()
    resp = conn.getresponse()
    body = resp.read()
    conn.close()
    return resp.status, {k.lower(): v for k, v in resp.getheaders()}, body


@pytest.fixture
def job_id(server) -> str:
    """The vectors' ``$job``: a finished job with results and thumbnails in this server's store.

    One per test, since the ``jobs.delete`` vector removes its job."""
    from jobs_fakes import finished_job
    assert server.gateway is not None and server.gateway.services.jobs is not None
    return finished_job(server.gateway.services.jobs)


async def _state(c: AsyncClient, job: str) -> dict[str, str]:
    """The placeholder objects of proto/vectors/README.md."""
    vol = await c.open_volume(synthetic={"kind": "sphere", "size": 16})
    scene = await c.create_scene(vol)
    sub = await c.subscribe(scene, 8, 8, "raw", auto_ack=False)
    up = await c.call("volume.upload", {"name": "partial", "dims": [512, 512, 8], "dtype": "u1"})
    return {"volume": vol.id, "scene": scene.id, "subscription": sub.id, "upload": up["upload"], "job": job}


# -- the vectors over the socket -----------------------------------------------------------

def _substitute(message, state):
    from test_protocol import substitute
    return substitute(message, state)


@pytest.mark.parametrize("name,vector", INVALID, ids=[n for n, _ in INVALID])
def test_invalid_vectors_over_socket(server, job_id, name, vector):
    async def go():
        async with connect(server) as c:
            state = await _state(c, job_id)
            reply = await c.send_raw(_substitute(vector["message"], state))
            assert reply is not None, f"{name}: no reply"
            check_error(reply, vector["expect"], name)
            # The connection stays usable after every invalid message.
            assert (await c.hello()).protocol
    asyncio.run(go())


@pytest.mark.parametrize("name,vector", VALID, ids=[n for n, _ in VALID])
def test_valid_vectors_over_socket(server, job_id, name, vector):
    async def go():
        async with connect(server) as c:
            state = await _state(c, job_id)
            expect = vector["expect"]
            text = _substitute(vector["message"], state)
            reply = await c.send_raw(text, timeout=0.5 if expect.get("no_response") else 10)
            if expect.get("no_response"):
                assert reply is None, f"{name}: a notification was answered"
            else:
                assert reply is not None and "result" in reply, f"{name}: {reply}"
                assert set(expect["result_keys"]) <= set(reply["result"])
                frame = c._request_frames.pop(reply["id"], None)
                assert (frame is not None) == bool(expect.get("binary_frames")), name
                if frame is not None:
                    assert len(frame.data) == reply["result"]["bytes"]
            assert (await c.hello()).protocol
    asyncio.run(go())


# -- limits -------------------------------------------------------------------------------

def test_oversized_message_closes_with_1009_and_server_survives(server):
    from websockets.asyncio.client import connect as ws_connect
    from websockets.exceptions import ConnectionClosed

    async def go():
        limit = Limits().max_message_bytes
        # Not "async with": the server has already torn the connection down, and closing a
        # dead transport again trips over websockets' internals.
        ws = await ws_connect(server.url + f"?token={TOKEN}", max_size=None)
        await ws.send('{"jsonrpc":"2.0","id":1,"method":"server.hello","params":{"client":"'
                      + "x" * limit + '"}}')
        with pytest.raises(ConnectionClosed):
            await asyncio.wait_for(ws.recv(), 10)
        assert ws.close_code == 1009  # "message too big", as server.hello's limits.max_message_bytes documents
        async with connect(server) as c:
            assert (await c.hello()).limits["max_message_bytes"] == limit
    asyncio.run(go())


def test_per_connection_limits(server):
    async def go():
        async with connect(server) as c:
            lim = (await c.hello()).limits
            vol = await c.open_volume(synthetic={"kind": "ramp", "size": 8})
            scenes = [await c.create_scene(vol) for _ in range(lim["max_scenes_per_connection"])]
            with pytest.raises(LimitExceeded) as e:
                await c.create_scene(vol)
            assert e.value.data["limit"] == "max_scenes_per_connection"
            for _ in range(lim["max_subscriptions_per_connection"]):
                await c.subscribe(scenes[0], 8, 8, "raw")
            with pytest.raises(LimitExceeded) as e:
                await c.subscribe(scenes[0], 8, 8, "raw")
            assert e.value.data["limit"] == "max_subscriptions_per_connection"
            for _ in range(lim["max_volumes_per_connection"] - 1):
                await c.open_volume(synthetic={"kind": "ramp", "size": 8})
            with pytest.raises(LimitExceeded) as e:
                await c.open_volume(synthetic={"kind": "ramp", "size": 8})
            assert e.value.data["limit"] == "max_volumes_per_connection"
    asyncio.run(go())


def test_connection_limit_answers_503(server):
    async def go():
        clients = []
        try:
            while len(clients) < MAX_CONNECTIONS:
                clients.append(await connect(server))
            with pytest.raises(ConnectError) as e:
                await connect(server)
            assert e.value.status == 503
        finally:
            for c in clients:
                await c.close()
        await asyncio.sleep(0.2)  # the server notices the closes
        async with connect(server) as c:
            await c.hello()
    asyncio.run(go())


# -- HTTP: token, static files, health ------------------------------------------------------

def test_token_required_for_websocket(server):
    async def go():
        with pytest.raises(ConnectError) as e:
            await AsyncClient.connect(server.url)
        assert e.value.status == 401
        with pytest.raises(ConnectError) as e:
            await AsyncClient.connect(server.url, token="wrong")
        assert e.value.status == 401
        async with AsyncClient.connect(server.url + f"?token={TOKEN}") as c:   # query form
            await c.hello()
        async with AsyncClient.connect(server.url, token=TOKEN) as c:           # Authorization: Bearer
            await c.hello()
    asyncio.run(go())


@pytest.mark.parametrize("path,ctype", [
    ("/", "text/html"), ("/index.html", "text/html"), ("/js/app.js", "text/javascript"),
    ("/style.css", "text/css"), ("/logo.svg", "image/svg+xml"), ("/logo.png", "image/png"),
])
def test_static_files(server, path, ctype):
    status, headers, body = http_get(server, path)
    assert status == 200 and headers["content-type"].startswith(ctype) and body
    assert int(headers["content-length"]) == len(body)


@pytest.mark.parametrize("path", [
    "/../outside/secret.txt", "/js/../../outside/secret.txt", "/%2e%2e/outside/secret.txt",
    "/..%2foutside%2fsecret.txt", "/leak/secret.txt", "//etc/passwd", "/missing.js", "/js/",
])
def test_static_refuses_traversal_and_missing(server, path):
    status, _, body = http_get(server, path)
    assert status == 404 and b"not for clients" not in body


def test_healthz(server):
    status, headers, body = http_get(server, f"/healthz?token={TOKEN}")  # details need the token (issue 12)
    assert status == 200 and headers["content-type"] == "application/json"
    health = json.loads(body)
    assert health["ok"] is True and health["worker_alive"] is True
    assert health["worker"]["pid"] == server.gateway.worker.pid


# -- the worker ---------------------------------------------------------------------------

def test_killed_worker_is_restarted_and_next_render_works(server):
    worker = server.gateway.worker

    async def go():
        async with connect(server) as c:
            vol = await c.open_volume(synthetic={"kind": "sphere", "size": 16})
            scene = await c.create_scene(vol, render={"background": [0.1, 0.2, 0.3, 0.4]})
            before = worker.pid
            restarts = worker.restarts
            os.kill(before, signal.SIGKILL)                      # idle worker killed
            frame = await c.render(scene, 16, 16)
            assert frame.array()[0, 0].tolist() == pytest.approx([0.1, 0.2, 0.3, 0.4])
            assert worker.pid != before and worker.restarts > restarts
            # killed while a slow still renders: the in-flight request is retried once and succeeds
            slow = asyncio.ensure_future(c.render(scene, 1024, 1024))
            await asyncio.sleep(0.2)
            os.kill(worker.pid, signal.SIGKILL)
            frame = await slow
            assert (frame.width, frame.height) == (1024, 1024)
            # a scene that kills the engine every time: the retry fails too, the error says so
            await c.update_scene(scene, render={"seed": 999})
            with pytest.raises(RenderFailed, match="crashed"):
                await c.render(scene, 16, 16)
            await c.update_scene(scene, render={"seed": 0})
            assert (await c.render(scene, 8, 8)).width == 8
        status, _, body = http_get(server, f"/healthz?token={TOKEN}")
        assert status == 200 and json.loads(body)["worker"]["pid"] == worker.pid
    asyncio.run(go())


def test_engine_errors_map_to_wire_errors(server):
    async def go():
        async with connect(server) as c:
            vol = await c.open_volume(synthetic={"kind": "sphere", "size": 16})
            scene = await c.create_scene(vol, render={"seed": 666})
            with pytest.raises(RenderFailed) as e:               # ValueError in the engine
                await c.render(scene, 8, 8)
            assert e.value.data["path"] == "/render/seed" and "666" in e.value.message
            await c.update_scene(scene, render={"seed": 777})
            with pytest.raises(InternalError) as e:              # a bug in the engine: an id, no traceback
                await c.render(scene, 8, 8)
            assert e.value.error_id and "Traceback" not in e.value.message
            sub = await c.subscribe(scene, 8, 8, "raw")
            with pytest.raises(InternalError):                   # frame errors reach the stream as frames.error
                await sub.next(5)
    asyncio.run(go())


# -- scheduling ---------------------------------------------------------------------------

def test_slow_reader_gets_latest_frame_not_a_backlog(server):
    async def go():
        async with connect(server) as c:
            vol = await c.open_volume(synthetic={"kind": "sphere", "size": 16})
            scene = await c.create_scene(vol)
            sub = await c.subscribe(scene, 16, 16, "raw", auto_ack=False)
            first = await sub.next(5)
            last = None
            for i in range(30):
                last = await c.update_scene(scene, camera={"position": [0.1 * i, 0.0, 4.0]})
            await asyncio.sleep(0.8)  # long enough for many renders (each ~0 ms) and the still timer
            received = [first] + [sub._queue.get_nowait() for _ in range(sub.pending())]
            assert len(received) <= FRAMES_IN_FLIGHT, [f.header for f in received]
            await sub.ack(received[-1].seq)
            # the window opens: the next frames show the latest state, the stale ones were dropped
            newest = None
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline:
                f = await sub.next(5)
                await sub.ack(f.seq)
                if f.version == last.version and f.quality == "still":
                    newest = f
                    break
            assert newest is not None, "no still of the latest scene version arrived"
            assert newest.dropped > 0
            seqs = [f.seq for f in received] + [newest.seq]
            assert seqs == sorted(seqs)
    asyncio.run(go())


def test_interaction_renders_coarse_then_one_still(server):
    async def go():
        async with connect(server) as c:
            vol = await c.open_volume(synthetic={"kind": "sphere", "size": 16})
            scene = await c.create_scene(vol, render={"interactive": {"scale": 0.5}})
            async with await c.subscribe(scene, 64, 64, "raw") as sub:
                assert (await sub.next(5)).quality == "still"
                v = await c.update_scene(scene, camera={"position": [0, 1, 4]}, interacting=True)
                coarse = await sub.next(5)
                assert (coarse.quality, coarse.width, coarse.version) == ("interactive", 32, v.version)
                t0 = time.monotonic()
                still = await sub.next(5)                        # no more updates: the still follows
                waited = time.monotonic() - t0
                assert (still.quality, still.width, still.version) == ("still", 64, v.version)
                assert 0.15 < waited < 2.0, waited
                with pytest.raises(asyncio.TimeoutError):        # and only one
                    await sub.next(0.6)
                # camera changes faster than every 250 ms count as interaction without the flag
                await c.update_scene(scene, camera={"position": [0, 1.1, 4]})
                await c.update_scene(scene, camera={"position": [0, 1.2, 4]})
                qualities = []
                while not qualities or qualities[-1] != "still":
                    qualities.append((await sub.next(5)).quality)
                assert "interactive" in qualities
    asyncio.run(go())


def test_fair_sharing_between_sessions(server):
    """A session queueing big slow stills delays another session's frame by at most one still."""
    async def go():
        async with connect(server) as a, connect(server) as b:
            va = await a.open_volume(synthetic={"kind": "sphere", "size": 16})
            sa = await a.create_scene(va)
            vb = await b.open_volume(synthetic={"kind": "sphere", "size": 16})
            sb = await b.create_scene(vb)
            done: dict[str, float] = {}

            async def timed(key, coro):
                await coro
                done[key] = time.monotonic()

            t0 = time.monotonic()
            big = [asyncio.ensure_future(timed(f"a{i}", a.render(sa, 1024, 1024))) for i in range(3)]  # ~0.5 s each
            await asyncio.sleep(0.05)
            await timed("b", b.render(sb, 32, 32))
            await asyncio.gather(*big)
            order = sorted(done, key=done.get)
            # The order is the claim; how long a still takes depends on the machine's load
            # (test_scheduler.py checks the same rotation deterministically).
            assert order.index("b") <= 1, (order, {k: round(v - t0, 3) for k, v in done.items()})
    asyncio.run(go())


def test_session_end_frees_worker_state(server):
    async def go():
        async with connect(server) as c:
            vol = await c.open_volume(synthetic={"kind": "shells", "size": 12})
            scene = await c.create_scene(vol)
            await c.render(scene, 8, 8)
        return scene.id

    scene_id = asyncio.run(go())
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        stats = server.run(server.gateway.worker.stats())
        if scene_id in stats["dropped_scenes"]:
            break
        time.sleep(0.05)
    assert scene_id in stats["dropped_scenes"] and scene_id not in stats["scenes"]


def test_unknown_ids_are_per_connection(server):
    async def go():
        async with connect(server) as a, connect(server) as b:
            vol = await a.open_volume(synthetic={"kind": "sphere", "size": 16})
            scene = await a.create_scene(vol)
            with pytest.raises(UnknownId) as e:
                await b.get_scene(scene.id)
            assert e.value.path == "/params/id"
    asyncio.run(go())


def test_same_file_in_two_sessions_is_loaded_once(server):
    cache = server.gateway.services.volumes

    async def go():
        async with connect(server) as a, connect(server) as b:
            before = len(cache)
            va, vb = await asyncio.gather(a.open_volume(path="tiny.npy"), b.open_volume(path="tiny.npy"))
            assert va.id != vb.id and va.info == vb.info
            assert len(cache) == before + 1                      # one shared entry, two references
            await a.close_volume(va)
            assert len(cache) == before + 1                      # b still holds it
            await b.close_volume(vb)
            assert len(cache) == before
    asyncio.run(go())


def test_render_snapshots_the_scene_at_arrival(server):
    """A render followed at once by a scene.update shows the scene before the update."""
    async def go():
        async with connect(server) as c:
            vol = await c.open_volume(synthetic={"kind": "sphere", "size": 16})
            scene = await c.create_scene(vol, render={"background": [1, 0, 0, 1]})
            frame, update = await asyncio.gather(c.render(scene, 256, 256),
                                                 c.update_scene(scene, render={"background": [0, 1, 0, 1]}))
            assert frame.version == scene.version < update.version
            assert frame.array()[0, 0].tolist() == [1, 0, 0, 1]
            assert (await c.render(scene, 4, 4)).array()[0, 0].tolist() == [0, 1, 0, 1]
    asyncio.run(go())


def test_engine_that_cannot_start_fails_fast_with_its_reason(tmp_path):
    """No GL (here: an engine factory that does not exist): the page and protocol work; opening a volume
    (described by the worker: the gateway never reads voxels) fails fast with the worker's reason."""
    srv = start_server(tmp_path, engine_factory="fake_engine:NoSuchEngine")
    try:
        status, _, body = http_get(srv, "/healthz")
        assert status == 503 and "NoSuchEngine" in json.loads(body)["worker"]["error"]

        async def go():
            async with AsyncClient.connect(srv.url) as c:
                hello = await c.hello()
                assert hello.capabilities["gl"] == {}
                assert {d["path"] for d in (await c.list_volumes()).datasets} >= {"tiny.npy"}
                t0 = time.monotonic()
                with pytest.raises(RenderFailed, match="NoSuchEngine") as e:
                    await c.open_volume(synthetic={"kind": "sphere", "size": 16})
                assert e.value.data["reason"] == "worker unavailable" and e.value.path == "/params/synthetic"
                assert time.monotonic() - t0 < 1.0             # the failed start is remembered
        asyncio.run(go())
    finally:
        srv.stop()


def test_stopping_the_server_sends_server_shutdown_to_every_connection(tmp_path):
    from websockets.asyncio.client import connect as ws_connect

    srv = start_server(tmp_path)
    received: list[list[dict]] = [[], []]
    connected = threading.Event()
    done = threading.Event()

    async def listen(i: int, ws) -> None:
        try:
            async for message in ws:
                if isinstance(message, str):
                    received[i].append(json.loads(message))
        except Exception:  # noqa: BLE001 - the server goes away: that is the point
            pass

    async def clients() -> None:
        socks = [await ws_connect(srv.url) for _ in range(2)]
        for ws in socks:
            await ws.send('{"jsonrpc":"2.0","id":1,"method":"server.hello"}')
        tasks = [asyncio.ensure_future(listen(i, ws)) for i, ws in enumerate(socks)]
        await asyncio.sleep(0.2)
        connected.set()
        await asyncio.wait(tasks, timeout=15)
        done.set()

    runner = threading.Thread(target=lambda: asyncio.run(clients()), daemon=True)
    runner.start()
    try:
        assert connected.wait(15)
    finally:
        srv.stop()
    assert done.wait(20)
    for msgs in received:
        notes = [m for m in msgs if m.get("method") == "server.shutdown"]
        assert len(notes) == 1 and notes[0]["params"]["reason"], msgs
        assert "id" not in notes[0]
