"""Issue 11 item 1 and issue 12 holes 4-5, through the real server subprocess (``volserve serve``).

The worker runs ``fake_engine:SlowFakeEngine``: frames cost wall time in proportion to their
pixels (``$FAKE_SLEEP_PER_MPIX`` s per megapixel) and no GL, so the situations are the ones
measured on main with the GL engine, only cheaper to set up: a 4096² still holds the one
worker for seconds. Every assertion has a wide margin (the bound asserted is several times
what the new code needs and a fraction of what main took); the timings themselves are in
docs/BENCHMARKS.md, measured with the GL engine by ``volserve bench serve``.

On main: the stream starved behind the stills (frames/s ~0, gaps as long as three stills), a
drag waited for the still in flight, a disconnected client's still ran to its end, and step
1e-9 answered -32603.
"""

from __future__ import annotations

import asyncio
import json
import math
import time
import urllib.request

import pytest

from test_hardening import Server

from volserve_client import AsyncClient
from volserve_proto.errors import LimitExceeded

SLEEP_PER_MPIX = 1.0     # a 4096² still: 16.8 s of worker time; a 128² frame: 16 ms


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fairness")
    (tmp / "data").mkdir()
    srv = Server(tmp, "--data-dir", str(tmp / "data"), "--engine", "fake_engine:SlowFakeEngine",
                 "--token-file", str(_token(tmp)),
                 env={"FAKE_SLEEP_PER_MPIX": str(SLEEP_PER_MPIX)})
    yield srv
    srv.stop()


TOKEN = "fairness-token-0123456789"


def _token(tmp):
    p = tmp / "token"
    p.write_text(TOKEN)
    p.chmod(0o600)
    return p


def url(server) -> str:
    return f"ws://127.0.0.1:{server.port}/ws"


def details(server) -> dict:
    with urllib.request.urlopen(f"http://127.0.0.1:{server.port}/healthz?token={TOKEN}", timeout=5) as r:
        return json.loads(r.read())


def connect(server, **kw):
    return AsyncClient.connect(url(server), token=TOKEN, timeout=300, **kw)


SPHERE = {"kind": "sphere", "size": 16}


async def _orbit(c: AsyncClient, scene, sub, seconds: float) -> tuple[int, float]:
    """Drag for ``seconds``: update, wait for that version's frame; (frames, longest gap s)."""
    cam = scene.scene["camera"]
    r = math.hypot(cam["position"][0], cam["position"][2])
    t_end = time.monotonic() + seconds
    last = time.monotonic()
    gap, n, angle = 0.0, 0, 0.0
    while time.monotonic() < t_end:
        angle += 0.1
        v = await c.update_scene(scene, camera={**cam, "position": [r * math.sin(angle), cam["position"][1],
                                                                    r * math.cos(angle)]}, interacting=True)
        while True:
            f = await sub.next(timeout=120)
            now = time.monotonic()
            gap, last = max(gap, now - last), now
            if (f.version or 0) >= v.version:
                break
        n += 1
    return n, gap


def test_three_looping_4096_stills_do_not_starve_a_256_stream(server):
    """Issue 12 hole 5: on main 19.3 -> 0.03 frames/s with a 47 s gap."""
    async def go():
        stop = asyncio.Event()
        done = [0]

        async def looper():
            async with connect(server) as c:
                scene = await c.create_scene(await c.open_volume(synthetic=SPHERE))
                while not stop.is_set():
                    await c.render(scene, 4096, 4096, format="jpeg")
                    done[0] += 1

        loops = [asyncio.ensure_future(looper()) for _ in range(3)]
        await asyncio.sleep(1.0)                         # the three stills are rendering
        async with connect(server) as c:
            scene = await c.create_scene(await c.open_volume(synthetic=SPHERE))
            async with await c.subscribe(scene, 256, 256, format="jpeg") as sub:
                await sub.next(timeout=120)
                t0 = time.monotonic()
                n, gap = await _orbit(c, scene, sub, 6.0)
                elapsed = time.monotonic() - t0
        stop.set()
        for t in loops:
            t.cancel()
        await asyncio.gather(*loops, return_exceptions=True)
        return n / elapsed, gap, details(server)
    fps, gap, health = asyncio.run(go())
    # Each drag frame waits for at most one 50 ms part of one other session: ~10 frames/s here.
    assert fps > 3.0 and gap < 1.5, (fps, gap)
    assert health["scheduler"]["abandoned"] >= 3        # the three stills were given up when their clients left


def test_a_drag_that_starts_during_a_still_gets_frames_at_once(server):
    """Issue 11 item 1: on main a 2 s drag during an aneurism still got 0 frames."""
    async def go():
        async with connect(server) as c:
            scene = await c.create_scene(await c.open_volume(synthetic=SPHERE))
            cam = scene.scene["camera"]
            async with await c.subscribe(scene, 1024, 821, format="jpeg") as sub:
                while (await sub.next(timeout=120)).quality != "still":
                    pass
                # A still of a new view (0.84 Mpix: ~0.8 s of worker time), then a drag during it.
                await c.update_scene(scene, camera={**cam, "position": [0.0, 1.0, 4.0]})
                await asyncio.sleep(0.2)
                t_press = time.monotonic()
                v = await c.update_scene(scene, camera={**cam, "position": [0.1, 1.0, 4.0]}, interacting=True)
                while True:
                    f = await sub.next(timeout=120)
                    if (f.version or 0) >= v.version:
                        break
                return time.monotonic() - t_press, f
    waited, frame = asyncio.run(go())
    assert frame.quality == "interactive"
    # One part (50 ms) plus one coarse frame; the still in flight alone is ~0.8 s.
    assert waited < 0.5, waited


def test_a_still_whose_client_left_is_abandoned(server):
    async def go():
        before = details(server)["scheduler"]["abandoned"]
        c = await connect(server)
        scene = await c.create_scene(await c.open_volume(synthetic=SPHERE))
        task = asyncio.ensure_future(c.render(scene, 4096, 4096, format="jpeg"))   # ~17 s of work
        await asyncio.sleep(0.5)
        await c.close()                                  # gone mid-still
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and details(server)["scheduler"]["abandoned"] == before:
            await asyncio.sleep(0.1)
        # And the worker is free: another client's still of 512² comes back at once.
        async with connect(server) as d:
            s2 = await d.create_scene(await d.open_volume(synthetic=SPHERE))
            t0 = time.monotonic()
            await d.render(s2, 512, 512, format="jpeg")
            return details(server)["scheduler"]["abandoned"] - before, time.monotonic() - t0
    abandoned, waited = asyncio.run(go())
    assert abandoned >= 1
    assert waited < 3.0, waited                          # not after the rest of the 17 s still


def test_samples_per_frame_are_bounded_with_the_path(server):
    """Issue 12 hole 4: step 1e-9 gave -32603 (struct.error on u_max_steps); tiny steps froze others."""
    async def go():
        async with connect(server) as c:
            hello = await c.hello()
            limit = hello.limits["max_samples_per_frame"]
            scene = await c.create_scene(await c.open_volume(synthetic=SPHERE))
            errors = {}
            try:
                await c.update_scene(scene, render={"step": 1e-9})
            except LimitExceeded as e:
                errors["update"] = e
            await c.update_scene(scene, render={"step": 0.001})      # fine for a small frame...
            try:
                await c.render(scene, 4096, 4096, format="jpeg")      # ...not for a 4096² one
            except LimitExceeded as e:
                errors["render"] = e
            try:
                await c.subscribe(scene, 4096, 4096)
            except LimitExceeded as e:
                errors["subscribe"] = e
            try:
                await c.create_scene(await c.open_volume(synthetic=SPHERE), render={"step": 1e-9})
            except LimitExceeded as e:
                errors["create"] = e
            unchanged = (await c.get_scene(scene)).scene["render"]["step"]
            small = await c.render(scene, 16, 16, format="jpeg")
            return limit, errors, unchanged, small
    limit, errors, unchanged, small = asyncio.run(go())
    assert limit == 2**35
    assert set(errors) == {"update", "render", "subscribe", "create"}
    assert errors["update"].path == "/params/render/step" and errors["create"].path == "/params/render/step"
    assert errors["render"].path == "/params/width" and errors["subscribe"].path == "/params/width"
    assert errors["update"].data["limit"] == errors["create"].data["limit"] == "max_samples_per_ray"
    assert all(e.data["limit"] == "max_samples_per_frame" and e.data["value"] > limit
               for k, e in errors.items() if k in ("render", "subscribe"))
    assert unchanged == 0.001 and small.width == 16
