"""net/handlers/frames.py: subscriptions follow their scene, flow control, interaction — fake clock, no socket."""

from __future__ import annotations

import asyncio

import pytest

from fake_clock import FakeClock
from session_helpers import open_session, settle

from volserve.net import schemas
from volserve.net.errors import LimitExceeded, UnknownId
from volserve.net.limits import Limits
from volserve.net.protocol import NOTIFICATIONS


def run(tmp_path, fn, **kw):
    async def main():
        async with open_session(tmp_path / "data", tmp_path / "state", **kw) as s:
            return await fn(s)
    (tmp_path / "data").mkdir(exist_ok=True)
    return asyncio.run(main())


def headers(s) -> list[dict]:
    return [h for h, _ in s.frames() if "subscription" in h]


def test_a_subscription_gets_a_still_at_once_then_one_frame_per_change(tmp_path):
    async def go(s):
        _, sid = await s.sphere()
        sub = (await s.call("frames.subscribe", {"scene": sid, "width": 8, "height": 4, "format": "raw"}))["subscription"]
        await settle()
        first = headers(s)
        await s.call("frames.ack", {"subscription": sub, "seq": first[-1]["seq"]})
        upd = await s.call("scene.update", {"id": sid, "render": {"step": 1.0}})
        await settle()
        same = await s.call("scene.update", {"id": sid, "render": {"step": 1.0}})   # nothing changed: no frame
        await settle()
        return sub, first, upd, same, headers(s)
    sub, first, upd, same, all_frames = run(tmp_path, go)
    frame_schema = schemas.validator("binary.json#/$defs/frame")
    for h in all_frames:
        frame_schema.validate(h)
    assert len(first) == 1 and first[0]["quality"] == "still" and first[0]["subscription"] == sub
    assert [h["seq"] for h in all_frames] == [1, 2]
    assert all_frames[1]["version"] == upd["version"] == same["version"]
    assert (all_frames[1]["width"], all_frames[1]["height"]) == (8, 4)


def test_camera_edits_closer_than_the_interaction_interval_are_a_drag(tmp_path):
    clock = FakeClock()

    async def go(s):
        _, sid = await s.sphere()
        sub = (await s.call("frames.subscribe", {"scene": sid, "width": 8, "height": 8, "format": "raw"}))["subscription"]
        await settle()

        async def move(x: float, dt: float) -> dict:
            clock.advance(dt)
            await s.call("scene.update", {"id": sid, "camera": {"position": [x, 0, 4]}})
            await settle()
            h = headers(s)[-1]
            await s.call("frames.ack", {"subscription": sub, "seq": h["seq"]})
            return h

        slow = [await move(0.1 * i, 1.0) for i in range(1, 3)]          # 1 s apart: each a still
        fast = [await move(0.5 + 0.1 * i, 0.1) for i in range(3)]       # 0.1 s apart: a drag
        clock.advance(s.services.still_delay)                           # the drag ends: one still
        await settle()
        return slow, fast, headers(s)
    slow, fast, frames = run(tmp_path, go, clock=clock)
    assert [h["quality"] for h in slow] == ["still", "still"]
    assert [h["quality"] for h in fast] == ["interactive"] * 3
    assert frames[-1]["quality"] == "still" and frames[-1]["version"] == fast[-1]["version"]
    assert fast[-1]["width"] == 4                                       # render.interactive.scale 0.5


def test_interacting_false_asks_for_the_still_now(tmp_path):
    clock = FakeClock()

    async def go(s):
        _, sid = await s.sphere()
        sub = (await s.call("frames.subscribe", {"scene": sid, "width": 8, "height": 8, "format": "raw"}))["subscription"]
        await settle()
        await s.call("frames.ack", {"subscription": sub, "seq": 1})
        await s.call("scene.update", {"id": sid, "camera": {"position": [1, 0, 4]}, "interacting": True})
        await settle()
        await s.call("frames.ack", {"subscription": sub, "seq": 2})
        await s.call("scene.update", {"id": sid, "interacting": False})          # changes nothing but asks
        await settle()
        return [h["quality"] for h in headers(s)], clock.pending
    qualities, timers = run(tmp_path, go, clock=clock)
    assert qualities == ["still", "interactive", "still"] and timers == 0


def test_unacknowledged_frames_are_bounded_and_latest_wins(tmp_path):
    async def go(s):
        _, sid = await s.sphere()
        sub = (await s.call("frames.subscribe", {"scene": sid, "width": 8, "height": 8, "format": "raw"}))["subscription"]
        last = None
        for i in range(10):
            last = await s.call("scene.update", {"id": sid, "render": {"seed": i + 1}})
            await settle()
        held = headers(s)
        await s.call("frames.ack", {"subscription": sub, "seq": held[-1]["seq"]})
        await settle()
        return held, headers(s), last
    held, frames, last = run(tmp_path, go, limits=Limits(frames_in_flight=2))
    assert len(held) == 2
    assert len(frames) == 3 and frames[-1]["version"] == last["version"] and frames[-1]["dropped"] > 0


def test_engine_errors_arrive_as_frames_error_notifications(tmp_path):
    async def go(s):
        _, sid = await s.sphere(render={"seed": 666})       # the fake engine refuses seed 666
        sub = (await s.call("frames.subscribe", {"scene": sid, "width": 8, "height": 8}))["subscription"]
        await settle()
        return sub, sid, s.notifications("frames.error")
    sub, sid, notes = run(tmp_path, go)
    assert len(notes) == 1
    params = notes[0]["params"]
    schemas.validator(NOTIFICATIONS["frames.error"]).validate(params)
    assert params["subscription"] == sub and params["scene"] == sid and params["error"]["code"] == -32006
    assert params["error"]["data"]["path"] == "/render/seed"


def test_unsubscribe_and_scene_delete_end_streams(tmp_path):
    async def go(s):
        _, sid = await s.sphere()
        a = (await s.call("frames.subscribe", {"scene": sid, "width": 8, "height": 8}))["subscription"]
        b = (await s.call("frames.subscribe", {"scene": sid, "width": 8, "height": 8}))["subscription"]
        await settle()
        await s.call("frames.unsubscribe", {"subscription": a})
        with pytest.raises(UnknownId):
            await s.call("frames.ack", {"subscription": a, "seq": 1})
        n = len(headers(s))
        await s.call("scene.update", {"id": sid, "render": {"step": 1.0}})
        await settle()
        after_update = [h["subscription"] for h in headers(s)[n:]]
        await s.call("scene.delete", {"id": sid})
        with pytest.raises(UnknownId) as e:
            await s.call("frames.unsubscribe", {"subscription": b})
        return after_update, b, e.value.data["path"], s.session.subscriptions
    after_update, b, path, subs = run(tmp_path, go)
    assert after_update == [b] and path == "/params/subscription" and subs == {}


def test_subscription_limit(tmp_path):
    async def go(s):
        _, sid = await s.sphere()
        for _ in range(2):
            await s.call("frames.subscribe", {"scene": sid, "width": 8, "height": 8})
        with pytest.raises(LimitExceeded) as e:
            await s.call("frames.subscribe", {"scene": sid, "width": 8, "height": 8})
        return e.value.data
    assert run(tmp_path, go, limits=Limits(max_subscriptions_per_connection=2))["limit"] == \
        "max_subscriptions_per_connection"
