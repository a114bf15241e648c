"""The scene model: lights with ids and versions, presets, versions from the wire, atomic updates."""

from __future__ import annotations

import pytest

from volserve.render.scene import MAX_LIGHTS, PARTS, Scene, SceneError, TooManyLights
from volserve.tf.presets import PRESETS

HEADLIGHT = {"id": "l1", "type": "directional", "space": "camera", "direction": [0.0, 0.0, -1.0],
             "color": [1.0, 1.0, 1.0], "intensity": 1.0, "shadows": False, "cone_angle": 3.0}


def test_default_is_the_camera_space_headlight_and_empty_list_is_allowed():
    assert Scene.from_json({}).to_json()["lights"] == [HEADLIGHT]
    assert Scene.from_json({"lights": []}).to_json()["lights"] == []


def test_light_defaults_and_normal_form():
    sc = Scene.from_json({"lights": [{"type": "point", "position": [1, 2, 3]},
                                     {"type": "directional", "space": "world", "color": [1, 0, 0], "intensity": 2}]})
    assert sc.to_json()["lights"] == [
        {"id": "l1", "type": "point", "space": "camera", "position": [1.0, 2.0, 3.0], "color": [1.0, 1.0, 1.0],
         "intensity": 1.0, "shadows": False, "cone_angle": 3.0},
        {"id": "l2", "type": "directional", "space": "world", "direction": [0.0, 0.0, -1.0], "color": [1.0, 0.0, 0.0],
         "intensity": 2.0, "shadows": False, "cone_angle": 3.0}]
    assert Scene.from_json(sc.to_json()).to_json() == sc.to_json()


def test_missing_ids_take_the_lowest_unused():
    sc = Scene.from_json({"lights": [{"type": "directional"}, {"id": "l1", "type": "directional"},
                                     {"type": "directional"}, {"id": "l3", "type": "directional"},
                                     {"type": "directional"}]})
    assert [lt.id for lt in sc.lights] == ["l2", "l1", "l4", "l3", "l5"]


@pytest.mark.parametrize("lights,path", [
    ([{"id": "a", "type": "point", "position": [0, 0, 0]}, {"id": "a", "type": "directional"}], "/lights/1/id"),
    ([{"id": "has space", "type": "directional"}], "/lights/0/id"),
    ([{"id": "x" * 33, "type": "directional"}], "/lights/0/id"),
    ([{"type": "laser"}], "/lights/0/type"),
    ([{"type": "spot"}], "/lights/0/position"),
    ([{}], "/lights/0/type"),
    ([{"type": "point"}], "/lights/0/position"),
    ([{"type": "point", "position": [0, 0, 0], "direction": [0, 0, 1]}], "/lights/0/direction"),
    ([{"type": "directional", "position": [0, 0, 0]}], "/lights/0/position"),
    ([{"type": "directional", "direction": [0, 0, 0]}], "/lights/0/direction"),
    ([{"type": "directional", "space": "eye"}], "/lights/0/space"),
    ([{"type": "directional", "color": [2, 0, 0]}], "/lights/0/color"),
    ([{"type": "directional", "intensity": -1}], "/lights/0/intensity"),
    # issue 8: shadows and the soft-shadow cone (half aperture) are implemented; bad values are refused
    ([{"type": "directional", "shadows": 1}], "/lights/0/shadows"),
    ([{"type": "directional", "cone_angle": 46}], "/lights/0/cone_angle"),
    ([{"type": "directional", "cone_angle": -1}], "/lights/0/cone_angle"),
    ([{"type": "point", "position": [0, 0, 0], "spot_angle": 10}], "/lights/0/spot_angle"),
    ([{"type": "spot", "position": [0, 0, 0], "spot_angle": 0}], "/lights/0/spot_angle"),
    ([{"type": "spot", "position": [0, 0, 0], "spot_falloff": 2}], "/lights/0/spot_falloff"),
    ([{"type": "area", "position": [0, 0, 0], "edge_u": [1, 0, 0], "edge_v": [2, 0, 0]}], "/lights/0/edge_v"),
    ([{"type": "area", "position": [0, 0, 0], "edge_u": [0, 0, 0]}], "/lights/0/edge_u"),
    ([{"type": "area", "position": [0, 0, 0], "direction": [0, 0, 1]}], "/lights/0/direction"),
    ("headlight", "/lights"),
])
def test_bad_lights_name_their_path(lights, path):
    with pytest.raises(SceneError) as e:
        Scene.from_json({"lights": lights})
    assert e.value.path == path


def test_light_count_bound_is_an_argument():
    many = [{"type": "directional"}] * (MAX_LIGHTS + 1)
    with pytest.raises(TooManyLights) as e:
        Scene.from_json({"lights": many})
    assert (e.value.path, e.value.count, e.value.limit) == ("/lights", MAX_LIGHTS + 1, MAX_LIGHTS)
    assert len(Scene.from_json({"lights": many}, max_lights=None).lights) == MAX_LIGHTS + 1
    sc = Scene.from_json({"lights": []}, max_lights=2)
    with pytest.raises(TooManyLights):
        sc.update({"lights": [{"type": "directional"}] * 3})


def test_versions_json_and_scene_version():
    sc = Scene.from_json({"lights": [{"id": "key", "type": "directional"}, {"type": "point", "position": [0, 1, 0]}]})
    v = sc.versions_json()
    assert set(v) == {*PARTS, "light"} and set(v["light"]) == {"key", "l1"}
    assert sc.version == max([v[p] for p in PARTS] + list(v["light"].values()))
    v["light"]["key"] = -1
    assert sc.versions_json()["light"]["key"] != -1, "versions_json is a copy"


def test_a_light_edit_bumps_exactly_that_light_and_lights():
    sc = Scene.from_json({"lights": [{"id": "key", "type": "directional"}, {"id": "fill", "type": "point",
                                                                          "position": [1, 1, 1]}]})
    before = sc.versions_json()
    lights = sc.to_json()["lights"]
    lights[1]["color"] = [0.2, 0.4, 1.0]
    assert sc.update({"lights": lights}) == {"lights"}
    after = sc.versions_json()
    assert after["light"]["key"] == before["light"]["key"]
    assert after["light"]["fill"] > before["light"]["fill"]
    assert after["lights"] > before["lights"]
    assert {p: after[p] for p in ("camera", "tf", "render")} == {p: before[p] for p in ("camera", "tf", "render")}
    # Reordering changes the list, not the lights; a new light gets a new version; a removed one goes.
    mid = sc.versions_json()
    sc.update({"lights": [lights[1], lights[0]]})
    again = sc.versions_json()
    assert again["light"] == mid["light"] and again["lights"] > mid["lights"]
    sc.update({"lights": [lights[0], {"id": "rim", "type": "directional", "direction": [1, 0, 0]}]})
    last = sc.versions_json()
    assert set(last["light"]) == {"key", "rim"} and last["light"]["key"] == before["light"]["key"]
    assert last["light"]["rim"] > again["lights"]
    # The same list again: nothing moves.
    assert sc.update({"lights": sc.to_json()["lights"]}) == set() and sc.versions_json() == last


def test_versions_from_the_wire_are_kept():
    wire = {"camera": 11, "tf": 12, "lights": 13, "render": 14, "light": {"l1": 9}}
    sc = Scene.from_json({}, versions=wire)
    assert sc.versions_json() == wire and sc.version == 14
    # An older gateway sends no per-light versions: each light takes the list's.
    sc = Scene.from_json({"lights": [{"type": "directional"}, {"type": "directional"}]},
                         versions={"camera": 1, "tf": 2, "lights": 3, "render": 4})
    assert sc.versions_json()["light"] == {"l1": 3, "l2": 3}


def test_top_level_preset_gives_tf_and_render_options_explicit_parts_win():
    p = PRESETS["ct-bone"]
    sc = Scene.from_json({"preset": "ct-bone"})
    assert sc.to_json()["tf"] == Scene.from_json({"tf": p.tf}).to_json()["tf"]
    assert sc.render.shading is True and sc.render.compositing == p.render["compositing"]
    sc = Scene.from_json({"preset": "ct-bone", "render": {"shading": False, "step": 0.25},
                          "tf": {"preset": "mip-grayscale"}})
    assert sc.render.shading is False and sc.render.step == 0.25
    assert sc.to_json()["tf"] == Scene.from_json({"tf": {"preset": "mip-grayscale"}}).to_json()["tf"]
    assert "preset" not in sc.to_json()
    # tf: {preset} is the preset's TF only: the render options stay the defaults.
    assert Scene.from_json({"tf": {"preset": "ct-bone"}}).render.shading is False


def test_update_with_preset_merges_its_render_options():
    sc = Scene.from_json({"render": {"step": 0.3}})
    assert sc.update({"preset": "mip-grayscale"}) == {"tf", "render"}
    assert sc.render.compositing == "mip" and sc.render.step == 0.3
    assert sc.update({"preset": "mip-grayscale"}) == set()
    changed = sc.update({"preset": "ct-bone", "render": {"shading": False}})
    assert changed == {"tf", "render"} and sc.render.shading is False and sc.render.compositing == "extinction"
    with pytest.raises(SceneError) as e:
        sc.update({"preset": "no-such"})
    assert e.value.path == "/preset"


def test_bad_update_changes_nothing():
    sc = Scene.from_json({})
    before, v = sc.to_json(), sc.versions_json()
    with pytest.raises(SceneError) as e:
        sc.update({"camera": {"fov": 20}, "lights": [{"type": "point"}]})
    assert e.value.path == "/lights/0/position"
    assert sc.to_json() == before and sc.versions_json() == v


def test_renderer_must_support_the_compositing_form():
    with pytest.raises(SceneError) as e:
        Scene.from_json({"render": {"renderer": "nope"}})
    assert e.value.path == "/render/renderer"
