"""Algorithm 4 through the resource graph: what each edit of an illuminated scene rebuilds, by the build counters."""

from __future__ import annotations

from volserve.render.camera import framing_camera
from volserve.render.plan import VolumeMeta, make_plan
from volserve.render.renderer import Renderer
from volserve.render.scene import Scene
from volserve.volume.synthetic import make_synthetic

LIGHT_KINDS = {"extinction_volume", "extinction_sat", "ao_cache", "shadow_cache", "light_cache", "light_program"}


def _delta(before: dict, after: dict) -> dict:
    return {k: after.get(k, 0) - before.get(k, 0) for k in set(after) | set(before) if after.get(k, 0) != before.get(k, 0)}


def _lights():
    return [{"id": "sun", "type": "directional", "space": "world", "direction": [0.3, -1.0, -0.4], "shadows": True},
            {"id": "bulb", "type": "point", "space": "world", "position": [0.1, 0.2, 0.0], "shadows": True},
            {"id": "fill", "type": "directional", "space": "world", "direction": [-1.0, 0.0, 0.0]}]


def _scene(vol, **render) -> Scene:
    return Scene.from_json({"tf": {"preset": "ramp-grayscale"}, "lights": _lights(),
                            "render": {"illumination": {"model": "extinction", "ao": {"radius": 3}}, **render}},
                           default_camera=framing_camera(vol.extent))


def test_extinction_scene_edits_rebuild_what_algorithm_4_says():
    r = Renderer()
    vol = make_synthetic({"kind": "phantom", "size": 24})
    sc = _scene(vol)
    assert sc.render.shading, "choosing a lit model turns shading on"
    r.render(sc, vol, 24, 24)
    first = dict(r.cache.builds)
    # One tau volume and SAT, one AO cache, one shadow cache per light with shadows (not "fill"),
    # and one pack of those three terms: the ray caster's one extra lookup per sample.
    assert (first["extinction_volume"], first["extinction_sat"], first["ao_cache"], first["shadow_cache"],
            first["light_cache"]) == (1, 1, 1, 2, 1)

    def step(edit: dict) -> dict:
        before = dict(r.cache.builds)
        sc.update(edit)
        r.render(sc, vol, 24, 24)
        return _delta(before, dict(r.cache.builds))

    # Orbit: nothing (the lights are fixed to the volume).
    assert step({"camera": sc.camera.orbit(35, 10).to_json()}) == {}
    # Move one light: only that light's shadow cache (and its copy in the pack).
    lights = sc.to_json()["lights"]
    lights[1]["position"] = [-0.2, 0.1, 0.3]
    assert step({"lights": lights}) == {"shadow_cache": 1, "light_cache": 1}
    # Recolour a light: a uniform, nothing rebuilt (its shadow does not depend on its colour).
    lights[0]["color"] = [1.0, 0.5, 0.5]
    assert step({"lights": lights}) == {}
    # Its cone angle is its shadow's geometry: that light's cache only.
    lights[0]["cone_angle"] = 8.0
    assert step({"lights": lights}) == {"shadow_cache": 1, "light_cache": 1}
    # AO radius: only the AO cache (the SAT stays).
    assert step({"render": {"illumination": {"ao": {"radius": 5}}}}) == {"ao_cache": 1, "light_cache": 1}
    # Soft-shadow sampling: every cone cache, nothing else.
    assert step({"render": {"illumination": {"soft_shadows": {"samples_per_unit": 20}}}}) == {"shadow_cache": 2,
                                                                                              "light_cache": 1}
    # TF edit: tau, SAT, AO and every shadow cache, with the TF's own table, LUT and empty-space map.
    tf = sc.tf.to_json()
    tf["opacity_scale"] = 0.5
    assert step({"tf": tf}) == {"tf_table": 1, "tf_lut": 1, "empty_space_map": 1, "extinction_volume": 1,
                                "extinction_sat": 1, "ao_cache": 1, "shadow_cache": 2, "light_cache": 1}
    # Bleeding: the tau*RGB volume and SAT, an RGBA AO cache of its own, the shadows' pack without
    # AO, a program variant each; the shadow caches themselves untouched.
    assert step({"render": {"illumination": {"bleeding": True}}}) == {
        "extinction_volume": 1, "extinction_sat": 1, "ao_cache": 1, "light_cache": 1, "light_program": 2, "program": 1}
    # Crop: the cut-away part casts no shadow, so τ, the SATs, AO and the shadow caches rebuild (not the
    # TF's tables, not the volume), and the cone program gets its CUT variant; orbiting the cropped
    # scene rebuilds nothing.
    assert step({"render": {"crop": {"min": [0, 0, 0], "max": [1, 1, 0.6]}}}) == {
        "extinction_volume": 2, "extinction_sat": 2, "ao_cache": 1, "shadow_cache": 2, "light_cache": 1,
        "light_program": 1}
    assert step({"camera": sc.camera.orbit(-20, 5).to_json()}) == {}
    # Back to phong: no light node is built and the program is another variant.
    assert step({"render": {"illumination": {"model": "phong"}}}) == {"program": 1}


def test_a_camera_fixed_light_rebuilds_its_own_shadow_on_orbit():
    r = Renderer()
    vol = make_synthetic({"kind": "phantom", "size": 24})
    sc = _scene(vol)
    lights = sc.to_json()["lights"]
    lights[1]["space"] = "camera"
    sc.update({"lights": lights})
    r.render(sc, vol, 24, 24)
    before = dict(r.cache.builds)
    sc.update({"camera": sc.camera.orbit(40, 0).to_json()})
    r.render(sc, vol, 24, 24)
    # The light moved relative to the volume (Algorithm 4, line 16): its cache, and only its.
    assert _delta(before, dict(r.cache.builds)) == {"shadow_cache": 1, "light_cache": 1}


def test_illumination_none_costs_nothing():
    vol = make_synthetic({"kind": "phantom", "size": 24})
    meta = VolumeMeta.of(vol)
    lit = make_plan(_scene(vol), meta, 32, 32)
    assert {"extinction_sat", "ao_cache", "shadow_cache"} <= lit.kinds
    for render in ({"illumination": {"model": "none"}}, {"shading": False}):
        sc = _scene(vol)
        sc.update({"render": render})
        p = make_plan(sc, meta, 32, 32)
        assert not p.kinds & LIGHT_KINDS, render
        defines = dict(p.passes[0].defines)
        assert not any(k == "SHADING" or k.startswith("LIGHT") or k == "N_PACKS" for k in defines), defines
    # phong: no cache, and no light-cache code unless a spot or area light needs its factor.
    sc = _scene(vol)
    sc.update({"render": {"illumination": {"model": "phong"}}})
    p = make_plan(sc, meta, 32, 32)
    assert not p.kinds & LIGHT_KINDS and "LIGHT_FACTOR" not in dict(p.passes[0].defines)
    # phong_shadows: a ray cache per shadowed light, no SAT.
    sc.update({"render": {"illumination": {"model": "phong_shadows"}}})
    p = make_plan(sc, meta, 32, 32)
    assert "shadow_cache" in p.kinds and "extinction_sat" not in p.kinds and "ao_cache" not in p.kinds


def test_output_terms_bind_only_their_cache():
    vol = make_synthetic({"kind": "phantom", "size": 24})
    meta = VolumeMeta.of(vol)
    from volserve.light.nodes import AmbientCache, LightCache, ShadowCache
    sc = _scene(vol, output="ao")
    p = make_plan(sc, meta, 32, 32)
    packs = {k: v for k, v in p.passes[0].resources.items() if isinstance(v, LightCache)}
    assert list(packs) == ["u_light0"] and [type(t) for t in packs["u_light0"].terms] == [AmbientCache]
    assert "gradient_field" not in p.kinds, "a lighting term alone needs no gradients"
    sc.update({"render": {"output": "shadow"}})
    p = make_plan(sc, meta, 32, 32)
    packs = {k: v for k, v in p.passes[0].resources.items() if isinstance(v, LightCache)}
    assert [type(t) for t in packs["u_light0"].terms] == [ShadowCache] and "ao_cache" not in p.kinds


def test_eight_shadowed_lights_and_ao_take_three_lookups():
    from volserve.light.nodes import LightCache
    vol = make_synthetic({"kind": "phantom", "size": 24})
    sc = _scene(vol)
    sc.update({"lights": [{"type": "directional", "space": "world", "direction": [1, -1, -k], "shadows": True}
                          for k in range(8)]})
    p = make_plan(sc, VolumeMeta.of(vol), 32, 32)
    packs = [v for v in p.passes[0].resources.values() if isinstance(v, LightCache)]
    assert [len(pk.terms) for pk in packs] == [4, 4, 1] and dict(p.passes[0].defines)["N_PACKS"] == 3


def test_slicing_reads_the_same_light_cache():
    r = Renderer()
    vol = make_synthetic({"kind": "phantom", "size": 24})
    sc = _scene(vol)
    r.render(sc, vol, 24, 24)
    before = dict(r.cache.builds)
    sc.update({"render": {"renderer": "slicing"}})
    r.render(sc, vol, 24, 24)
    # Same tau, SAT, AO and shadow caches: only the slicing programs are new.
    assert _delta(before, dict(r.cache.builds)) == {"program": 2}


def test_a_frame_that_builds_the_caches_equals_the_next_one():
    """Cache builds run compute passes inside the frame: they must not disturb the frame's texture units."""
    import numpy as np
    r = Renderer()
    vol = make_synthetic({"kind": "phantom", "size": 24})
    for model in ("extinction", "phong_shadows"):
        sc = _scene(vol)
        sc.update({"render": {"illumination": {"model": model}, "jitter": False}})
        first = r.render(sc, vol, 24, 24)
        again = r.render(sc, vol, 24, 24)
        np.testing.assert_array_equal(first, again)
        plain = Scene.from_json({**sc.to_json(), "render": {**sc.render.to_json(), "shading": False}})
        np.testing.assert_allclose(first[..., 3], r.render(plain, vol, 24, 24)[..., 3], atol=1e-6)
