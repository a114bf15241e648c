"""volume/paths.py: one containment check for client paths and for every side file a reader opens.

Each layout below is an attacker's data folder (or a careless one): a header that names a
file outside its folder, an absolute path, a symlink out, a loop. Nothing outside may be
read, listed or even sized.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from test_readers import write_dicom_series, write_image

from volserve.volume import VolumeError
from volserve.volume.paths import PathError, resolve_inside, side_file
from volserve.volume.readers import list_datasets, open_volume

SECRET = np.arange(8, dtype=np.uint8).tobytes()  # 2x2x2 u1 voxels: a readable "secret"


@pytest.fixture
def layout(tmp_path: Path) -> tuple[Path, Path]:
    """``data/`` (served) beside ``outside/`` (not served); outside holds a raw file dims 2x2x2 could read."""
    data, outside = tmp_path / "data", tmp_path / "outside"
    data.mkdir()
    outside.mkdir()
    (outside / "secret.raw").write_bytes(SECRET)
    (outside / "passwd").write_bytes(SECRET)
    return data, outside


def nhdr(data_file: str, key: str = "data file") -> str:
    return ("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\nendian: little\n"
            f"{key}: {data_file}\n")


def dat(raw_name: str) -> str:
    return f"ObjectFileName: {raw_name}\nResolution: 2 2 2\nFormat: UCHAR\n"


# -- resolve_inside ---------------------------------------------------------------------------

def test_resolve_inside_refuses_every_way_out(layout):
    data, outside = layout
    (data / "out").symlink_to(outside, target_is_directory=True)
    (data / "ok.raw").write_bytes(SECRET)
    assert resolve_inside(data, "ok.raw") == (data / "ok.raw").resolve()
    for name in ("../outside/secret.raw", str(outside / "secret.raw"), "out/secret.raw", "/etc/passwd",
                 "a/../../outside/passwd"):
        with pytest.raises(PathError) as e:
            resolve_inside(data, name)
        assert e.value.kind == "outside", name


@pytest.mark.parametrize("name,kind", [
    ("x" * 256, "bad name"), ("a/" * 2047, "bad name"), ("\ud800", "bad name"), ("a\x00b", "bad name"),
    ("loop/x", "loop"), ("self", "loop"), ("missing.raw", "missing"),
])
def test_resolve_inside_names_what_is_wrong(layout, name, kind):
    data, _ = layout
    (data / "loop").symlink_to("loop")
    (data / "self").symlink_to("self")
    with pytest.raises(PathError) as e:
        resolve_inside(data, name, must_exist=True)
    assert e.value.kind == kind


def test_side_file_names_the_header(layout):
    data, _ = layout
    with pytest.raises(PathError, match="outside the folder of h.nhdr") as e:
        side_file(data / "h.nhdr", "../outside/secret.raw")
    assert e.value.kind == "outside"


# -- readers: every detached header ------------------------------------------------------------

@pytest.mark.parametrize("name", ["../outside/secret.raw", "../../etc/passwd", "ABS", "link.raw", "sub/../../outside/passwd"])
@pytest.mark.parametrize("fmt", ["nhdr", "datafile", "dat", "nrrd-sniffed"])
def test_detached_headers_never_read_outside(layout, fmt, name):
    data, outside = layout
    if name == "ABS":
        name = str(outside / "secret.raw")
    (data / "link.raw").symlink_to(outside / "secret.raw")
    header = {"nhdr": ("h.nhdr", nhdr(name)), "datafile": ("h.nhdr", nhdr(name, "datafile")),
              "dat": ("h.dat", dat(name)), "nrrd-sniffed": ("h.hdr", nhdr(name))}[fmt]
    (data / header[0]).write_text(header[1])
    with pytest.raises(VolumeError, match="outside the folder") as e:
        open_volume(data / header[0])
    assert isinstance(e.value, PathError)


def test_datafile_key_cannot_hide_behind_data_file(layout):
    """pynrrd reads ``datafile`` before ``data file``: the checked name must be the one read."""
    data, outside = layout
    (data / "ok.raw").write_bytes(SECRET)
    (data / "h.nhdr").write_text(nhdr("ok.raw") + f"datafile: {outside / 'secret.raw'}\n")
    with pytest.raises(PathError):
        open_volume(data / "h.nhdr")


def test_detached_headers_inside_still_open(layout):
    data, _ = layout
    (data / "sub").mkdir()
    (data / "sub" / "v.raw").write_bytes(SECRET)
    (data / "a.nhdr").write_text(nhdr("sub/v.raw"))
    (data / "a.dat").write_text(dat("sub/v.raw"))
    (data / "sub" / "alias.raw").symlink_to("v.raw")  # a link that stays inside is fine
    (data / "b.nhdr").write_text(nhdr("sub/alias.raw"))
    for h in ("a.nhdr", "a.dat", "b.nhdr"):
        assert open_volume(data / h).data.tobytes() == SECRET


def test_raw_beside_a_header_that_points_out(layout):
    """A raw file is read with the header beside it only when that header's data file is the raw file itself."""
    data, outside = layout
    (data / "evil.nhdr").symlink_to(outside / "evil.nhdr")
    (outside / "evil.nhdr").write_text(nhdr("v.raw"))
    (data / "v.raw").write_bytes(SECRET)
    with pytest.raises(VolumeError, match="needs dims"):
        open_volume(data / "v.raw")   # the symlinked header outside is not consulted


def test_series_folders_skip_slices_linked_out(layout, tmp_path):
    data, outside = layout
    plane = np.arange(16, dtype=np.uint16).reshape(1, 4, 4)
    write_dicom_series(outside / "series", np.concatenate([plane] * 3))
    series = data / "series"
    series.mkdir()
    for f in sorted((outside / "series").iterdir()):
        (series / f.name).symlink_to(f)
    with pytest.raises(VolumeError, match="no DICOM series"):
        open_volume(series)
    stack = data / "stack"
    stack.mkdir()
    for i in range(3):
        write_image(outside / f"s{i}.png", np.full((4, 4), i, dtype=np.uint8))
        (stack / f"s{i}.png").symlink_to(outside / f"s{i}.png")
    with pytest.raises(VolumeError, match="no DICOM series"):
        open_volume(stack)


# -- volume.list --------------------------------------------------------------------------------

def test_list_does_not_follow_links_out_or_loop(layout):
    data, outside = layout
    (outside / "deep").mkdir()
    np.save(outside / "deep" / "hidden.npy", np.zeros((2, 2, 2), np.uint8))
    np.save(outside / "hidden2.npy", np.zeros((2, 2, 2), np.uint8))
    np.save(data / "mine.npy", np.zeros((2, 2, 2), np.uint8))
    (data / "escape").symlink_to(outside, target_is_directory=True)
    (data / "file-out.npy").symlink_to(outside / "hidden2.npy")
    (data / "loop").symlink_to(".", target_is_directory=True)
    (data / "sub").mkdir()
    (data / "sub" / "up").symlink_to("..", target_is_directory=True)
    (data / "sizes.nhdr").write_text(nhdr("../outside/secret.raw"))
    (data / "sizes.dat").write_text(dat(str(outside / "secret.raw")))
    listing = list_datasets(data)
    paths = [e["path"] for e in listing]
    assert "mine.npy" in paths
    assert not any(p.startswith(("escape", "loop", "sub/up")) or "hidden" in p or p == "file-out.npy" for p in paths), paths
    assert len(paths) == len(set(paths))
    # A header pointing out is listed (it is a file in the folder) but the outside file is not sized.
    sizes = {e["path"]: e["bytes"] for e in listing}
    assert sizes.get("sizes.nhdr") == os.path.getsize(data / "sizes.nhdr")
    assert "sizes.dat" not in sizes   # a .dat naming no readable raw file is no dataset
