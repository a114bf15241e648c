"""tf.thumbnail: a preset rendered small on an open volume, cached per (volume, preset, size, format)."""

from __future__ import annotations

import asyncio
import base64

import numpy as np
import pytest

from session_helpers import open_session

from volserve.net.errors import InvalidParams, UnknownId
from volserve.render.camera import framing_camera
from volserve.render.scene import Scene
from volserve.net.thumbnails import ThumbnailCache, Thumbnail, cache_of
from volserve.tf.presets import PRESETS


def test_render_once_then_served_from_the_cache_across_connections(tmp_path):
    (tmp_path / "data").mkdir()

    async def go():
        async with open_session(tmp_path / "data", tmp_path / "state") as a:
            async with open_session(tmp_path / "data", tmp_path / "state", services=a.services) as b:
                va = await a.call("volume.open", {"synthetic": {"kind": "sphere", "size": 16}})
                vb = await b.call("volume.open", {"synthetic": {"kind": "sphere", "size": 16}})
                first = await a.call("tf.thumbnail", {"volume": va["id"], "preset": "mip-grayscale", "format": "png"})
                again = await b.call("tf.thumbnail", {"volume": vb["id"], "preset": "mip-grayscale", "format": "png"})
                other = await a.call("tf.thumbnail", {"volume": va["id"], "preset": "ct-bone", "size": 48})
                renders = a.backend.engine.renders
                requests = a.backend.engine.scenes
                cache = cache_of(a.services)
                return first, again, other, renders, requests, cache.renders, cache.hits
    first, again, other, renders, scenes, cache_renders, hits = asyncio.run(go())
    png = base64.b64decode(first["data"])
    assert png.startswith(b"\x89PNG") and first["width"] == first["height"] == 96
    assert first["cached"] is False and again["cached"] is True and again["data"] == first["data"]
    assert other["width"] == 48 and other["cached"] is False
    assert renders == 2 and cache_renders == 2 and hits == 1
    assert scenes == {"thumbnail:mip-grayscale", "thumbnail:ct-bone"}


def test_thumbnail_scene_is_the_preset_at_step_one(tmp_path):
    (tmp_path / "data").mkdir()
    seen = []

    async def go():
        async with open_session(tmp_path / "data", tmp_path / "state") as s:
            engine = s.backend.engine
            real = engine.render
            engine.render = lambda req: (seen.append(req), real(req))[1]
            vol = await s.call("volume.open", {"synthetic": {"kind": "sphere", "size": 16}})
            await s.call("tf.thumbnail", {"volume": vol["id"], "preset": "shells-rainbow"})
            extent = s.session.volumes[vol["id"]].loaded.extent
            # What scene.create makes of the preset on this volume (handlers/scenes.py).
            return Scene.from_json({"preset": "shells-rainbow"}, default_camera=framing_camera(np.asarray(extent))).to_json()
    scene = asyncio.run(go())
    req = seen[0]
    assert req["scene"]["tf"] == scene["tf"]                                  # the preset's TF exactly
    assert req["scene"]["render"]["step"] == 1.0
    assert req["scene"]["render"]["compositing"] == PRESETS["shells-rainbow"].render["compositing"]
    d_thumb = sum(c * c for c in req["scene"]["camera"]["position"]) ** 0.5
    d_scene = sum(c * c for c in scene["camera"]["position"]) ** 0.5
    assert d_thumb == pytest.approx(0.72 * d_scene, rel=1e-6)                # framed closer than a new scene


def test_bad_thumbnail_requests(tmp_path):
    (tmp_path / "data").mkdir()

    async def go(s):
        vol = await s.call("volume.open", {"synthetic": {"kind": "sphere", "size": 16}})
        errs = []
        for params, exc in (({"volume": vol["id"], "preset": "no-such"}, InvalidParams),
                            ({"volume": "v-000000000000", "preset": "ct-bone"}, UnknownId),
                            ({"volume": vol["id"], "preset": "ct-bone", "size": 1000}, InvalidParams)):
            with pytest.raises(exc) as e:
                await s.call("tf.thumbnail", params)
            errs.append(e.value.data["path"])
        return errs

    async def main():
        async with open_session(tmp_path / "data", tmp_path / "state") as s:
            return await go(s)
    assert asyncio.run(main()) == ["/params/preset", "/params/volume", "/params/size"]


def test_the_cache_is_bounded_by_entries_and_bytes():
    c = ThumbnailCache(max_entries=3, max_bytes=25)
    for i in range(4):
        c.put((i,), Thumbnail({}, b"x" * 10))
    assert c.get((0,)) is None and c.get((1,)) is None and c.get((3,)) is not None   # 25 bytes hold two
    assert c.bytes == 20
