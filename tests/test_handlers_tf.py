"""net/handlers/tf.py: tf.presets and tf.sample — the server's TF model, evaluated without voxels."""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest

from session_helpers import open_session

from volserve.net.errors import InvalidParams, UnknownId
from volserve.tf import PRESETS, TransferFunction


def run(tmp_path, fn):
    (tmp_path / "data").mkdir(exist_ok=True)

    async def main():
        async with open_session(tmp_path / "data", tmp_path / "state") as s:
            return await fn(s)
    return asyncio.run(main())


def test_presets_list_every_preset_normalised(tmp_path):
    presets = run(tmp_path, lambda s: s.call("tf.presets"))["presets"]
    assert [p["name"] for p in presets] == list(PRESETS)
    for p in presets:
        assert TransferFunction.from_json(p["tf"]).to_json() == p["tf"]


def test_sample_is_the_tf_the_renderer_uses(tmp_path):
    tf = {"basis": {"kind": "gaussian", "mu": 0.4, "sigma": 0.15}, "colormap": "viridis", "opacity_scale": 1.5}

    async def go(s):
        vid = (await s.call("volume.open", {"synthetic": {"kind": "sphere", "size": 16}}))["id"]
        info = await s.call("volume.info", {"id": vid})
        renders = s.backend.engine.renders
        described = list(s.backend.engine.described)
        got = await s.call("tf.sample", {"tf": tf, "volume": vid, "n": 64})
        # no voxel access: neither a render nor another description happened
        assert s.backend.engine.renders == renders and s.backend.engine.described == described
        return info, got
    info, got = run(tmp_path, go)
    lo, hi = info["value_range"]
    assert got["domain"] == [lo, hi] and got["n"] == 64 and len(got["values"]) == 64
    model = TransferFunction.from_json(tf).resolved((lo, hi))
    lut = model.lut(64)                                          # entry i at lo + i (hi - lo) / 63
    np.testing.assert_allclose(got["values"], np.linspace(lo, hi, 64), atol=1e-6)
    np.testing.assert_allclose(got["color"], lut[:, :3], atol=2e-6)
    np.testing.assert_allclose(got["opacity"], lut[:, 3], atol=2e-6)
    assert max(got["opacity"]) == 1.0                             # opacity_scale applied, then clamped


def test_sample_domains(tmp_path):
    points = {"points": [{"x": 10, "rgba": [1, 0, 0, 0]}, {"x": 20, "rgba": [0, 0, 1, 0.5]}]}

    async def go(s):
        default = await s.call("tf.sample", {"tf": {"preset": "ramp-grayscale"}, "n": 5})
        own = await s.call("tf.sample", {"tf": {**points, "domain": [10, 20]}, "n": 3})
        wider = await s.call("tf.sample", {"tf": points, "domain": [0, 30], "n": 4})
        return default, own, wider
    default, own, wider = run(tmp_path, go)
    assert default["domain"] == [0.0, 1.0] and default["values"] == [0.0, 0.25, 0.5, 0.75, 1.0]
    ramp = PRESETS["ramp-grayscale"].tf["basis"]                  # a = 0.2: transparent below 20 %
    assert default["opacity"][0] == 0.0 and default["opacity"][1] == pytest.approx((0.25 - ramp["a"]) * ramp["m"])
    assert own["values"] == [10.0, 15.0, 20.0]
    assert own["color"][1] == [0.5, 0.0, 0.5] and own["opacity"] == [0.0, 0.25, 0.5]
    assert wider["values"] == [0.0, 10.0, 20.0, 30.0]
    assert wider["opacity"] == [0.0, 0.0, 0.5, 0.5]               # constant beyond the end points


def test_sample_errors_point_at_the_field(tmp_path):
    async def go(s):
        out = {}
        for params in ({"tf": {"preset": "nope"}}, {"tf": {"basis": {"kind": "ramp", "a": 0.5, "b": 0.2}}},
                       {"tf": {"preset": "ramp-grayscale"}, "domain": [1, 1]},
                       {"tf": {"preset": "ramp-grayscale", "domain": [-1e308, 1e308]}}):
            with pytest.raises(InvalidParams) as e:
                await s.call("tf.sample", params)
            out[e.value.data["path"]] = e.value.code
        with pytest.raises(UnknownId) as e:
            await s.call("tf.sample", {"tf": {"preset": "ramp-grayscale"}, "volume": "v-gone"})
        out[e.value.data["path"]] = e.value.code
        return out
    assert run(tmp_path, go) == {"/params/tf/preset": -32602, "/params/tf/basis/b": -32602,
                                 "/params/domain": -32602, "/params/tf/domain": -32602, "/params/volume": -32001}


def test_a_result_the_wire_cannot_carry_is_answered_as_an_internal_error(tmp_path):
    """Safety net: a handler bug producing NaN gets -32603 with an error id, not a dead request."""
    from volserve.net.handlers import METHODS

    async def go(s):
        spec = METHODS["tf.presets"]
        original = spec.handler

        async def nan(session, params):
            return {"presets": [{"name": "x", "description": "x", "tf": {"opacity_scale": float("nan")}}]}
        object.__setattr__(spec, "handler", nan)
        try:
            s.out.clear()
            await s.session.handle_text('{"jsonrpc":"2.0","id":5,"method":"tf.presets"}')
        finally:
            object.__setattr__(spec, "handler", original)
        return [json.loads(m) for m in s.out]
    replies = run(tmp_path, go)
    assert len(replies) == 1 and replies[0]["id"] == 5 and replies[0]["error"]["code"] == -32603
