"""Plans are pure data from the renderer table; passes declare exactly what the frame loop sets."""

from __future__ import annotations

import itertools
import subprocess
import sys

import pytest

from volserve.render.camera import framing_camera
from volserve.render.options import COMPOSITING
from volserve.render.options import RENDERERS as RENDERER_NAMES
from volserve.render.plan import FullScreenTriangle, ProxySlices, VolumeMeta, make_plan
from volserve.render.renderers import RENDERERS
from volserve.render.scene import Scene
from volserve.render.shaders import declared_defines
from volserve.volume.synthetic import make_synthetic

VOL = make_synthetic({"kind": "sphere", "size": 16})
META = VolumeMeta.of(VOL)


def _scenes():
    """Every feature combination each renderer plans, with lights of both kinds."""
    lights = [{"type": "directional"}, {"type": "point", "position": [1, 2, 3], "space": "world"}]
    for name, entry in RENDERERS.items():
        for comp, shading, skip, planes in itertools.product(entry.compositing, (False, True), (False, True), (0, 1, 2)):
            render = {"renderer": name, "compositing": comp, "shading": shading, "skip_empty": skip,
                      "clip_planes": [[1, 0, 0, 0.1 * i] for i in range(planes)]}
            yield Scene.from_json({"render": render, "lights": lights}, default_camera=framing_camera(VOL.extent))


def _plans():
    for sc in _scenes():
        yield make_plan(sc, META, 32, 24)
        yield make_plan(sc, META, 32, 24, interactive=True)
    yield make_plan(Scene.from_json({}), META, 32, 24, floor=True)


def test_planning_imports_no_gl():
    code = ("import sys; sys.path.insert(0, 'server'); import volserve.render.plan, volserve.render.renderers, "
            "volserve.render.scene, volserve.render.nodes, volserve.render.resources; "
            "print('moderngl' in sys.modules or 'pyopencl' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_table_is_the_one_source_of_renderer_names_and_forms():
    assert RENDERER_NAMES == tuple(RENDERERS) == ("raycast", "slicing", "splat_axis", "splat_view", "splat_layered",
                                                  "slice")
    for entry in RENDERERS.values():
        assert set(entry.compositing) <= set(COMPOSITING) and entry.description
        assert entry.to_json() == {"name": entry.name, "description": entry.description,
                                   "compositing": list(entry.compositing), "features": list(entry.features)}


def test_make_plan_reads_render_renderer():
    sc = Scene.from_json({}, default_camera=framing_camera(VOL.extent))
    ray = make_plan(sc, META, 32, 32)
    assert [p.name for p in ray.passes] == ["raycast"] and isinstance(ray.passes[0].geometry, FullScreenTriangle)
    sc.update({"render": {"renderer": "slicing"}})
    sl = make_plan(sc, META, 32, 32)
    assert [p.name for p in sl.passes] == ["slices", "background"]
    assert isinstance(sl.passes[0].geometry, ProxySlices)


def test_declared_uniforms_and_samplers_exist_in_the_shader_sources():
    """Typo guard: a pass may only declare names its shaders have (in some #if branch)."""
    from volserve.render.renderer import source_uniforms
    n = 0
    for plan in _plans():
        for p in plan.passes:
            have = source_uniforms(p.program.vertex, p.program.fragment)
            missing = (set(p.uniforms) | set(p.resources)) - have
            assert not missing, (p.name, p.program, missing)
            n += 1
    assert n > 50


def test_every_define_a_plan_asks_for_is_declared():
    for plan in _plans():
        for p in plan.passes:
            declared = declared_defines(p.program.vertex) | declared_defines(p.program.fragment)
            assert set(dict(p.defines)) <= declared, (p.program, set(dict(p.defines)) - declared)


def test_lights_are_compile_time_count_and_per_frame_uniforms():
    sc = Scene.from_json({"render": {"shading": True}, "lights": [
        {"type": "directional", "color": [1, 0, 0]}, {"type": "point", "position": [0, 0, 5], "space": "world"},
        {"type": "directional", "space": "world", "direction": [0, -1, 0], "intensity": 2}]},
        default_camera=framing_camera(VOL.extent))
    p = make_plan(sc, META, 32, 32).passes[0]
    assert dict(p.defines)["N_LIGHTS"] == 3
    fwd = sc.camera.basis(1.0)[1]
    # camera-space headlight travelling along -z of the camera: towards the light is -forward
    assert p.uniforms["u_light_vec"][0] == pytest.approx((*(-fwd), 0.0))
    assert p.uniforms["u_light_vec"][1] == (0.0, 0.0, 5.0, 1.0)
    assert p.uniforms["u_light_vec"][2] == pytest.approx((0.0, 1.0, 0.0, 0.0))
    assert p.uniforms["u_light_color"] == [(1.0, 0.0, 0.0), (1.0, 1.0, 1.0), (2.0, 2.0, 2.0)]
    sc.update({"lights": []})
    q = make_plan(sc, META, 32, 32).passes[0]
    assert dict(q.defines)["N_LIGHTS"] == 0 and "u_light_vec" not in q.uniforms


def test_setting_an_undeclared_uniform_raises(renderer):
    from volserve.render.renderer import UndeclaredUniform, UniformBinder
    sc = Scene.from_json({"render": {"compositing": "mip"}}, default_camera=framing_camera(VOL.extent))
    p = make_plan(sc, META, 16, 16).passes[0]
    renderer.render(sc, VOL, 16, 16)
    prog = renderer.cache._entries[p.program].value.program
    binder = UniformBinder(prog, p)
    binder.set("u_step", 0.1)
    with pytest.raises(UndeclaredUniform, match="not declared"):
        binder.set("u_stepp", 0.1)
    with pytest.raises(UndeclaredUniform, match="not declared"):
        binder.set("u_brick", 8.0)     # in the source, but this MIP pass did not declare it
    # Declared and in the source, absent from the compiled MIP variant: fine.
    assert "u_brick" not in prog
    from dataclasses import replace
    binder = UniformBinder(prog, replace(p, uniforms={**p.uniforms, "u_brick": 8.0, "u_typo": 1.0}))
    binder.set("u_brick", 8.0)
    with pytest.raises(UndeclaredUniform, match="in no shader"):
        binder.set("u_typo", 1.0)
