"""Illumination on the wire: server.hello's tables are the server's, the schema agrees, options merge and refuse."""

from __future__ import annotations

import dataclasses

import pytest

from volserve.light.options import MODEL_INFO, MODELS, OUTPUTS, Illumination
from volserve.net import schemas
from volserve.render.options import OptionsError, RenderOptions
from volserve.render.scene import LIGHT_TYPES, Light


def _caps():
    from volserve.net.handlers.server import capabilities
    from volserve.net.limits import Limits

    class Services:
        limits = Limits()
        backend = None
    return capabilities(Services())


def test_hello_lists_models_outputs_and_light_types_from_the_server_tables():
    caps = _caps()
    assert caps["illumination_models"] == list(MODELS) and caps["outputs"] == list(OUTPUTS)
    assert caps["light_types"] == list(LIGHT_TYPES) == ["directional", "point", "spot", "area"]
    assert set(caps["illumination"]) == set(MODELS)
    fields = {f.name for f in dataclasses.fields(Illumination)} - {"model"}
    for model, info in caps["illumination"].items():
        assert info["description"] and set(info["uses"]) <= fields, model
    assert caps["limits"]["max_lights"] >= 8
    assert caps["defaults"]["render"]["illumination"] == Illumination().to_json()
    schemas.validator("server.json#/$defs/hello_result").validate({"protocol": "x", "server": "y", "capabilities": caps})


def test_schema_agrees_with_the_options():
    ill = schemas.schema_at("scene.json#/$defs/illumination")
    assert ill["properties"]["model"]["enum"] == list(MODELS)
    assert schemas.schema_at("scene.json#/$defs/render/properties/output")["enum"] == list(OUTPUTS)
    assert set(ill["properties"]) == {f.name for f in dataclasses.fields(Illumination)}
    light = schemas.schema_at("scene.json#/$defs/light")
    assert set(light["properties"]) == set(Light.__dataclass_fields__)
    assert "HALF aperture" in light["properties"]["cone_angle"]["description"]
    assert "HALF aperture" in light["properties"]["spot_angle"]["description"]
    # Every default the server fills in is valid by the schema.
    schemas.validator("scene.json#/$defs/render").validate(RenderOptions().to_json())


def test_illumination_merges_two_levels_deep_and_a_lit_model_turns_shading_on():
    r = RenderOptions().merged({"illumination": {"model": "extinction", "ao": {"radius": 5}}})
    assert r.shading and r.lighting == "extinction" and r.illumination.ao.radius == 5 and r.illumination.ao.shells == 3
    r = r.merged({"illumination": {"ao": {"shells": 7}}})
    assert (r.illumination.ao.radius, r.illumination.ao.shells) == (5, 7)
    assert r.merged({"shading": False}).lighting == "none"
    explicit = RenderOptions().merged({"shading": False, "illumination": {"model": "extinction"}})
    assert not explicit.shading and explicit.lighting == "none", "an explicit shading wins"
    assert RenderOptions.from_json(r.to_json()) == r


@pytest.mark.parametrize("patch,path", [
    ({"illumination": {"model": "global"}}, "/illumination/model"),
    ({"illumination": {"ao": {"radius": 0}}}, "/illumination/ao/radius"),
    ({"illumination": {"ao": {"enabled": 1}}}, "/illumination/ao/enabled"),
    ({"illumination": {"ao": {"depth": 1}}}, "/illumination/ao/depth"),
    ({"illumination": {"soft_shadows": {"samples_per_unit": 0}}}, "/illumination/soft_shadows/samples_per_unit"),
    ({"illumination": {"shadow_rays": {"samples_per_unit": 1e6}}}, "/illumination/shadow_rays/samples_per_unit"),
    ({"illumination": {"cache_scale": 0.01}}, "/illumination/cache_scale"),
    ({"illumination": {"bleeding": "yes"}}, "/illumination/bleeding"),
    ({"illumination": []}, "/illumination"),
    ({"output": "depth"}, "/output"),
    ({"compositing": "average", "output": "shadow"}, "/output"),
])
def test_bad_illumination_names_its_path(patch, path):
    with pytest.raises(OptionsError) as e:
        RenderOptions().merged(patch)
    assert e.value.path == path


def test_model_info_covers_every_model():
    assert tuple(MODEL_INFO) == MODELS
