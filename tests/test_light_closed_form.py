"""The illumination models against closed forms, through the protocol (a Session on the real GL engine).

A homogeneous medium filling the volume, lit along -z from the face the camera looks at (orthographic,
rays along the light): every sample at depth d has the shadow factor exp(-tau d), so with extinction
compositing the frame's rgb / alpha is (1 + exp(-tau Z)) / 2 (Z the depth of the volume) — for every
cone angle whose cone stays inside the medium, and for hard shadow rays alike. This is the test that
an implementation returning a cuboid's *mean* extinction instead of its optical depth, or reading the
cone angle as a full aperture where the cone leaves the medium, fails.
"""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest
from session_helpers import open_session

from fake_engine import InlineBackend
from volserve.net.framing import unpack_binary
from volserve_proto.errors import RpcError

SIZE = 40                      # voxels per axis: the box is [-1, 1]^3, D0 = 2 / 39
ALPHA = 0.08                   # TF opacity per reference step: tau D0 = -ln(1 - ALPHA)
TF = {"points": [{"x": 0.0, "rgba": [1, 1, 1, ALPHA]}, {"x": 2.0, "rgba": [1, 1, 1, ALPHA]}], "domain": [0.0, 2.0]}
CAMERA = {"position": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "projection": "orthographic", "height": 2.2}
SUN = {"id": "sun", "type": "directional", "space": "world", "direction": [0, 0, -1], "shadows": True}


def run(tmp_path, fn, limits=None):
    """``fn(session)`` on a Session whose backend is the real GL engine, in process (no socket, no worker)."""
    from volserve.net.bus import Bus
    from volserve.net.limits import Limits
    from volserve.net.scheduler import FrameScheduler
    from volserve.net.session import Services
    from volserve.render.engine import Engine
    (tmp_path / "data").mkdir(exist_ok=True)

    async def main():
        backend = InlineBackend(Engine())
        scheduler = FrameScheduler(backend.render)
        scheduler.start()
        services = Services(limits=limits or Limits(), data_dir=tmp_path / "data", state_dir=tmp_path / "state",
                            backend=backend, scheduler=scheduler, check_results=True, bus=Bus())
        try:
            async with open_session(tmp_path / "data", tmp_path / "state", services=services) as s:
                return await fn(s)
        finally:
            await scheduler.stop()
    return asyncio.run(main())


async def render(s, sid: str, size: int = 48) -> np.ndarray:
    await s.call("scene.render", {"scene": sid, "width": size, "height": size, "format": "raw"})
    header, payload = unpack_binary([m for m in s.out if isinstance(m, bytes)][-1])
    return np.frombuffer(payload, dtype=np.float32).reshape(header["height"], header["width"], 4)


def _pixel_x(size: int) -> np.ndarray:
    """World x (and y) of pixel centres for the orthographic camera above."""
    return (2.0 * (np.arange(size) + 0.5) / size - 1.0) * CAMERA["height"] / 2.0


@pytest.mark.parametrize("model,cone", [("extinction", 0.0), ("extinction", 2.0), ("extinction", 5.0),
                                        ("extinction", 10.0), ("extinction", 15.0), ("phong_shadows", 0.0)])
def test_homogeneous_shadow_is_exp_of_optical_depth_for_every_cone_inside(tmp_path, model, cone):
    async def go(s):
        vol = await s.call("volume.open", {"synthetic": {"kind": "slab", "size": SIZE, "thickness": 3.0}})
        sc = await s.call("scene.create", {
            "volume": vol["id"], "camera": CAMERA, "tf": TF, "lights": [{**SUN, "cone_angle": cone}],
            "render": {"jitter": False, "step": 0.25, "ert": 0.0, "illumination": {
                "model": model, "cache_scale": 1.0, "soft_shadows": {"samples_per_unit": 50, "growth": 0.1}},
                "output": "shadow"}})
        assert sc["scene"]["render"]["shading"] is True
        return await render(s, sc["id"])
    img = run(tmp_path, go)
    d0 = 2.0 / (SIZE - 1)
    tau = -math.log1p(-ALPHA) / d0                 # per world unit
    expected = (1.0 + math.exp(-tau * 2.0)) / 2.0
    # The ray caster's midpoint samples see the factor at each segment's middle; over segments of
    # length h the composited mean is the integral's divided by cosh(tau h / 2) (here 1 - 5e-5).
    discrete = expected / math.cosh(tau * 0.25 * d0 / 2.0)
    # Pixels whose every sample's cone stays inside the medium: |x|, |y| below 1 - Z tan(cone) - 3 cells.
    reach = 1.0 - 2.0 * math.tan(math.radians(cone)) - 3 * d0
    xs = _pixel_x(img.shape[1])
    inside = (np.abs(xs)[None, :] < reach) & (np.abs(xs)[:, None] < reach)
    assert inside.sum() > 100
    mean = img[..., 0] / np.maximum(img[..., 3], 1e-30)
    err = float(np.abs(mean[inside] - discrete).max())
    print(f"{model} cone {cone}: max |factor - closed form| {err:.2e}")
    assert err < 1e-5, (model, cone)
    assert np.abs(img[..., 3][inside] - (1 - math.exp(-tau * 2.0))).max() < 1e-4
    # The trap: each cuboid's mean tau without its length would give no attenuation at all here.
    assert expected < 0.9


#: Keep z <= -1 + 2 * 20/39 (a cache-cell boundary at cache_scale 1): the half nearer the light is cut away.
KEEP_Z = -1.0 + 2.0 * 20 / 39


@pytest.mark.parametrize("model,cone", [("extinction", 0.0), ("extinction", 5.0), ("phong_shadows", 0.0)])
@pytest.mark.parametrize("cut", ["crop", "clip_plane"])
def test_what_crop_and_clip_planes_cut_away_casts_no_shadow(tmp_path, model, cone, cut):
    """The medium's half between the light and the kept half is cut away: the light enters the kept
    medium at its cut face, so the factor at depth d below it is exp(-tau d) — not exp(-tau (d + the
    cut-away depth)), what a light cache built from the uncut volume gives (about 3x darker here)."""
    render_opts = {"jitter": False, "step": 0.25, "ert": 0.0, "output": "shadow", "illumination": {
        "model": model, "cache_scale": 1.0, "soft_shadows": {"samples_per_unit": 50, "growth": 0.1}}}
    if cut == "crop":
        render_opts["crop"] = {"min": [0, 0, 0], "max": [1, 1, (KEEP_Z + 1) / 2]}
    else:
        render_opts["clip_planes"] = [[0, 0, -1, KEEP_Z]]     # keep -z + KEEP_Z >= 0

    async def go(s):
        vol = await s.call("volume.open", {"synthetic": {"kind": "slab", "size": SIZE, "thickness": 3.0}})
        sc = await s.call("scene.create", {"volume": vol["id"], "camera": CAMERA, "tf": TF,
                                           "lights": [{**SUN, "cone_angle": cone}], "render": render_opts})
        return await render(s, sc["id"])
    img = run(tmp_path, go)
    d0 = 2.0 / (SIZE - 1)
    tau = -math.log1p(-ALPHA) / d0
    depth = KEEP_Z + 1.0                            # the kept medium along the rays
    expected = (1.0 + math.exp(-tau * depth)) / 2.0 / math.cosh(tau * 0.25 * d0 / 2.0)
    uncut = expected * math.exp(-tau * (1.0 - KEEP_Z))
    reach = 1.0 - 2.0 * math.tan(math.radians(cone)) - 3 * d0
    xs = _pixel_x(img.shape[1])
    inside = (np.abs(xs)[None, :] < reach) & (np.abs(xs)[:, None] < reach)
    mean = img[..., 0] / np.maximum(img[..., 3], 1e-30)
    err = float(np.abs(mean[inside] - expected).max())
    print(f"{model} cone {cone} {cut}: max |factor - closed form| {err:.2e} (uncut would be {expected - uncut:.3f} off)")
    assert err < 1e-4, (model, cone, cut, err)
    assert expected - uncut > 0.2
    assert np.abs(img[..., 3][inside] - (1 - math.exp(-tau * depth))).max() < 1e-4


def test_a_wide_cone_that_leaves_the_medium_is_lighter_near_its_edges(tmp_path):
    """The closed form holds only while the cone stays inside: outside the box is empty space."""
    async def go(s):
        vol = await s.call("volume.open", {"synthetic": {"kind": "slab", "size": SIZE, "thickness": 3.0}})
        sc = await s.call("scene.create", {
            "volume": vol["id"], "camera": CAMERA, "tf": TF, "lights": [{**SUN, "cone_angle": 40.0}],
            "render": {"jitter": False, "step": 0.5, "illumination": {"model": "extinction", "cache_scale": 1.0},
                       "output": "shadow"}})
        return await render(s, sc["id"])
    img = run(tmp_path, go)
    mean = img[..., 0] / np.maximum(img[..., 3], 1e-9)
    centre, edge = mean[24, 24], mean[24, 2]
    assert edge > centre + 0.02


def test_eight_lights_one_inside_stay_finite_and_a_ninth_is_a_limit(tmp_path):
    lights = [
        {"type": "point", "space": "world", "position": [0, 0, 0], "shadows": True, "cone_angle": 10},     # inside
        {"type": "spot", "space": "world", "position": [0.2, 0.1, -0.3], "direction": [0, 1, 0], "shadows": True},
        {"type": "area", "space": "world", "position": [0, 0, 1.5], "edge_u": [0.5, 0, 0], "edge_v": [0, 0.5, 0],
         "shadows": True},
        {"type": "directional", "space": "world", "direction": [0, 0, -1], "shadows": True},
        {"type": "directional", "space": "camera", "direction": [0.3, -0.5, -1], "shadows": True},
        {"type": "point", "space": "camera", "position": [0.5, 0.5, 0], "shadows": True, "color": [1, 0, 0]},
        {"type": "spot", "space": "camera", "position": [0, 0, 0], "spot_falloff": 0.0, "shadows": True},
        {"type": "point", "space": "world", "position": [1.0, 1.0, 1.0], "shadows": True},   # on a corner
    ]

    async def go(s):
        vol = await s.call("volume.open", {"synthetic": {"kind": "phantom", "size": 32}})
        sc = await s.call("scene.create", {"volume": vol["id"], "lights": lights, "render": {
            "illumination": {"model": "extinction", "bleeding": True}}})
        imgs = [await render(s, sc["id"], 32)]
        await s.call("scene.update", {"id": sc["id"], "render": {"illumination": {"model": "phong_shadows",
                                                                                "shadow_rays": {"samples_per_unit": 60}}}})
        imgs.append(await render(s, sc["id"], 32))
        with pytest.raises(RpcError) as e:
            await s.call("scene.update", {"id": sc["id"], "lights": lights + [{"type": "point", "position": [0, 0, 0]}]})
        return imgs, e.value
    imgs, err = run(tmp_path, go)
    for img in imgs:
        assert np.isfinite(img).all() and img.min() >= 0.0 and img[..., 3].max() > 0.1
    assert err.code == -32002 and err.data["path"] == "/params/lights"


def test_more_shadowed_lights_than_caches_are_refused_with_their_path(tmp_path):
    from volserve.net.limits import Limits

    async def go(s):
        vol = await s.call("volume.open", {"synthetic": {"kind": "sphere", "size": 16}})
        with pytest.raises(RpcError) as e:
            await s.call("scene.create", {"volume": vol["id"], "lights": [{"type": "directional", "shadows": True}] * 9})
        return e.value
    err = run(tmp_path, go, Limits(max_lights=12))
    assert err.code == -32602 and err.data["path"] == "/params/lights/8/shadows"
