"""Uploading files with the Python client to the real server (subprocess, EGL worker, llvmpipe).

An uploaded file renders exactly like the same file opened from the data directory (the
worker reads both with the same reader); a DICOM folder goes up as its slices; cancelling
the upload task stops it on the server and leaves no files behind.
"""

from __future__ import annotations

import asyncio
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from conftest import DATASETS, ROOT

pytestmark = pytest.mark.e2e


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _alive(port: int) -> bool:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=2) as r:
            return r.status == 200
    except OSError:
        return False


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    if not DATASETS.is_dir():
        pytest.skip(f"shared datasets not found at {DATASETS}")
    port = _free_port()
    state = tmp_path_factory.mktemp("upload-state")
    env = {**os.environ, "PYTHONPATH": f"{ROOT / 'server'}{os.pathsep}{ROOT / 'client'}"}
    log = open(state / "server.log", "wb")
    proc = subprocess.Popen([sys.executable, "-m", "volserve", "serve", "--host", "127.0.0.1", "--port", str(port),
                             "--data-dir", str(DATASETS), "--state-dir", str(state),
                             "--limit", "upload_chunk_bytes=262144"], env=env, stdout=log, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 120
    while not _alive(port):
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"server did not start: {(state / 'server.log').read_text()[-2000:]}")
        time.sleep(0.2)
    yield f"ws://127.0.0.1:{port}/ws", state
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(15)
    except subprocess.TimeoutExpired:
        proc.kill()
    log.close()


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 240))


def test_an_uploaded_file_renders_like_the_same_file_opened(server):
    from volserve_client import AsyncClient
    url, _ = server
    seen = []

    async def go():
        async with await AsyncClient.connect(url) as c:
            up = await c.upload_files(DATASETS / "neghip.nrrd", progress=lambda ph, done, total: seen.append((ph, done, total)))
            ref = await c.open_volume(path="neghip.nrrd")
            frames = []
            for vol in (up, ref):
                scene = await c.create_scene(vol, preset="gaussian-viridis", render={"jitter": False})
                frames.append((await c.render(scene, 64, 48, format="raw")).array())
            return up.info, ref.info, frames
    info, ref_info, (a, b) = run(go())
    assert info.name == "neghip" and info.dims == ref_info.dims == (64, 64, 64)
    assert info.value_range == ref_info.value_range
    assert a[..., 3].max() > 0.1, "the uploaded volume rendered empty"
    np.testing.assert_array_equal(a, b)
    size = (DATASETS / "neghip.nrrd").stat().st_size
    assert seen[-2] == ("upload", size, size) and seen[-1] == ("loading", 0, size)
    assert [d for ph, d, _ in seen if ph == "upload"] == sorted(d for ph, d, _ in seen if ph == "upload")


def test_a_dicom_folder_upload(server, tmp_path):
    from volserve_client import AsyncClient
    url, _ = server
    folder = tmp_path / "series"
    folder.mkdir()
    for f in sorted((DATASETS / "mr-series").glob("*.dcm"))[:12]:
        shutil.copy(f, folder / f.name)

    async def go():
        async with await AsyncClient.connect(url) as c:
            vol = await c.upload_files(folder, name="mr head")
            scene = await c.create_scene(vol)
            frame = await c.render(scene, 48, 48, format="raw")
            return vol.info, frame.array()
    info, img = run(go())
    assert info.name == "mr head" and info.dims == (512, 512, 12)
    assert img[..., 3].max() > 0.05


def test_cancelling_the_upload_task_stops_it_on_the_server(server, tmp_path):
    from volserve_client import AsyncClient
    url, state = server
    big = tmp_path / "big.npy"
    np.save(big, np.zeros((64, 256, 256), dtype=np.uint16))    # 8 MiB: 32 chunks of 256 KiB

    async def go():
        async with await AsyncClient.connect(url) as c:
            started = asyncio.Event()
            task = asyncio.ensure_future(c.upload_files(big, progress=lambda ph, done, total: started.set()))
            await started.wait()
            task.cancel()
            with pytest.raises(asyncio.CancelledError):
                await task
            await asyncio.sleep(0.5)
            left = [p for p in (state / "uploads").rglob("*") if p.is_file()] if (state / "uploads").exists() else []
            # the connection is still usable and holds no upload
            listed = await c.list_volumes()
            return left, listed
    left, listed = run(go())
    assert left == []
    assert "neghip.nrrd" in [d["path"] for d in listed.datasets]
