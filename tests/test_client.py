"""The Python client library against a fake-engine server: typed results, uploads, frames, errors, sync API."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from gateway_helpers import start_server

from volserve.net.limits import Limits
from volserve_client import (AsyncClient, Client, FileNotFound, Frame, InvalidParams, PathOutsideDataDir,
                             RpcError, UnknownId, UploadError)
from volserve_client.client import Hello, Scene, SceneVersion, TfSample, Volume, VolumeInfo

BG = [0.1, 0.2, 0.3, 0.4]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    # Small upload chunks so that uploads of a few hundred KiB exercise many chunks.
    srv = start_server(tmp_path_factory.mktemp("client"),
                       limits=Limits(upload_chunk_bytes=64 * 1024, max_message_bytes=1 << 20))
    yield srv
    srv.stop()


def run(coro):
    return asyncio.run(coro)


def test_typed_results(server):
    async def go():
        async with AsyncClient.connect(server.url) as c:
            hello = await c.hello()
            assert isinstance(hello, Hello) and hello.protocol == "1.0"
            assert hello.limits["upload_chunk_bytes"] == 64 * 1024
            assert hello.capabilities["gl"]["renderer"] == "fake"
            assert "sphere" in hello.capabilities["synthetic"]
            # typed views of the capabilities, read from them (no copies in the client)
            caps = hello.capabilities
            assert hello.synthetic == caps["synthetic"] and hello.compositing == caps["compositing"]
            assert hello.presets == caps["presets"] and hello.formats == caps["formats"]
            assert [r.name for r in hello.renderers] == [r if isinstance(r, str) else r["name"]
                                                         for r in caps["renderers"]]
            assert "raycast" in [r.name for r in hello.renderers]
            for r in hello.renderers:
                assert r.compositing and set(r.compositing) <= set(hello.compositing)
                assert hello.renderer(r.name) == r
            with pytest.raises(KeyError, match="no renderer"):
                hello.renderer("splat_sheet")
            assert hello.defaults == caps.get("defaults", {}) and hello.gl_renderer == "fake"
            listing = await c.list_volumes()
            assert "tiny.npy" in [d["path"] for d in listing.datasets]
            assert {"kind", "description", "params"} <= set(listing.synthetic[0])
            vol = await c.open_volume(path="tiny.npy")
            assert isinstance(vol, Volume) and isinstance(vol.info, VolumeInfo)
            assert (vol.info.dims, vol.info.dtype, vol.info.value_range) == ((6, 5, 4), "u1", (0.0, 119.0))
            h = vol.info.histogram
            assert len(h.bins) == 256 and sum(h.bins) == 120 and h.range == (0.0, 119.0)
            assert np.allclose(h.log, np.log10(1 + np.asarray(h.bins)), atol=1e-5)
            assert (await c.volume_info(vol)) == vol.info
            presets = await c.tf_presets()
            assert presets and all(p.name and "tf" not in p.tf for p in presets)
            scene = await c.create_scene(vol, render={"compositing": "mip"})
            assert isinstance(scene, Scene) and scene.scene["volume"] == vol.id
            assert set(scene.scene["camera"]) >= {"position", "target", "up", "fov"}
            v = await c.update_scene(scene, camera={"fov": 45})
            assert isinstance(v, SceneVersion) and v.changed == ["camera"] and v.version > scene.version
            again = await c.get_scene(scene)
            assert again.scene["camera"]["fov"] == 45 and again.scene["render"]["compositing"] == "mip" and again.scene["render"]["step"] == 0.5
            assert again.versions["camera"] == v.version and again.versions["render"] == scene.versions["render"]
            same = await c.update_scene(scene, camera={"fov": 45})      # no change: no new version
            assert same.changed == [] and same.version == v.version
            await c.delete_scene(scene)
            with pytest.raises(UnknownId):
                await c.get_scene(scene)
            await c.close_volume(vol)
    run(go())


def test_tf_sample_is_the_servers_tf(server):
    """tf.sample: the server evaluates the TF (basis function, colormap) over the domain; the client draws it."""
    async def go():
        async with AsyncClient.connect(server.url) as c:
            vol = await c.open_volume(path="tiny.npy")                      # values 0..119
            ramp = {"preset": "ramp-grayscale"}                            # opacity ramp over the upper 80%, grey
            s = await c.tf_sample(ramp, volume=vol, n=17)
            assert isinstance(s, TfSample) and s.n == 17 and s.domain == (0.0, 119.0)
            np.testing.assert_allclose(s.values, np.linspace(0, 119, 17), atol=1e-6)
            assert s.color.shape == (17, 3) and s.opacity.shape == (17,)
            assert np.allclose(s.color[:, 0], s.color[:, 1]) and np.allclose(s.color[:, 1], s.color[:, 2])
            assert s.opacity[0] == 0 and s.opacity[-1] > 0 and (np.diff(s.opacity) >= -1e-6).all()
            bare = await c.tf_sample(ramp)                                  # no volume, no tf.domain: [0, 1], n 256
            assert bare.domain == (0.0, 1.0) and bare.n == 256
            part = await c.tf_sample(ramp, volume=vol, n=5, domain=(0, 59.5))  # a window of the same TF
            np.testing.assert_allclose(part.opacity, s.opacity[:9:2], atol=1e-5)
            with pytest.raises(InvalidParams) as e:
                await c.tf_sample(ramp, n=1)
            assert e.value.path == "/params/n"
            # The second curve: factor 1 without one; the TF's gradient opacity, scene.update takes it.
            assert not s.gradient_enabled and (s.gradient_factor == 1).all()
            go = {**ramp, "gradient_opacity": {"points": [[0, 0], [10, 1]]}}
            g = await c.tf_sample(go, volume=vol, n=17)
            assert g.gradient_enabled and g.gradient_domain[0] == 0.0 and g.gradient_factor[0] == 0.0
            np.testing.assert_allclose(g.gradient_factor, np.clip(g.gradient_values / 10, 0, 1), atol=1e-6)
            sc = await c.create_scene(vol)
            await c.update_scene(sc, tf=go)
            assert (await c.get_scene(sc)).scene["tf"]["gradient_opacity"]["points"] == [[0.0, 0.0], [10.0, 1.0]]
    run(go())


@pytest.mark.parametrize("dtype", ["u1", ">u2", "<i2", "f4"])
def test_upload_round_trip(server, dtype):
    rng = np.random.default_rng(1)
    scale = 255 if dtype == "u1" else 1000
    arr = (rng.random((20, 30, 40)) * scale - (500 if "i" in dtype else 0)).astype(dtype)

    async def go():
        async with AsyncClient.connect(server.url) as c:
            vol = await c.upload_volume(arr, spacing=(1.0, 1.0, 2.5), name="noise")
            info = vol.info
            assert info.name == "noise" and info.dims == (40, 30, 20) and info.spacing == (1.0, 1.0, 2.5)
            assert info.dtype == np.dtype(dtype).newbyteorder("=").str.lstrip("<>|=")
            assert info.value_range == (float(arr.min()), float(arr.max()))
            assert sum(info.histogram.bins) == arr.size
            # the histogram is the server's, of the bytes it received: compare with numpy's
            ref, _ = np.histogram(arr, bins=256, range=info.value_range)
            assert info.histogram.bins == ref.tolist()
            scene = await c.create_scene(vol)
            assert (await c.render(scene, 8, 8)).width == 8
    run(go())


def test_upload_errors(server):
    async def go():
        async with AsyncClient.connect(server.url) as c:
            up = await c.call("volume.upload", {"name": "x", "dims": [64, 64, 32], "dtype": "u1"})
            assert up["bytes"] == 64 * 64 * 32 and up["chunk_bytes"] == 64 * 1024
            from volserve_proto.framing import pack_binary
            await c._ws.send(pack_binary({"type": "upload", "upload": up["upload"], "offset": 0}, bytes(64 * 1024)))
            # a chunk at an offset that is not a multiple of chunk_bytes: refused at once (id null)
            await c._ws.send(pack_binary({"type": "upload", "upload": up["upload"], "offset": 10}, b"abc"))
            err = await asyncio.wait_for(c.orphans.get(), 5)
            assert err["id"] is None and err["error"]["code"] == UploadError.code
            await c._ws.send(b"\x00\x00")                        # garbage binary: a parse error
            err = await asyncio.wait_for(c.orphans.get(), 5)
            assert err["error"]["code"] == -32700
            with pytest.raises(UploadError, match="1 of 2 chunks missing"):
                await c.call("volume.commit", {"upload": up["upload"]})
            await c._ws.send(pack_binary({"type": "upload", "upload": up["upload"], "offset": 64 * 1024},
                                         bytes(range(256)) * 256))
            vol = await c.call("volume.commit", {"upload": up["upload"]})
            assert vol["info"]["value_range"] == [0.0, 255.0]
            with pytest.raises(UnknownId):                       # committed: the upload id is spent
                await c.call("volume.commit", {"upload": up["upload"]})
    run(go())


def test_render_frames_decode_to_the_scene(server):
    async def go():
        async with AsyncClient.connect(server.url) as c:
            vol = await c.open_volume(synthetic={"kind": "sphere", "size": 16})
            scene = await c.create_scene(vol, render={"background": BG})
            raw = await c.render(scene, 12, 7)
            assert isinstance(raw, Frame) and raw.format == "raw" and raw.result["bytes"] == len(raw.data)
            img = raw.array()
            assert img.shape == (7, 12, 4) and img.dtype == np.float32
            assert np.allclose(img, BG)
            assert raw.version == scene.version and raw.quality == "still"
            png = await c.render(scene, 5, 3, format="png")
            decoded = png.array()
            assert decoded.shape == (3, 5, 4)
            assert np.allclose(decoded, np.floor(np.asarray(BG, np.float32) * 255 + 0.5) / 255, atol=1e-6)  # fake: 8-bit PNG
    run(go())


def test_subscription_iterates_and_auto_acks(server):
    async def go():
        async with AsyncClient.connect(server.url) as c:
            vol = await c.open_volume(synthetic={"kind": "sphere", "size": 16})
            scene = await c.create_scene(vol)
            async with await c.subscribe(scene, 16, 16, "raw") as frames:
                seen = []
                async for f in frames:
                    seen.append(f)
                    if len(seen) == 5:
                        break
                    # a change per frame; far apart, so every one is a still
                    await asyncio.sleep(0.3)
                    await c.update_scene(scene, render={"background": [0.0, 0.0, len(seen) / 10, 1.0]})
                versions = [f.version for f in seen]
                assert versions == sorted(versions) and len(set(versions)) == 5   # acked: no window stall
                assert seen[-1].array()[0, 0, 2] == pytest.approx(0.4)
                assert all(f.subscription == frames.id for f in seen)
            with pytest.raises(UnknownId):                       # closed by the context manager
                await c.call("frames.ack", {"subscription": frames.id, "seq": 1})
    run(go())


def test_errors_are_the_servers_classes(server):
    async def go():
        async with AsyncClient.connect(server.url) as c, AsyncClient.connect(server.url, validate=False) as raw:
            assert c.validate and not raw.validate    # default: validate where jsonschema + proto/ exist
            vol = await c.open_volume(synthetic={"kind": "sphere", "size": 16})
            scene = await c.create_scene(vol)
            with pytest.raises(InvalidParams) as local:           # caught before sending
                await c.update_scene(scene, camera={"fov": 0})
            vol2 = await raw.open_volume(synthetic={"kind": "sphere", "size": 16})
            scene2 = await raw.create_scene(vol2)
            with pytest.raises(InvalidParams) as remote:          # the same check, on the server
                await raw.update_scene(scene2, camera={"fov": 0})
            assert local.value.path == remote.value.path == "/params/camera/fov"
            with pytest.raises(PathOutsideDataDir):
                await c.open_volume(path="../x.nrrd")
            with pytest.raises(FileNotFound):
                await c.open_volume(path="nothing-here.nrrd")
            with pytest.raises(UnknownId) as e:
                await c.render("s-nope", 8, 8)
            assert isinstance(e.value, RpcError) and e.value.code == -32001
            with pytest.raises(ValueError):
                await c.open_volume()
    run(go())


def test_sync_client(server):
    with Client(server.url) as c:
        assert c.hello().protocol == "1.0"
        vol = c.upload_volume(np.linspace(0, 1, 4 * 5 * 6, dtype=np.float64).reshape(4, 5, 6))
        assert vol.info.dtype == "f4" and vol.info.dims == (6, 5, 4)
        scene = c.create_scene(vol, render={"background": BG})
        assert np.allclose(c.render(scene, 4, 4).array(), BG)
        with c.subscribe(scene, 8, 8, "raw") as frames:
            first = frames.next(5)
            assert first.width == 8
            v = c.update_scene(scene, camera={"fov": 20})
            f = frames.next(5)
            while f.version != v.version:
                f = frames.next(5)
        with pytest.raises(UnknownId):
            c.get_scene("s-missing")
