"""End to end: the real server as a subprocess (EGL worker, llvmpipe), driven by the client library."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from conftest import DATASETS, ROOT

pytestmark = pytest.mark.e2e
TOKEN = "e2e-secret"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _health(port: int, token: str | None = None) -> dict | None:
    """/healthz; with the token it has the worker's details (issue 12: not without)."""
    query = f"?token={token}" if token else ""
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz{query}", timeout=2) as r:
            return json.loads(r.read())
    except urllib.error.HTTPError as e:
        return json.loads(e.read() or b"{}")
    except OSError:
        return None


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    if not DATASETS.is_dir():
        pytest.skip(f"shared datasets not found at {DATASETS}")
    port = _free_port()
    state = tmp_path_factory.mktemp("state")
    env = {**os.environ, "PYTHONPATH": f"{ROOT / 'server'}{os.pathsep}{ROOT / 'client'}"}
    proc = subprocess.Popen([sys.executable, "-m", "volserve", "serve", "--host", "127.0.0.1", "--port", str(port),
                             "--data-dir", str(DATASETS), "--state-dir", str(state), "--token", TOKEN,
                             "--limit", "max_image_side=2048"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        h = _health(port)
        if h and h.get("worker_alive"):
            break
        if proc.poll() is not None:
            pytest.fail(f"server exited: {proc.stdout.read().decode()[-2000:]}")
        time.sleep(0.2)
    else:
        proc.kill()
        pytest.fail("server did not become healthy in 60 s")
    yield f"ws://127.0.0.1:{port}/ws", port
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 120))


def test_refused_without_token(server):
    from volserve_client import AsyncClient
    from volserve_client.client import ConnectError
    url, _ = server

    async def go():
        with pytest.raises(ConnectError) as e:
            await AsyncClient.connect(url)
        assert e.value.status == 401
        with pytest.raises(ConnectError):
            await AsyncClient.connect(url, token="wrong")
    run(go())


def test_list_open_and_render_every_format(server):
    from volserve_client import AsyncClient
    from volserve.render.encode import decode_image
    from volserve.render.renderer import Renderer
    from volserve.render.scene import Scene
    from volserve.volume.readers import open_volume
    url, _ = server

    async def go():
        async with await AsyncClient.connect(url, token=TOKEN) as c:
            hello = await c.hello()
            assert hello.capabilities["limits"]["max_image_side"] == 2048, "--limit reaches server.hello"
            assert "llvmpipe" in hello.capabilities["gl"]["renderer"] or hello.capabilities["gl"]["renderer"]
            listing = await c.list_volumes()
            names = {d["path"] for d in listing.datasets}
            assert {"engine.nrrd", "aneurism.vti", "cthead.nrrd"} <= names
            assert {s["kind"] for s in listing.synthetic} >= {"marschner_lobb", "sphere"}
            vol = await c.open_volume(path="neghip.nrrd")
            info = await c.volume_info(vol)
            assert list(info.dims) == [64, 64, 64]
            scene = await c.create_scene(vol, render={"jitter": False})
            frames = {}
            for fmt in ("raw", "png", "jpeg", "exr"):
                frames[fmt] = await c.render(scene, 96, 64, format=fmt)
            got = await c.get_scene(scene)
            return frames, got.scene
    frames, scene_json = run(go())
    raw = frames["raw"].array()
    assert raw.shape == (64, 96, 4) and raw.dtype == np.float32
    assert raw[..., 3].max() > 0.2, "neghip with its default TF must show something"
    # The same scene rendered directly in this process: identical up to float rounding.
    vol = open_volume(DATASETS / "neghip.nrrd")
    direct = Renderer().render(Scene.from_json(scene_json), vol, 96, 64)
    np.testing.assert_allclose(raw, direct, atol=1e-5)
    for fmt in ("png", "jpeg", "exr"):
        img = decode_image(frames[fmt].data)
        assert img.shape[:2] == (64, 96), fmt
    # 8-bit formats are sRGB encodings of the same frame; EXR is the linear frame in half floats.
    np.testing.assert_allclose(decode_image(frames["exr"].data), raw, atol=2e-3)


def test_stream_follows_camera_and_drops_stale_frames(server):
    from volserve_client import AsyncClient
    url, _ = server

    async def go():
        async with await AsyncClient.connect(url, token=TOKEN) as c:
            vol = await c.open_volume(synthetic={"kind": "marschner_lobb"})
            scene = await c.create_scene(vol)
            cam = scene.scene["camera"]
            sub = await c.subscribe(scene, 64, 64, format="raw")
            first = await sub.next(timeout=30)
            moved = dict(cam, position=[-p for p in cam["position"]])
            await c.update_scene(scene, camera=moved)
            nxt = await sub.next(timeout=30)
            assert not np.array_equal(first.array(), nxt.array()), "a camera change must change the frame"
            await c.unsubscribe(sub)

            # Slow reader: never ack while the scene changes 30 times.
            slow = await c.subscribe(scene, 64, 64, format="jpeg", auto_ack=False)
            for i in range(30):
                await c.update_scene(scene, camera=dict(cam, fov=20 + i))
            await asyncio.sleep(3)
            delivered = slow.pending()
            f = await slow.next(timeout=10)
            while slow.pending():
                f = await slow.next(timeout=10)
            await slow.ack(f.header["seq"])
            # After the ack the latest state arrives, with the stale ones counted as dropped.
            last = await slow.next(timeout=30)
            await slow.ack(last.header["seq"])
            return delivered, last.header
    delivered, header = run(go())
    assert delivered <= 2
    assert header["dropped"] > 0


def test_worker_killed_is_restarted(server):
    from volserve_client import AsyncClient
    url, port = server
    pid = _health(port, TOKEN)["worker"]["pid"]

    async def go():
        async with await AsyncClient.connect(url, token=TOKEN) as c:
            vol = await c.open_volume(synthetic={"kind": "sphere", "size": 32})
            scene = await c.create_scene(vol)
            before = (await c.render(scene, 32, 32, format="raw")).array()
            os.kill(pid, signal.SIGKILL)
            after = (await c.render(scene, 32, 32, format="raw")).array()
            return before, after
    before, after = run(go())
    np.testing.assert_allclose(before, after, atol=1e-6)
    h = _health(port, TOKEN)
    assert h["worker"]["pid"] != pid and h["worker"]["restarts"] >= 1


def test_uploaded_volume_renders_like_a_direct_render(server):
    """volume.upload → the worker reads the assembled raw file: same voxels, same image."""
    from volserve_client import AsyncClient
    from volserve.render.renderer import Renderer
    from volserve.render.scene import Scene
    from volserve.volume import Volume
    url, _ = server
    z, y, x = np.mgrid[0:24, 0:20, 0:28]
    data = (((x - 14) ** 2 + (y - 10) ** 2 + (z - 12) ** 2) < 64).astype(np.uint16) * 3000 + 100

    async def go():
        async with await AsyncClient.connect(url, token=TOKEN) as c:
            vol = await c.upload_volume(data, spacing=(1.0, 1.5, 0.5), name="ball16")
            assert list(vol.info.dims) == [28, 20, 24] and vol.info.dtype == "u2"
            scene = await c.create_scene(vol, render={"jitter": False})
            frame = await c.render(scene, 40, 30, format="raw")
            got = await c.get_scene(scene)
            return frame.array(), got.scene
    img, scene_json = run(go())
    direct = Renderer().render(Scene.from_json(scene_json), Volume(data, spacing=(1.0, 1.5, 0.5)), 40, 30)
    assert img[..., 3].max() > 0.2
    np.testing.assert_allclose(img, direct, atol=1e-5)
