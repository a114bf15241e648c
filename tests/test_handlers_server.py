"""net/handlers/server.py: server.hello's capabilities are the server's own tables, and the schemas agree."""

from __future__ import annotations

import asyncio

from session_helpers import open_session

from volserve.net import schemas
from volserve.net.gateway import ServerConfig, engine_kwargs
from volserve.net.limits import Limits
from volserve.render.options import COMPOSITING, RenderOptions
from volserve.render.renderers import RENDERERS
from volserve.render.scene import LIGHT_SPACES, LIGHT_TYPES
from volserve.render.worker import DEFAULT_ENGINE
from volserve.tf import BASIS_KINDS, COLORMAPS, PRESETS, TransferFunction
from volserve.volume.synthetic import SYNTHETIC


def hello(tmp_path, **kw) -> dict:
    (tmp_path / "data").mkdir(exist_ok=True)

    async def main():
        async with open_session(tmp_path / "data", tmp_path / "state", **kw) as s:
            return await s.call("server.hello", {"client": "test"})
    return asyncio.run(main())


def enum(ref: str) -> list:
    return schemas.schema_at(ref)["enum"]


def test_capabilities_come_from_the_servers_tables(tmp_path):
    caps = hello(tmp_path)["capabilities"]
    assert caps["renderers"] == [e.to_json() for e in RENDERERS.values()]
    assert all(set(r["compositing"]) <= set(caps["compositing"]) for r in caps["renderers"])
    # What each renderer implements beyond the step, so a client offers gradient opacity only there.
    by_name = {r["name"]: set(r["features"]) for r in caps["renderers"]}
    assert {"gradient_opacity", "preintegrated", "adaptive"} <= by_name["raycast"]
    assert "gradient_opacity" not in by_name["splat_view"] and "gradient_opacity" in by_name["slicing"]
    assert caps["compositing"] == list(COMPOSITING) and caps["colormaps"] == list(COLORMAPS)
    assert caps["presets"] == list(PRESETS) and caps["synthetic"] == list(SYNTHETIC)
    assert caps["light_types"] == list(LIGHT_TYPES) and caps["light_spaces"] == list(LIGHT_SPACES)
    assert set(caps["basis"]) == set(BASIS_KINDS)
    assert "server.shutdown" in caps["notifications"] and caps["batches"] is False


def test_defaults_are_what_the_server_fills_in(tmp_path):
    d = hello(tmp_path)["capabilities"]["defaults"]
    assert d["render"] == RenderOptions().to_json()
    assert d["lights"] == [{"id": "l1", **d["light"]}]
    assert d["light"] == {"type": "directional", "space": "camera", "direction": [0.0, 0.0, -1.0],
                          "color": [1.0, 1.0, 1.0], "intensity": 1.0, "shadows": False, "cone_angle": 3.0}
    assert TransferFunction.from_json(d["tf"]).to_json() == d["tf"]      # normalised, preset expanded


def test_basis_parameter_defaults_build_valid_tfs_inside_their_ranges(tmp_path):
    basis = hello(tmp_path)["capabilities"]["basis"]
    for kind, spec in basis.items():
        params: dict = {"kind": kind}
        for p in spec["params"]:
            assert p["min"] <= p["default"] <= p["max"], (kind, p)
            *groups, leaf = p["name"].split(".")
            node = params
            for g in groups:
                node = node.setdefault(g, {})
            node[leaf] = p["default"]
        tf = TransferFunction.from_json({"basis": params})
        assert tf.basis.to_json() == params, kind                          # every parameter is named


def test_limits_include_lights_and_cache_budgets(tmp_path):
    lim = hello(tmp_path, limits=Limits(max_lights=3, gpu_cache_bytes=1 << 28))["capabilities"]["limits"]
    assert lim["max_lights"] == 3 and lim["gpu_cache_bytes"] == 1 << 28
    assert lim["host_cache_bytes"] == Limits().host_cache_bytes


def test_schema_enums_equal_the_servers_tables():
    """One source of truth, the server; the schema must agree (placeholders such as splat_* are gone)."""
    assert enum("scene.json#/$defs/render/properties/renderer") == list(RENDERERS)
    assert enum("scene.json#/$defs/render/properties/compositing") == list(COMPOSITING)
    assert enum("scene.json#/$defs/light/properties/type") == list(LIGHT_TYPES)
    assert enum("scene.json#/$defs/light/properties/space") == list(LIGHT_SPACES)
    assert enum("volume.json#/$defs/synthetic_spec/properties/kind") == list(SYNTHETIC)
    assert enum("scene.json#/$defs/tf_basis/properties/kind") == list(BASIS_KINDS)


def test_light_fields_are_exactly_what_the_scene_model_reads():
    """Accepting and ignoring a field is a defect: the schema offers exactly the scene model's light fields."""
    from volserve.render.scene import Light
    props = set(schemas.schema_at("scene.json#/$defs/light")["properties"])
    assert props == set(Light.__dataclass_fields__)
    assert schemas.schema_at("scene.json#/$defs/light")["additionalProperties"] is False


def test_cache_budgets_reach_the_product_engine():
    lim = Limits(gpu_cache_bytes=1 << 29, host_cache_bytes=1 << 24)
    assert engine_kwargs(ServerConfig(limits=lim)) == {"gpu_cache_bytes": 1 << 29, "host_cache_bytes": 1 << 24}
    assert ServerConfig().engine_factory == DEFAULT_ENGINE
    explicit = ServerConfig(limits=lim, engine_kwargs={"gpu_cache_bytes": 5})
    assert engine_kwargs(explicit)["gpu_cache_bytes"] == 5
    fake = ServerConfig(limits=lim, engine_factory="fake_engine:FakeEngine", engine_kwargs={"base_s": 0.1})
    assert engine_kwargs(fake) == {"base_s": 0.1}


def test_hello_lists_the_method_table(tmp_path):
    """Clients validate against the table hello lists and keep no copy of it: it is the registry."""
    from volserve.net.handlers import METHODS
    methods = hello(tmp_path)["capabilities"]["methods"]
    assert methods == {n: {"params": m.params, "result": m.result, "concurrent": m.concurrent}
                       for n, m in METHODS.items()}
    assert "scene.render" in methods and "render" not in methods
