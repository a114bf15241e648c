"""Memory-mapped voxels (volume/formats/mapped.py): same values, same image, less private memory."""

from __future__ import annotations

import gzip
import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import DATASETS, ROOT

from volserve.volume.formats import mapped
from volserve.volume.formats.mapped import is_mapped
from volserve.volume.readers import open_volume, read_raw


def _read_copy(monkeypatch, path, **kw):
    """The same file read into memory (mapping off)."""
    with monkeypatch.context() as m:
        m.setattr(mapped, "ENABLED", False)
        vol = open_volume(path, **kw)
    assert not is_mapped(vol.data)
    return vol


def _nrrd_header(kind: str, sizes, endian: str = "little", encoding: str = "raw", extra: str = "") -> bytes:
    """A NRRD header; attached voxels follow the blank line that ends it."""
    text = (f"NRRD0004\ntype: {kind}\ndimension: 3\nsizes: {' '.join(map(str, sizes))}\n"
            f"endian: {endian}\nencoding: {encoding}\nspacings: 1 2 3\n{extra}")
    return (text + "\n").encode()


@pytest.fixture
def grid():
    rng = np.random.default_rng(7)
    return rng.integers(0, 60000, size=(6, 5, 4)).astype(np.uint16)  # (Z, Y, X): dims 4x5x6


def _cases(g: np.ndarray) -> dict[str, tuple[dict[str, bytes], str, dict, bool]]:
    """name -> (files to write, file to open, open options, mapped?)."""
    le, be = g.astype("<u2").tobytes(), g.astype(">u2").tobytes()
    dims = dict(dims=(4, 5, 6), dtype="u2")
    return {
        "raw u2 little": ({"a.raw": le}, "a.raw", dims, True),
        "raw u2 big (converted)": ({"a.raw": be}, "a.raw", dict(dims, endian="big"), False),
        "raw i1 (widened to i2)": ({"a.raw": (g % 200 - 100).astype("i1").tobytes()}, "a.raw",
                                   dict(dims=(4, 5, 6), dtype="i1"), False),
        "raw f8 (narrowed to f4)": ({"a.raw": (g / 7.0).astype("<f8").tobytes()}, "a.raw",
                                    dict(dims=(4, 5, 6), dtype="f8"), False),
        "raw with offset": ({"a.raw": b"H" * 17 + le}, "a.raw", dict(dims, offset=17), True),
        "npy i2": ({"a.npy": _npy(g.astype("<i2") // 2)}, "a.npy", {}, True),
        "npy big endian": ({"a.npy": _npy(g.astype(">u2"))}, "a.npy", {}, False),
        "nrrd attached raw": ({"a.nrrd": _nrrd_header("uint16", (4, 5, 6)) + le}, "a.nrrd", {}, True),
        "nrrd attached big": ({"a.nrrd": _nrrd_header("uint16", (4, 5, 6), "big") + be}, "a.nrrd", {}, False),
        "nrrd attached gzip (read)": ({"a.nrrd": _nrrd_header("uint16", (4, 5, 6), encoding="gzip")
                                       + gzip.compress(le)}, "a.nrrd", {}, False),
        "nhdr detached": ({"a.raw": le, "a.nhdr": _nrrd_header("uint16", (4, 5, 6), extra="data file: a.raw\n")},
                          "a.nhdr", {}, True),
        "nhdr byte skip": ({"a.raw": b"\0" * 9 + le,
                            "a.nhdr": _nrrd_header("uint16", (4, 5, 6), extra="byte skip: 9\ndata file: a.raw\n")},
                           "a.nhdr", {}, True),
        "nhdr byte skip -1": ({"a.raw": b"junk" + le,
                               "a.nhdr": _nrrd_header("uint16", (4, 5, 6), extra="byte skip: -1\ndata file: a.raw\n")},
                              "a.nhdr", {}, True),
    }


def _npy(a: np.ndarray) -> bytes:
    import io
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


CASES = list(_cases(np.zeros((6, 5, 4), np.uint16)))


@pytest.mark.parametrize("name", CASES)
def test_mapped_voxels_equal_read_voxels(tmp_path, monkeypatch, grid, name):
    files, target, kw, expect_mapped = _cases(grid)[name]
    for fname, data in files.items():
        (tmp_path / fname).write_bytes(data)
    path = tmp_path / target
    vol = open_volume(path, **kw)
    ref = _read_copy(monkeypatch, path, **kw)
    assert is_mapped(vol.data) == expect_mapped, name
    assert vol.data.dtype == ref.data.dtype and vol.data.dtype.isnative
    np.testing.assert_array_equal(vol.data, ref.data)      # exact, conversions included
    assert vol.dims == ref.dims == (4, 5, 6) and vol.spacing == ref.spacing
    assert vol.value_range == ref.value_range
    if expect_mapped:
        assert not vol.data.flags.writeable                  # volumes are immutable; the file is never written


def test_truncated_and_padded_files_are_still_refused(tmp_path, grid):
    (tmp_path / "short.nrrd").write_bytes(_nrrd_header("uint16", (4, 5, 6)) + grid.astype("<u2").tobytes()[:-2])
    (tmp_path / "long.nrrd").write_bytes(_nrrd_header("uint16", (4, 5, 6)) + grid.astype("<u2").tobytes() + b"xx")
    for name in ("short.nrrd", "long.nrrd"):
        with pytest.raises(ValueError, match="NRRD voxels"):
            open_volume(tmp_path / name)


@pytest.mark.parametrize("name", ["walnut.nhdr", "nucleon.nhdr", "hydrogenatom.nhdr", "stent.npy", "walnut.raw"])
def test_shared_datasets_map_and_match(datasets_dir, monkeypatch, name):
    vol = open_volume(datasets_dir / name)
    ref = _read_copy(monkeypatch, datasets_dir / name)
    assert is_mapped(vol.data)
    np.testing.assert_array_equal(vol.data, ref.data)


def test_a_mapped_volume_renders_like_a_read_one(datasets_dir, monkeypatch, renderer):
    from volserve.render.scene import Scene
    from volserve.volume.description import describe_volume, numpy_histogram_counts
    vol = open_volume(datasets_dir / "nucleon.nhdr")
    ref = _read_copy(monkeypatch, datasets_dir / "nucleon.nhdr")
    assert is_mapped(vol.data)
    tf = describe_volume(ref, numpy_histogram_counts(ref))["default_tf"]
    scene = Scene.from_json({"tf": tf, "render": {"jitter": False, "shading": True}})
    a = renderer.render(scene, vol, 64, 48)
    b = renderer.render(scene, ref, 64, 48)
    assert a[..., 3].max() > 0.1
    np.testing.assert_array_equal(a, b)


_RSS_PROBE = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
def anon():
    for line in open("/proc/self/status"):
        if line.startswith("RssAnon:"):
            return int(line.split()[1]) * 1024
from volserve.volume.readers import open_volume
before = anon()
vol = open_volume(sys.argv[2], dims=(256, 256, 256), dtype="u1")
vol.value_range            # touches every voxel
print(json.dumps({"anon": anon() - before, "nbytes": vol.nbytes}))
"""


def test_mapping_saves_the_private_copy(tmp_path):
    """A 16 MiB u1 volume: read, it costs its size in private memory; mapped, almost nothing."""
    path = tmp_path / "big.raw"
    np.arange(256 ** 3, dtype=np.uint32).astype(np.uint8).tofile(path)
    out = {}
    for flag in ("1", "0"):
        res = subprocess.run([sys.executable, "-c", _RSS_PROBE, str(ROOT / "server"), str(path)], check=True,
                             capture_output=True, text=True, env={"VOLSERVE_MMAP": flag, "PATH": "/usr/bin:/bin"})
        out[flag] = json.loads(res.stdout)
    nbytes = out["1"]["nbytes"]
    print(f"private memory for a {nbytes >> 20} MiB volume: mapped {out['1']['anon'] >> 10} KiB, "
          f"read {out['0']['anon'] >> 10} KiB")
    assert out["0"]["anon"] >= 0.9 * nbytes
    assert out["1"]["anon"] < 0.1 * nbytes
