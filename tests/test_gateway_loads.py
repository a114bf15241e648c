"""Volume loads run in the render worker: a stuck one is abandoned, never a gateway thread (issue 12 item 7).

In-process gateway (tests/gateway_helpers.py) with the fake engine in a real worker process; its
``describe`` reads files for real (numpy, io lane), so a FIFO as a data file blocks as it would in
the product.
"""

from __future__ import annotations

import asyncio
import http.client
import os
import threading
import time

import numpy as np
import pytest

from gateway_helpers import start_server

from volserve.net.errors import BadVolume, LimitExceeded
from volserve.net.limits import Limits
from volserve_client import AsyncClient

LOAD_TIMEOUT_S = 1


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    srv = start_server(tmp_path_factory.mktemp("loads"), limits=Limits(load_timeout_s=LOAD_TIMEOUT_S))
    data = srv.gateway.services.data_dir
    os.mkfifo(data / "stuck.raw")  # nobody ever writes: open() blocks forever
    (data / "stuck.nhdr").write_text("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 4\nencoding: raw\n"
                                     "data file: stuck.raw\n")
    (data / "hang-slow.npy").write_bytes((data / "tiny.npy").read_bytes())  # the fake's describe never returns
    yield srv
    srv.stop()


def http_get(server, path: str) -> int:
    conn = http.client.HTTPConnection(*server.http, timeout=5)
    conn.request("GET", path)
    status = conn.getresponse().status
    conn.close()
    return status


def test_hello_reports_the_load_timeout(server):
    async def go():
        async with AsyncClient.connect(server.url) as c:
            return (await c.hello()).limits
    assert asyncio.run(go())["load_timeout_s"] == LOAD_TIMEOUT_S


@pytest.mark.parametrize("name", ["stuck.nhdr", "hang-slow.npy"])
def test_a_stuck_load_times_out_with_a_clear_error_while_others_are_served(server, name):
    worker = server.gateway.worker

    async def go():
        async with AsyncClient.connect(server.url) as a, AsyncClient.connect(server.url) as b:
            vol = await b.open_volume(synthetic={"kind": "sphere", "size": 16})
            scene = await b.create_scene(vol, render={"background": [0.1, 0.2, 0.3, 1.0]})
            pid, restarts = worker.pid, worker.restarts
            t0 = time.monotonic()
            stuck = asyncio.ensure_future(a.open_volume(path=name))
            await asyncio.sleep(0.2)
            # Meanwhile: the protocol, frames of an open volume (the GL lane), static files, health.
            answered = []
            for _ in range(3):
                assert (await b.hello()).protocol
                assert {d["path"] for d in (await b.list_volumes()).datasets} >= {"tiny.npy"}
                frame = await b.render(scene, 8, 8)
                assert frame.array()[0, 0].tolist() == pytest.approx([0.1, 0.2, 0.3, 1.0])
                assert http_get(server, "/") == 200 and http_get(server, "/healthz") == 200
                answered.append(time.monotonic() - t0)
            assert not stuck.done() and answered[-1] < LOAD_TIMEOUT_S
            with pytest.raises(LimitExceeded) as e:
                await stuck
            waited = time.monotonic() - t0
            assert e.value.data["limit"] == "load_timeout_s" and e.value.path == "/params/path"
            assert "FIFO" in e.value.message and "load_timeout_s=1" in e.value.message
            # The worker was killed and replaced; everything works on the new one.
            await asyncio.wait_for(_until(lambda: worker.alive and worker.pid != pid), 5)
            assert worker.restarts == restarts + 1
            tiny = await a.open_volume(path="tiny.npy")
            assert list(tiny.info.dims) == [6, 5, 4] and tuple(tiny.info.value_range) == (0, 119)
            assert (await b.render(scene, 4, 4)).width == 4       # the scene survived the restart
            return waited
    waited = asyncio.run(go())
    assert LOAD_TIMEOUT_S <= waited < LOAD_TIMEOUT_S + 2


def test_retried_stuck_loads_hold_no_gateway_threads(server):
    """Issue 12 item 7: each retry used to add a stuck executor thread; after 5 the server hung."""
    async def go():
        async with AsyncClient.connect(server.url) as c:
            for _ in range(5):
                with pytest.raises(LimitExceeded):
                    await c.open_volume(path="stuck.nhdr")
            threads = threading.active_count()
            vol = await c.open_volume(path="tiny.npy")
            assert (await c.render(await c.create_scene(vol), 4, 4)).width == 4
            return threads
    before = threading.active_count()
    after = asyncio.run(go())
    # The worker's reader and writer threads come and go with each child; nothing accumulates.
    assert after <= before + 2, (before, after)
    assert http_get(server, "/") == 200


def test_two_opens_of_one_file_are_described_once_in_the_worker(server):
    def described() -> int:
        return sum("tiny.npy" in k for k in server.run(server.gateway.worker.stats())["described"])

    async def go():
        async with AsyncClient.connect(server.url) as a, AsyncClient.connect(server.url) as b:
            va, vb = await asyncio.gather(a.open_volume(path="tiny.npy"), b.open_volume(path="tiny.npy"))
            assert va.info == vb.info
            return va.info
    before = described()
    info = asyncio.run(go())
    assert described() == before + 1
    counts, _ = np.histogram(np.arange(120), bins=256, range=(0, 119))
    assert info.histogram.bins == counts.tolist()          # the worker's numbers reach volume.info
    assert tuple(info.value_range) == (0, 119) and info.dtype == "u1"


def test_an_unreadable_volume_is_a_bad_volume_not_an_internal_error(server):
    data = server.gateway.services.data_dir
    (data / "short.nrrd").write_bytes(b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 4\nencoding: raw\n\n\0\0")

    async def go():
        async with AsyncClient.connect(server.url) as c:
            with pytest.raises(BadVolume) as e:
                await c.open_volume(path="short.nrrd")
            assert "short.nrrd" in e.value.message and str(data) not in e.value.message
            assert e.value.path == "/params/path"
    asyncio.run(go())


async def _until(predicate, step: float = 0.02) -> None:
    while not predicate():
        await asyncio.sleep(step)
