"""net/handlers/volumes.py: list, open, info, close, upload + chunks + commit — no socket."""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest

from gateway_helpers import make_data_dir
from session_helpers import open_session

from volserve.net import schemas
from volserve.net.errors import (BadVolume, FileNotFound, LimitExceeded, PathOutsideDataDir, UnknownId,
                                 UploadError)
from volserve.net.framing import pack_binary
from volserve.net.limits import Limits


def run(tmp_path, fn, **kw):
    data = tmp_path / "data"
    if not data.exists():
        make_data_dir(tmp_path)

    async def main():
        async with open_session(data, tmp_path / "state", **kw) as s:
            return await fn(s)
    return asyncio.run(main())


def test_open_describes_without_the_gateway_reading_voxels(tmp_path):
    async def go(s):
        opened = await s.call("volume.open", {"path": "tiny.npy"})
        info = await s.call("volume.info", {"id": opened["id"]})
        return opened, info
    opened, info = run(tmp_path, go)
    assert opened["info"] == info
    assert info["dims"] == [6, 5, 4] and info["dtype"] == "u1" and info["value_range"] == [0.0, 119.0]
    assert sum(info["histogram"]["bins"]) == 6 * 5 * 4


def test_two_sessions_share_one_description_and_the_last_close_frees_it(tmp_path):
    make_data_dir(tmp_path)

    async def go():
        async with open_session(tmp_path / "data", tmp_path / "state") as a:
            async with open_session(tmp_path / "data", tmp_path / "state", services=a.services) as b:
                va = await a.call("volume.open", {"path": "tiny.npy"})
                vb = await b.call("volume.open", {"path": "tiny.npy"})
                cache = a.services.volumes
                shared = len(cache)
                await a.call("volume.close", {"id": va["id"]})
                after_a = len(cache)
                await b.call("volume.close", {"id": vb["id"]})
                await asyncio.sleep(0)
                return va["id"] != vb["id"], shared, after_a, len(cache), a.backend.engine.described
    distinct, shared, after_a, after_b, described = asyncio.run(go())
    assert distinct and (shared, after_a, after_b) == (1, 1, 0)
    assert len(described) == 1                                  # described once, for both


def test_closing_a_volume_deletes_its_scenes(tmp_path):
    async def go(s):
        vid, sid = await s.sphere()
        await s.call("frames.subscribe", {"scene": sid, "width": 8, "height": 8})
        await s.call("volume.close", {"id": vid})
        with pytest.raises(UnknownId) as e:
            await s.call("scene.get", {"id": sid})
        with pytest.raises(UnknownId):
            await s.call("volume.info", {"id": vid})
        return e.value.data["path"], s.session.subscriptions
    path, subs = run(tmp_path, go)
    assert path == "/params/id" and subs == {}


@pytest.mark.parametrize("rel,exc,code", [
    ("escape/anything.nrrd", PathOutsideDataDir, -32003),
    ("no-such-volume.nrrd", FileNotFound, -32004),
    ("broken.nrrd", BadVolume, -32005),
])
def test_path_errors(tmp_path, rel, exc, code):
    async def go(s):
        with pytest.raises(exc) as e:
            await s.call("volume.open", {"path": rel})
        return e.value
    err = run(tmp_path, go)
    assert err.code == code and err.data["path"] == "/params/path"
    assert str(tmp_path) not in err.message                      # no server paths in messages


def test_upload_in_chunks_then_commit(tmp_path):
    data = (np.arange(8 * 6 * 5, dtype="<u2") * 7).reshape(5, 6, 8)

    async def go(s):
        up = await s.call("volume.upload", {"name": "scan", "dims": [8, 6, 5], "dtype": "u2"})
        raw = data.tobytes()
        assert up["bytes"] == len(raw)
        # chunk_bytes is the server's (1 MiB): the whole volume is one chunk; re-sent once
        for _ in range(2):
            await s.session.handle_binary(pack_binary({"type": "upload", "upload": up["upload"], "offset": 0}, raw))
        await s.session.handle_binary(pack_binary({"type": "upload", "upload": up["upload"], "offset": 64}, raw))
        errors = [json.loads(m) for m in s.out if isinstance(m, str)]
        opened = await s.call("volume.commit", {"upload": up["upload"]})
        with pytest.raises(UnknownId):                            # the upload id is spent
            await s.call("volume.commit", {"upload": up["upload"]})
        return opened, errors
    opened, errors = run(tmp_path, go)
    assert len(errors) == 1 and errors[0]["id"] is None and errors[0]["error"]["code"] == -32007
    assert errors[0]["error"]["data"]["path"] == "/offset"
    assert opened["info"]["name"] == "scan" and opened["info"]["dims"] == [8, 6, 5]
    assert opened["info"]["value_range"] == [0.0, float(data.max())]


def test_commit_says_what_is_missing(tmp_path):
    async def go(s):
        up = await s.call("volume.upload", {"name": "partial", "dims": [512, 512, 8], "dtype": "u1"})
        with pytest.raises(UploadError) as e:
            await s.call("volume.commit", {"upload": up["upload"]})
        return up, e.value
    up, err = run(tmp_path, go)
    assert err.data["missing"] == up["bytes"] // up["chunk_bytes"] and err.data["path"] == "/params/upload"


def test_volume_limits_count_uploads_in_progress(tmp_path):
    async def go(s):
        await s.call("volume.open", {"synthetic": {"kind": "ramp", "size": 8}})
        await s.call("volume.upload", {"name": "u", "dims": [4, 4, 4], "dtype": "u1"})
        with pytest.raises(LimitExceeded) as e:
            await s.call("volume.open", {"synthetic": {"kind": "ramp", "size": 8}})
        with pytest.raises(LimitExceeded) as big:
            await s.call("volume.upload", {"name": "big", "dims": [1024, 1024, 2], "dtype": "f4"})
        return e.value.data, big.value.data
    count, size = run(tmp_path, go, limits=Limits(max_volumes_per_connection=2, max_volume_bytes=1 << 20,
                                                  upload_chunk_bytes=1 << 16))
    assert count["limit"] == "max_volumes_per_connection"
    assert size["limit"] == "max_volume_bytes" and size["path"] == "/params/dims"


def test_list_names_datasets_and_synthetic_kinds(tmp_path):
    async def go(s):
        return await s.call("volume.list")
    listed = run(tmp_path, go)
    schemas.validator("volume.json#/$defs/list_result").validate(listed)
    assert "tiny.npy" in [d["path"] for d in listed["datasets"]]
    kinds = [k["kind"] for k in listed["synthetic"]]
    assert kinds == schemas.schema_at("volume.json#/$defs/synthetic_spec")["properties"]["kind"]["enum"]
