"""Which resources and programs each scene edit rebuilds (DESIGN.md: model only what a scene needs)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from volserve.render.camera import framing_camera
from volserve.render.plan import VolumeMeta, make_plan
from volserve.render.renderer import Renderer
from volserve.render.scene import Scene
from volserve.volume.synthetic import make_synthetic


def _delta(before: dict, after: dict) -> dict:
    return {k: after.get(k, 0) - before.get(k, 0) for k in set(after) | set(before) if after.get(k, 0) != before.get(k, 0)}


def test_edits_rebuild_only_what_they_invalidate():
    r = Renderer()
    vol = make_synthetic({"kind": "phantom", "size": 32})
    sc = Scene.from_json({"tf": {"preset": "ramp-grayscale"}}, default_camera=framing_camera(vol.extent))
    r.render(sc, vol, 32, 32)
    first = dict(r.cache.builds)
    assert first["volume_texture"] == 1 and first["program"] == 1
    assert first["minmax_bricks"] == 1 and first["empty_space_map"] == 1

    def step(edit: dict) -> dict:
        before = dict(r.cache.builds)
        sc.update(edit)
        r.render(sc, vol, 32, 32)
        return _delta(before, dict(r.cache.builds))

    # Orbiting rebuilds nothing but the frame.
    assert step({"camera": sc.camera.orbit(30, 10).to_json()}) == {}
    # A TF edit rebuilds the TF table, its LUT and the empty-space map, not the volume or bricks.
    tf = sc.tf.to_json()
    tf["opacity_scale"] = 0.5
    assert step({"tf": tf}) == {"tf_table": 1, "tf_lut": 1, "empty_space_map": 1}
    # A new step is a uniform: no recompile.
    assert step({"render": {"step": 1.0}}) == {}
    # Shading is a compile-time feature: one new program; on a small volume "auto" also
    # precomputes the gradient field, once.
    assert step({"render": {"shading": True}}) == {"program": 1, "gradient_field": 1}
    # On-the-fly gradients are another variant and need no data.
    assert step({"render": {"gradients": "on_the_fly"}}) == {"program": 1}
    # Going back reuses the cached programs and the gradient field.
    assert step({"render": {"gradients": "precomputed"}}) == {}
    assert step({"render": {"shading": False, "gradients": "auto"}}) == {}
    # A drag alternates interactive and still frames: two targets, then only hits.
    before = dict(r.cache.builds)
    for interactive in (True, False, True, False):
        r.render(sc, vol, 32, 32, interactive=interactive)
    # (interactive frames take adaptive steps, render.interactive: their program and brick steps once)
    assert _delta(before, dict(r.cache.builds)) == {"frame_target": 1, "program": 1, "brick_steps": 1}
    # An update equal to the current state changes no version.
    v = dict(sc.versions)
    assert sc.update({"camera": sc.camera.to_json()}) == set() and sc.versions == v


def test_plan_requires_only_what_the_scene_uses():
    vol = make_synthetic({"kind": "sphere", "size": 16})
    sc = Scene.from_json({"render": {"compositing": "mip"}}, default_camera=framing_camera(vol.extent))
    meta = VolumeMeta.of(vol)
    p = make_plan(sc, meta, 64, 64)
    # A windowed MIP (render.window "auto", the default) reads the voxels and its automatic window, no TF.
    assert p.kinds == {"volume_texture", "projection_window"}
    assert ("COMPOSITING_MIP", True) in p.passes[0].defines
    sc.update({"render": {"window": "tf"}})
    p = make_plan(sc, meta, 64, 64)
    # tf_table: the host table the LUT is made from, now a node of its own.
    assert p.kinds == {"volume_texture", "tf_table", "tf_lut"}
    sc.update({"render": {"compositing": "extinction", "shading": True}})
    from volserve.render.plan import GRADIENT_AUTO_MAX_VOXELS
    big_meta = replace(meta, dims=(512, 256, 257))  # planners see only the description
    assert big_meta.voxels > GRADIENT_AUTO_MAX_VOXELS
    big = make_plan(sc, big_meta, 64, 64)
    assert big.kinds == {"volume_texture", "tf_table", "tf_lut", "minmax_bricks", "empty_space_map"}
    assert dict(big.passes[0].defines).get("SHADING") is True
    assert "GRADIENT_PRECOMPUTED" not in dict(big.passes[0].defines)
    p = make_plan(sc, meta, 64, 64)
    assert p.kinds == big.kinds | {"gradient_field"}
    assert dict(p.passes[0].defines).get("GRADIENT_PRECOMPUTED") is True
    sc.update({"render": {"interactive": {"scale": 0.25, "step": 3.0}}})
    pi = make_plan(sc, meta, 64, 64, interactive=True)
    assert (pi.width, pi.height, pi.step) == (16, 16, 3.0)
    assert make_plan(sc, meta, 64, 64, floor=True).kinds == {"volume_texture"}


def test_scene_json_round_trip_and_bad_update_is_atomic():
    import pytest
    from volserve.render.scene import SceneError
    sc = Scene.from_json({"camera": {"position": [1, 2, 3], "projection": "orthographic", "height": 2.5},
                          "tf": {"preset": "ct-bone"}, "render": {"compositing": "alpha_first_order", "clip_planes": [[1, 0, 0, 0]]}})
    again = Scene.from_json(sc.to_json())
    assert again.to_json() == sc.to_json()
    before = sc.to_json()
    with pytest.raises(SceneError) as e:
        sc.update({"camera": {"fov": 10}, "render": {"step": -1}})
    assert e.value.path == "/render/step"
    assert sc.to_json() == before


def test_a_light_edit_bumps_exactly_that_light():
    """Per-light versions (later: one shadow cache per light) and what a light edit rebuilds."""
    r = Renderer()
    vol = make_synthetic({"kind": "phantom", "size": 32})
    sc = Scene.from_json({"render": {"shading": True},
                          "lights": [{"id": "key", "type": "directional"},
                                     {"id": "bulb", "type": "point", "position": [0, 2, 2], "space": "world"}]},
                         default_camera=framing_camera(vol.extent))
    r.render(sc, vol, 32, 32)
    before_v, before_b = sc.versions_json(), dict(r.cache.builds)
    lights = sc.to_json()["lights"]
    lights[1]["position"] = [2, 0, 2]
    assert sc.update({"lights": lights}) == {"lights"}
    after = sc.versions_json()
    moved = {k for k in ("camera", "tf", "lights", "render") if after[k] != before_v[k]}
    moved |= {f"light/{i}" for i in after["light"] if after["light"][i] != before_v["light"][i]}
    assert moved == {"lights", "light/bulb"}
    # Moving a light is a uniform: nothing is rebuilt; a third light is another program variant.
    r.render(sc, vol, 32, 32)
    assert _delta(before_b, dict(r.cache.builds)) == {}
    before_b = dict(r.cache.builds)
    sc.update({"lights": lights + [{"type": "directional", "space": "world"}]})
    r.render(sc, vol, 32, 32)
    assert _delta(before_b, dict(r.cache.builds)) == {"program": 1}
    # Orbiting moves the camera only, and rebuilds nothing.
    before_v, before_b = sc.versions_json(), dict(r.cache.builds)
    sc.update({"camera": sc.camera.orbit(40, 5).to_json()})
    r.render(sc, vol, 32, 32)
    assert _delta(before_b, dict(r.cache.builds)) == {}
    after = sc.versions_json()
    assert [k for k in ("camera", "tf", "lights", "render") if after[k] != before_v[k]] == ["camera"]
    assert after["light"] == before_v["light"]


def test_slicing_shares_the_resources_and_rebuilds_like_the_ray_caster():
    r = Renderer()
    vol = make_synthetic({"kind": "phantom", "size": 32})
    sc = Scene.from_json({"tf": {"preset": "ramp-grayscale"}}, default_camera=framing_camera(vol.extent))
    r.render(sc, vol, 32, 32)
    before = dict(r.cache.builds)
    sc.update({"render": {"renderer": "slicing"}})
    r.render(sc, vol, 32, 32)
    # Same volume texture, LUT, bricks and empty-space map; two programs (slices, background).
    assert _delta(before, dict(r.cache.builds)) == {"program": 2}
    before = dict(r.cache.builds)
    sc.update({"camera": sc.camera.orbit(30, 10).to_json()})
    r.render(sc, vol, 32, 32)
    assert _delta(before, dict(r.cache.builds)) == {}
    tf = sc.tf.to_json()
    tf["opacity_scale"] = 0.5
    sc.update({"tf": tf})
    r.render(sc, vol, 32, 32)
    assert _delta(before, dict(r.cache.builds)) == {"tf_table": 1, "tf_lut": 1, "empty_space_map": 1}


def test_engine_rebuilds_the_scene_from_the_wire_and_keys_on_the_gateways_versions():
    from volserve.render.engine import Engine
    from volserve.render.nodes import FrameTarget
    eng = Engine()
    spec = {"synthetic": {"kind": "sphere", "size": 16}}
    parts = Scene.from_json({}, default_camera=framing_camera(np.full(3, 15.0))).to_json()
    versions = {"camera": 900001, "tf": 900002, "lights": 900003, "render": 900004, "light": {"l1": 900003}}

    def render(parts, versions, scene_id="s1"):
        before = dict(eng.renderer.cache.builds)
        eng.render({"scene_id": scene_id, "volume": {"key": "k", "spec": spec}, "scene": parts, "versions": versions,
                    "width": 16, "height": 16, "format": "raw"})
        return _delta(before, dict(eng.renderer.cache.builds))

    assert render(parts, versions)["volume_texture"] == 1
    assert not hasattr(eng, "scenes"), "the engine keeps no per-scene copy"
    assert render(parts, versions) == {}
    assert render(parts, versions, scene_id="s2") == {}, "equal versions are equal resources"
    cam = Scene.from_json(parts).camera.orbit(20, 0).to_json()
    assert render({**parts, "camera": cam}, {**versions, "camera": 900005}) == {}
    tf = {**parts["tf"], "opacity_scale": 0.5}
    assert render({**parts, "tf": tf}, {**versions, "tf": 900006}) == {"tf_table": 1, "tf_lut": 1, "empty_space_map": 1}
    eng.drop_volume("k")
    left = list(eng.renderer.cache._entries)
    assert left and all(n.kind in ("program", "frame_target") for n in left) and FrameTarget(16, 16) in left


def test_gradient_opacity_edits_rebuild_only_the_tf_tables():
    """The curve's points are uniforms: turning it on compiles one variant (and, with auto gradients on a
    small volume, builds the gradient field once); moving a point rebuilds only the TF-keyed tables."""
    r = Renderer()
    vol = make_synthetic({"kind": "phantom", "size": 32})
    sc = Scene.from_json({"tf": {"preset": "ramp-grayscale"}}, default_camera=framing_camera(vol.extent))
    r.render(sc, vol, 32, 32)

    def step(edit: dict) -> dict:
        before = dict(r.cache.builds)
        sc.update(edit)
        r.render(sc, vol, 32, 32)
        return _delta(before, dict(r.cache.builds))

    tf = sc.tf.to_json()
    tables = {"tf_table": 1, "tf_lut": 1, "empty_space_map": 1}
    assert step({"tf": {**tf, "gradient_opacity": {"points": [[0, 0], [0.05, 1]]}}}) == {
        **tables, "program": 1, "gradient_field": 1}
    assert step({"tf": {**tf, "gradient_opacity": {"points": [[0, 0.2], [0.08, 1]]}}}) == tables
    assert step({"tf": {**tf, "gradient_opacity": {"points": [[0, 0.2], [0.03, 0.5], [0.08, 1]]}}}) == tables
    # Disabled: the program without it is still cached; the gradient field stays for shading.
    assert step({"tf": {**tf, "gradient_opacity": {"points": [[0, 0.2], [0.08, 1]], "enabled": False}}}) == tables
    assert step({"render": {"shading": True}}) == {"program": 1}
