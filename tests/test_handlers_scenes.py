"""net/handlers/scenes.py: scene.create/update/get/delete/render over the one scene model — no socket."""

from __future__ import annotations

import asyncio
import json

import pytest

from session_helpers import open_session, settle

from volserve.net.errors import InvalidParams, LimitExceeded, UnknownId
from volserve.net.framing import unpack_binary
from volserve.net.limits import Limits
from volserve.render.options import RenderOptions
from volserve.render.scene import Scene
from volserve.tf import PRESETS, TransferFunction

HEADLIGHT = {"id": "l1", "type": "directional", "space": "camera", "direction": [0.0, 0.0, -1.0],
             "color": [1.0, 1.0, 1.0], "intensity": 1.0, "shadows": False, "cone_angle": 3.0}


def run(tmp_path, fn, **kw):
    async def main():
        async with open_session(tmp_path / "data", tmp_path / "state", **kw) as s:
            return await fn(s)
    (tmp_path / "data").mkdir(exist_ok=True)
    return asyncio.run(main())


def test_create_returns_the_normalised_scene_with_defaults_filled_in(tmp_path):
    async def go(s):
        vid, sid = await s.sphere()
        return await s.call("scene.get", {"id": sid}), vid
    got, vid = run(tmp_path, go)
    scene = got["scene"]
    assert scene["volume"] == vid and set(scene) == {"volume", "camera", "tf", "lights", "render"}
    assert scene["lights"] == [HEADLIGHT]                      # no lights given: the headlight
    assert scene["render"] == RenderOptions().to_json()        # every option, at its default
    assert scene["camera"]["target"] == [0.0, 0.0, 0.0]        # the framing camera
    assert got["versions"]["light"] == {"l1": got["versions"]["lights"]}
    flat = [v for k, v in got["versions"].items() if k != "light"] + list(got["versions"]["light"].values())
    assert got["version"] == max(flat)


def test_update_returns_only_the_changed_parts_normalised(tmp_path):
    async def go(s):
        _, sid = await s.sphere()
        before = await s.call("scene.get", {"id": sid})
        upd = await s.call("scene.update", {"id": sid, "render": {"step": 0.25}, "camera": before["scene"]["camera"]})
        same = await s.call("scene.update", {"id": sid, "render": {"step": 0.25}})
        return before, upd, same, await s.call("scene.get", {"id": sid})
    before, upd, same, after = run(tmp_path, go)
    assert upd["changed"] == ["render"] and set(upd["scene"]) == {"render"}
    assert upd["scene"]["render"] == {**RenderOptions().to_json(), "step": 0.25} == after["scene"]["render"]
    assert upd["versions"]["render"] > before["versions"]["render"]
    assert {k: upd["versions"][k] for k in ("camera", "tf", "lights", "light")} == \
        {k: before["versions"][k] for k in ("camera", "tf", "lights", "light")}
    assert upd["version"] == upd["versions"]["render"] == after["version"]
    # the same update again changes nothing: no part, no version
    assert same["changed"] == [] and same["scene"] == {} and same["version"] == upd["version"]


def test_a_light_edit_moves_exactly_that_lights_version(tmp_path):
    async def go(s):
        _, sid = await s.sphere()
        key = {"id": "key", "type": "directional", "direction": [1, -1, -1], "space": "world"}
        fill = {"id": "fill", "type": "point", "position": [0, 0, 3], "intensity": 0.5}
        a = await s.call("scene.update", {"id": sid, "lights": [key, fill]})
        b = await s.call("scene.update", {"id": sid, "lights": [key, {**fill, "intensity": 0.25}]})
        c = await s.call("scene.update", {"id": sid, "lights": [{**fill, "intensity": 0.25}, key]})  # reorder
        d = await s.call("scene.update", {"id": sid, "lights": [key, {"type": "point", "position": [1, 1, 1]}]})
        return a, b, c, d
    a, b, c, d = run(tmp_path, go)
    assert set(a["versions"]["light"]) == {"key", "fill"} and a["changed"] == ["lights"]
    assert b["versions"]["light"]["key"] == a["versions"]["light"]["key"]
    assert b["versions"]["light"]["fill"] > a["versions"]["light"]["fill"]
    assert b["versions"]["lights"] > a["versions"]["lights"]
    assert c["changed"] == ["lights"] and c["versions"]["light"] == b["versions"]["light"]
    assert [lt["id"] for lt in d["scene"]["lights"]] == ["key", "l1"]          # lowest unused id
    assert d["versions"]["light"]["key"] == a["versions"]["light"]["key"]


def test_lights_beyond_the_limit_are_a_limit_error_and_change_nothing(tmp_path):
    async def go(s):
        vid, sid = await s.sphere(lights=[{"type": "directional"}] * 2)
        before = await s.call("scene.get", {"id": sid})
        with pytest.raises(LimitExceeded) as e1:
            await s.call("scene.update", {"id": sid, "lights": [{"type": "directional"}] * 3,
                                          "render": {"step": 2.0}})
        with pytest.raises(LimitExceeded) as e2:
            await s.call("scene.create", {"volume": vid, "lights": [{"type": "point", "position": [0, 0, 1]}] * 3})
        hello = await s.call("server.hello")
        return before, await s.call("scene.get", {"id": sid}), e1.value, e2.value, hello
    before, after, e1, e2, hello = run(tmp_path, go, limits=Limits(max_lights=2))
    for e in (e1, e2):
        assert e.code == -32002 and e.data == {"limit": "max_lights", "value": 3, "max": 2, "path": "/params/lights"}
    assert after == before                                     # atomic: the render edit did not land either
    assert hello["capabilities"]["limits"]["max_lights"] == 2


def test_scene_errors_keep_their_paths_and_leave_the_scene_unchanged(tmp_path):
    async def go(s):
        _, sid = await s.sphere()
        before = await s.call("scene.get", {"id": sid})
        cases = {
            "/params/camera/up": {"camera": {"position": [0, 0, 3], "target": [0, 0, 0], "up": [0, 0, 1]}},
            "/params/lights/1/id": {"lights": [{"id": "a", "type": "directional"},
                                               {"id": "a", "type": "point", "position": [0, 0, 1]}]},
            "/params/lights/0/position": {"lights": [{"type": "point"}]},
            "/params/tf/preset": {"tf": {"preset": "nope"}, "camera": {"fov": 45}},
            "/params/preset": {"preset": "nope"},
        }
        paths = {}
        for want, params in cases.items():
            with pytest.raises(InvalidParams) as e:
                await s.call("scene.update", {"id": sid, **params})
            paths[want] = e.value.data["path"]
        return before, await s.call("scene.get", {"id": sid}), paths
    before, after, paths = run(tmp_path, go)
    assert all(want == got for want, got in paths.items()), paths
    assert after == before


def test_a_top_level_preset_expands_and_explicit_parts_win(tmp_path):
    async def go(s):
        vid, _ = await s.sphere()
        mip = await s.call("scene.create", {"volume": vid, "preset": "mip-grayscale"})
        upd = await s.call("scene.update", {"id": mip["id"], "preset": "ct-bone", "render": {"shading": False}})
        tf_only = await s.call("scene.update", {"id": mip["id"], "tf": {"preset": "mip-grayscale"}})
        return mip, upd, tf_only
    mip, upd, tf_only = run(tmp_path, go)
    assert mip["scene"]["render"]["compositing"] == "mip"
    assert mip["scene"]["tf"] == TransferFunction.from_json(PRESETS["mip-grayscale"].tf).to_json()
    assert set(upd["changed"]) == {"tf", "render"}
    assert upd["scene"]["render"]["compositing"] == "extinction" and upd["scene"]["render"]["shading"] is False
    assert upd["scene"]["tf"]["domain"] == PRESETS["ct-bone"].tf["domain"]
    assert tf_only["changed"] == ["tf"]                        # tf: {preset} leaves the render options alone


def test_the_engine_request_rebuilds_the_same_scene_with_the_same_versions(tmp_path):
    async def go(s):
        _, sid = await s.sphere(lights=[{"id": "k", "type": "directional"}])
        got = await s.call("scene.get", {"id": sid})
        req = s.session.engine_request(sid, 8, 8, "raw", 90, interactive=False)
        return got, req
    got, req = run(tmp_path, go)
    assert req["versions"] == got["versions"]
    rebuilt = Scene.from_json(req["scene"], versions=req["versions"])
    assert rebuilt.to_json() == {k: v for k, v in got["scene"].items() if k != "volume"}
    assert rebuilt.versions_json() == got["versions"]         # the engine keys its caches on these


def test_render_sends_its_frame_before_the_result(tmp_path):
    async def go(s):
        _, sid = await s.sphere(render={"background": [0.5, 0.25, 0, 1]})
        s.out.clear()
        await s.session.handle_text('{"jsonrpc":"2.0","id":"r1","method":"scene.render",'
                                    f'"params":{{"scene":"{sid}","width":4,"height":2,"format":"raw"}}}}')
        while s.session._tasks:
            await asyncio.gather(*s.session._tasks)
        await settle()
        return sid, list(s.out), await s.call("scene.get", {"id": sid})
    sid, out, got = run(tmp_path, go)
    assert isinstance(out[0], bytes) and isinstance(out[1], str)
    header, payload = unpack_binary(out[0])
    result = json.loads(out[1])["result"]
    assert header["request"] == "r1" and header["scene"] == sid and header["quality"] == "still"
    assert result["version"] == header["version"] == got["version"] and result["bytes"] == len(payload) == 4 * 2 * 16


def test_unknown_and_deleted_scenes(tmp_path):
    async def go(s):
        _, sid = await s.sphere()
        await s.call("scene.delete", {"id": sid})
        errors = []
        for method, params in (("scene.get", {"id": sid}), ("scene.update", {"id": sid}),
                               ("scene.render", {"scene": sid, "width": 4, "height": 4})):
            with pytest.raises(UnknownId) as e:
                await s.call(method, params)
            errors.append(e.value.data["path"])
        return errors, s.backend.engine.dropped_scenes, sid
    errors, dropped, sid = run(tmp_path, go)
    assert errors == ["/params/id", "/params/id", "/params/scene"]
    assert sid in dropped
