"""volume.upload {files}: files the worker parses with the readers of volume.open — no socket.

Each format the page offers goes up as bytes and comes back as the same voxels; chunks may
span files; limits and the per-connection quota refuse before any byte is sent; cancel drops
an upload in progress (and its files) and stops a commit or a volume.open while the worker
reads; a file the reader refuses names the file, never the server's folders.
"""

from __future__ import annotations

import asyncio
import io
from pathlib import Path

import nibabel
import nrrd
import numpy as np
import pytest

from fake_engine import FakeEngine, InlineBackend
from session_helpers import open_session
from test_readers import write_dicom_series

from volserve.net.errors import Cancelled, InvalidParams, LimitExceeded, UnknownId, UploadError
from volserve.net.framing import pack_binary
from volserve.net.limits import Limits
from volserve.net.scheduler import FrameScheduler
from volserve.net.session import Services

# (Z, Y, X) with distinct sizes and position-coded values: a transposed read cannot pass.
DATA = (np.arange(5 * 6 * 7, dtype=np.uint16).reshape(5, 6, 7) * 3)


def run(tmp_path, fn, **kw):
    (tmp_path / "data").mkdir(exist_ok=True)

    async def main():
        async with open_session(tmp_path / "data", tmp_path / "state", **kw) as s:
            return await fn(s)
    return asyncio.run(main())


async def send(s, files: list[tuple[str, bytes]], **params) -> dict:
    """volume.upload {files}, every chunk of the files' concatenation, volume.commit: the opened volume."""
    up = await s.call("volume.upload", {"name": params.pop("name", "scan"),
                                        "files": [{"name": n, "bytes": len(b)} for n, b in files], **params})
    stream = b"".join(b for _, b in files)
    assert up["bytes"] == len(stream)
    chunk = up["chunk_bytes"]
    for offset in range(0, len(stream), chunk):
        await s.session.handle_binary(pack_binary({"type": "upload", "upload": up["upload"], "offset": offset},
                                                  stream[offset:offset + chunk]))
    errors = [m for m in s.out if isinstance(m, str) and '"error"' in m]
    assert not errors, errors
    return await s.call("volume.commit", {"upload": up["upload"]})


def nrrd_bytes(tmp_path: Path, data: np.ndarray, spacing=(0.5, 0.75, 2.0)) -> bytes:
    path = tmp_path / "in.nrrd"
    nrrd.write(str(path), data.transpose(2, 1, 0), {"spacings": list(spacing), "encoding": "gzip"})
    return path.read_bytes()


def npy_bytes(data: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, data)
    return buf.getvalue()


def voxels(s, opened: dict) -> np.ndarray:
    """The voxels the worker loaded for the opened volume (the fake engine reads the same spec)."""
    from fake_engine import load_volume
    vol = s.session.volumes[opened["id"]]
    return load_volume(vol.spec).data


@pytest.mark.parametrize("fmt", ["nrrd", "nifti", "npy", "raw-form", "raw-named"])
def test_single_files_round_trip(tmp_path, fmt):
    async def go(s):
        if fmt == "nrrd":
            opened = await send(s, [("head.nrrd", nrrd_bytes(tmp_path, DATA))])
            spacing = [0.5, 0.75, 2.0]
        elif fmt == "nifti":
            img = nibabel.Nifti1Image(DATA.transpose(2, 1, 0), np.diag([0.5, 0.75, 2.0, 1.0]))
            img.header.set_zooms((0.5, 0.75, 2.0))
            path = tmp_path / "in.nii.gz"
            nibabel.save(img, str(path))
            opened = await send(s, [("brain.nii.gz", path.read_bytes())])
            spacing = [0.5, 0.75, 2.0]
        elif fmt == "npy":
            opened = await send(s, [("stack.npy", npy_bytes(DATA))], spacing=[1.0, 1.0, 3.0])
            spacing = [1.0, 1.0, 3.0]
        elif fmt == "raw-form":
            opened = await send(s, [("scan.bin", b"HEAD" + DATA.astype(">u2").tobytes())],
                                raw={"dims": [7, 6, 5], "dtype": "u2", "endian": "big", "offset": 4},
                                spacing=[1, 2, 3])
            spacing = [1.0, 2.0, 3.0]
        else:
            opened = await send(s, [("vol_7x6x5_uint16.raw", DATA.astype("<u2").tobytes())])
            spacing = [1.0, 1.0, 1.0]
        return opened, voxels(s, opened), spacing
    opened, got, spacing = run(tmp_path, go)
    info = opened["info"]
    assert info["dims"] == [7, 6, 5] and info["spacing"] == pytest.approx(spacing)
    assert info["value_range"] == [0.0, float(DATA.max())]
    np.testing.assert_array_equal(got, DATA)


def test_dicom_folder_and_chunks_spanning_files(tmp_path):
    """A DICOM series as one folder upload; 1 KiB chunks straddle the slice files' borders."""
    write_dicom_series(tmp_path / "series", DATA)
    files = [(f"series/{p.name}", p.read_bytes()) for p in sorted((tmp_path / "series").iterdir())]

    async def go(s):
        opened = await send(s, files)
        stored = sorted(p.name for p in Path(s.session.volumes[opened["id"]].spec["path"]).iterdir())
        return opened, voxels(s, opened), stored

    opened, got, stored = run(tmp_path, go, limits=Limits(upload_chunk_bytes=1024, max_message_bytes=1 << 20))
    assert sum(len(b) for _, b in files) > 3 * 1024
    assert opened["info"]["dims"] == [7, 6, 5] and opened["info"]["name"] == "scan"
    np.testing.assert_array_equal(got, DATA)
    assert stored == sorted(n.split("/")[1] for n, _ in files)  # stored side by side, folders dropped


def test_uploaded_volume_renders_and_its_files_go_with_it(tmp_path):
    async def go(s):
        opened = await send(s, [("head.nrrd", nrrd_bytes(tmp_path, DATA))])
        sc = await s.call("scene.create", {"volume": opened["id"]})
        shot = await s.call("scene.render", {"scene": sc["id"], "width": 32, "height": 24, "format": "png"})
        folder = Path(s.session.volumes[opened["id"]].spec["path"]).parent
        existed = folder.is_dir()
        await s.call("volume.close", {"id": opened["id"]})
        for _ in range(50):
            await asyncio.sleep(0.01)
        return shot, existed, folder.exists()
    shot, existed, exists_after = run(tmp_path, go)
    assert shot["width"] == 32 and shot["bytes"] > 0
    assert existed and not exists_after


def test_uploads_belong_to_their_connection(tmp_path):
    (tmp_path / "data").mkdir()

    async def go():
        async with open_session(tmp_path / "data", tmp_path / "state") as a:
            async with open_session(tmp_path / "data", tmp_path / "state", services=a.services) as b:
                opened = await send(a, [("head.nrrd", nrrd_bytes(tmp_path, DATA))])
                up = await a.call("volume.upload", {"name": "x", "files": [{"name": "a.npy", "bytes": 10}]})
                with pytest.raises(UnknownId):
                    await b.call("volume.info", {"id": opened["id"]})
                with pytest.raises(UnknownId):
                    await b.call("volume.cancel", {"upload": up["upload"]})
                with pytest.raises(UnknownId):
                    await b.call("volume.commit", {"upload": up["upload"]})
                listed = await b.call("volume.list", {})
                return listed
    listed = asyncio.run(go())
    assert listed["datasets"] == []


@pytest.mark.parametrize("files,extra,path,reason", [
    ([("a.npy", 8), ("sub/a.npy", 8)], {}, "/params/files/1/name", "duplicate name"),
    ([("slice.dcm", 8)], {}, "/params/files/0/name", "single slice"),
    ([("photo.png", 8)], {}, "/params/files/0/name", "single slice"),
    ([("notes.docx", 8)], {}, "/params/files/0/name", "format"),
    ([("a.raw", 8), ("b.raw", 8)], {"raw": {"dims": [2, 2, 2], "dtype": "u1"}}, "/params/raw", "upload form"),
    ([("a.raw", 8)], {"endian": "big"}, "/params/endian", "upload form"),
])
def test_bad_file_uploads_are_refused_before_any_byte(tmp_path, files, extra, path, reason):
    async def go(s):
        with pytest.raises(InvalidParams) as e:
            await s.call("volume.upload", {"name": "x", "files": [{"name": n, "bytes": b} for n, b in files], **extra})
        return e.value, s.session.uploads, list((tmp_path / "state").rglob("*"))
    err, uploads, stored = run(tmp_path, go)
    assert err.data["path"] == path and err.data["reason"] == reason
    assert uploads == {} and [p for p in stored if p.is_file()] == []


def test_size_limits_and_the_per_connection_quota(tmp_path):
    lim = Limits(max_volume_bytes=1000, max_upload_files=3, max_upload_bytes_per_connection=2500)

    async def go(s):
        errs = {}
        with pytest.raises(LimitExceeded) as e:   # more than twice max_volume_bytes in files
            await s.call("volume.upload", {"name": "x", "files": [{"name": "a.nrrd", "bytes": 2001}]})
        errs["bytes"] = e.value.data
        with pytest.raises(LimitExceeded) as e:
            await s.call("volume.upload", {"name": "x", "files": [{"name": f"{i}.dcm", "bytes": 1} for i in range(4)]})
        errs["files"] = e.value.data
        await s.call("volume.upload", {"name": "x", "files": [{"name": "a.nrrd", "bytes": 2000}]})
        with pytest.raises(LimitExceeded) as e:   # 2000 held + 600 > 2500
            await s.call("volume.upload", {"name": "y", "files": [{"name": "b.nrrd", "bytes": 600}]})
        errs["quota"] = e.value.data
        ok = await s.call("volume.upload", {"name": "z", "files": [{"name": "c.nrrd", "bytes": 500}]})
        return errs, ok
    errs, ok = run(tmp_path, go, limits=lim)
    assert errs["bytes"] == {"limit": "max_volume_bytes", "value": 2001, "max": 1000, "path": "/params/files"}
    assert errs["files"] == {"limit": "max_upload_files", "value": 4, "max": 3, "path": "/params/files"}
    assert errs["quota"] == {"limit": "max_upload_bytes_per_connection", "value": 2600, "max": 2500,
                             "path": "/params/files"}
    assert ok["bytes"] == 500


def test_committed_uploads_count_against_the_quota_until_closed(tmp_path):
    payload = nrrd_bytes(tmp_path, DATA)
    lim = Limits(max_upload_bytes_per_connection=len(payload) + 10)

    async def go(s):
        opened = await send(s, [("head.nrrd", payload)])
        with pytest.raises(LimitExceeded):
            await s.call("volume.upload", {"name": "y", "files": [{"name": "b.nrrd", "bytes": 11}]})
        await s.call("volume.close", {"id": opened["id"]})
        return await s.call("volume.upload", {"name": "y", "files": [{"name": "b.nrrd", "bytes": 11}]})
    assert run(tmp_path, go, limits=lim)["bytes"] == 11


def test_a_file_the_reader_refuses_names_the_file_not_the_server_folders(tmp_path):
    async def go(s):
        with pytest.raises(UploadError) as e:
            await send(s, [("broken.nrrd", b"NRRD0004\nthis is not a header\n\x00garbage")])
        await asyncio.sleep(0.05)
        return e.value, [p for p in (tmp_path / "state").rglob("*") if p.is_file()], s.session.uploads
    err, left, uploads = run(tmp_path, go)
    assert "broken.nrrd" in err.message and str(tmp_path) not in err.message
    assert err.data["path"] == "/params/upload"
    assert left == [] and uploads == {}


def test_cancel_an_upload_in_progress_drops_it_and_its_files(tmp_path):
    async def go(s):
        up = await s.call("volume.upload", {"name": "big", "files": [{"name": "a.npy", "bytes": 3000}]})
        await s.session.handle_binary(pack_binary({"type": "upload", "upload": up["upload"], "offset": 0}, b"x" * 1024))
        res = await s.call("volume.cancel", {"upload": up["upload"]})
        await asyncio.sleep(0.05)
        left = [p for p in (tmp_path / "state").rglob("*") if p.is_file()]
        s.out.clear()
        await s.session.handle_binary(pack_binary({"type": "upload", "upload": up["upload"], "offset": 1024}, b"x" * 1024))
        late = s.out[-1]
        with pytest.raises(UnknownId):
            await s.call("volume.commit", {"upload": up["upload"]})
        again = await s.call("volume.upload", {"name": "next", "files": [{"name": "a.npy", "bytes": 10}]})
        return res, left, late, again
    res, left, late, again = run(tmp_path, go, limits=Limits(upload_chunk_bytes=1024, max_volumes_per_connection=1,
                                                             max_message_bytes=1 << 20))
    assert res == {"cancelled": True, "phase": "upload"}
    assert left == []
    assert '"id":null' in late.replace(" ", "") and "-32001" in late
    assert again["bytes"] == 10   # the cancelled upload no longer counts against max_volumes_per_connection


class SlowDescribe(InlineBackend):
    """describe of a file named slow* waits until released (a large file being read)."""

    def __init__(self) -> None:
        super().__init__(FakeEngine())
        self.release = asyncio.Event()
        self.started = asyncio.Event()
        self.cancelled = 0

    async def describe(self, volume: dict, timeout: float | None = None) -> dict:
        if Path(volume["spec"].get("path", "")).name.startswith("slow"):
            self.started.set()
            try:
                await self.release.wait()
            except asyncio.CancelledError:
                self.cancelled += 1
                raise
        return await super().describe(volume, timeout)


def slow_services(tmp_path) -> Services:
    (tmp_path / "data").mkdir(exist_ok=True)
    backend = SlowDescribe()
    sched = FrameScheduler(backend.render)
    sched.start()
    return Services(limits=Limits(), data_dir=tmp_path / "data", state_dir=tmp_path / "state", backend=backend,
                    scheduler=sched, check_results=True)


def test_cancel_a_commit_while_the_worker_reads_it(tmp_path):
    payload = npy_bytes(DATA)

    async def go():
        services = slow_services(tmp_path)
        async with open_session(tmp_path / "data", tmp_path / "state", services=services) as s:
            up = await s.call("volume.upload", {"name": "slow", "files": [{"name": "slow.npy", "bytes": len(payload)}]})
            await s.session.handle_binary(pack_binary({"type": "upload", "upload": up["upload"], "offset": 0}, payload))
            commit = asyncio.ensure_future(s.session.request("volume.commit", {"upload": up["upload"]}, "c1"))
            await services.backend.started.wait()
            res = await s.call("volume.cancel", {"upload": up["upload"]})
            with pytest.raises(Cancelled) as e:
                await commit
            await asyncio.sleep(0.05)
            left = [p for p in (tmp_path / "state").rglob("*") if p.is_file()]
            late = await s.call("volume.cancel", {"request": "c1"})
            state = (s.session.uploads, s.session.volumes, len(services.volumes), services.backend.cancelled)
        await services.scheduler.stop()
        return res, e.value, left, late, state
    res, err, left, late, (uploads, volumes, cached, worker_cancelled) = asyncio.run(go())
    assert res == {"cancelled": True, "phase": "loading"}
    assert err.code == -32008 and err.data["path"] == "/params/upload"
    assert left == [] and uploads == {} and volumes == {} and cached == 0
    assert worker_cancelled == 1                      # the worker's describe was told to stop
    assert late == {"cancelled": False, "phase": "none"}


def test_cancel_a_volume_open_by_its_request_id(tmp_path):
    async def go():
        services = slow_services(tmp_path)
        np.save(tmp_path / "data" / "slow.npy", DATA)
        async with open_session(tmp_path / "data", tmp_path / "state", services=services) as s:
            opening = asyncio.ensure_future(s.session.request("volume.open", {"path": "slow.npy"}, 41))
            await services.backend.started.wait()
            wrong = await s.call("volume.cancel", {"request": "41"})   # a string id is another request
            res = await s.call("volume.cancel", {"request": 41})
            with pytest.raises(Cancelled) as e:
                await opening
            services.backend.started.clear()
            services.backend.release.set()
            reopened = await s.call("volume.open", {"path": "slow.npy"})
            out = (wrong, res, e.value, reopened["info"]["dims"], len(s.session.volumes))
        await services.scheduler.stop()
        return out
    wrong, res, err, dims, n = asyncio.run(go())
    assert wrong == {"cancelled": False, "phase": "none"}
    assert res == {"cancelled": True, "phase": "loading"}
    assert err.code == -32008 and err.data["path"] == "/params/path"
    assert dims == [7, 6, 5] and n == 1
