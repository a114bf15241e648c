"""Image stacks through OpenImageIO: a directory of 2D slices or one multi-page TIFF."""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from ..model import Volume, VolumeError
from ..paths import contained
from .common import make_volume, require_file, spacing_or_default

#: Slice image extensions a stack directory may hold.
STACK_EXTENSIONS = (".tif", ".tiff", ".png")


def natural_key(name: str) -> list:
    """Sort key that orders 'slice2' before 'slice10' (digit runs compare as numbers)."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


def stack_files(directory: Path) -> list[Path]:
    """The slice images of a stack directory, in natural name order."""
    files = [p for p in directory.iterdir()
             if p.suffix.lower() in STACK_EXTENSIONS and p.is_file() and not p.name.startswith(".")]
    files = contained(directory, files)  # a slice that is a symlink out of the folder is not read (paths.py)
    return sorted(files, key=lambda p: natural_key(p.name))


def _open(path: Path) -> oiio.ImageInput:
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise VolumeError(f"{path}: cannot read image: {oiio.geterror() or 'unknown OpenImageIO error'}")
    return inp


def _grey(pixels: np.ndarray, path: Path, page: int | None = None) -> np.ndarray:
    """One greyscale (H, W) plane from an (H, W, C) read; RGB(A) is accepted only if R == G == B."""
    where = f"{path}" + (f" page {page}" if page is not None else "")
    if pixels.ndim == 2:
        return pixels
    if pixels.shape[2] == 1:
        return pixels[:, :, 0]
    # Scanned stacks are often saved as RGB with equal channels; real colour has no scalar meaning.
    if pixels.shape[2] in (3, 4):
        rgb = pixels[:, :, :3]
        if np.array_equal(rgb[:, :, 0], rgb[:, :, 1]) and np.array_equal(rgb[:, :, 0], rgb[:, :, 2]):
            return rgb[:, :, 0]
    raise VolumeError(f"{where}: image has {pixels.shape[2]} colour channels; a slice must be greyscale")


def _read_plane(inp: oiio.ImageInput, path: Path, page: int | None = None) -> np.ndarray:
    spec = inp.spec()
    # UNKNOWN asks for the file's own pixel type, so 16-bit slices stay 16-bit.
    pixels = inp.read_image(inp.current_subimage(), 0, 0, spec.nchannels, oiio.UNKNOWN)
    if pixels is None:
        raise VolumeError(f"{path}: cannot read image pixels: {inp.geterror()}")
    pixels = np.asarray(pixels)
    if pixels.ndim == 4:  # a 3D (deep-z) image: not a slice
        raise VolumeError(f"{path}: volumetric image files are not supported as slices")
    return _grey(pixels, path, page)


def _check_same(planes: list[np.ndarray], names: list[str], where: Path) -> None:
    first = planes[0]
    for p, n in zip(planes, names):
        if p.shape != first.shape or p.dtype != first.dtype:
            raise VolumeError(f"{where}: slice {n} is {p.shape[1]}x{p.shape[0]} {p.dtype}, "
                              f"the first is {first.shape[1]}x{first.shape[0]} {first.dtype}")


def read_stack_dir(directory: str | Path, spacing: Sequence[float] | None = None) -> Volume:
    """Read a directory of .tif/.tiff/.png slices (natural name order = increasing Z)."""
    directory = Path(directory)
    if not directory.is_dir():
        raise VolumeError(f"{directory}: no such directory")
    files = stack_files(directory)
    if len(files) < 2:
        raise VolumeError(f"{directory}: an image stack needs at least 2 slices "
                          f"({', '.join(STACK_EXTENSIONS)}), found {len(files)}")
    planes = []
    for f in files:
        inp = _open(f)
        try:
            planes.append(_read_plane(inp, f))
        finally:
            inp.close()
    _check_same(planes, [f.name for f in files], directory)
    sp = spacing_or_default(None, directory) if spacing is None else spacing
    return make_volume(np.stack(planes), sp, directory)


def count_pages(path: Path) -> int:
    """Number of subimages (pages) of an image file; 0 when it cannot be opened."""
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        oiio.geterror()  # clear the pending message so OIIO does not print it at exit
        return 0
    try:
        n = 0
        while inp.seek_subimage(n, 0):
            n += 1
        return n
    finally:
        inp.close()


def read_multipage_tiff(path: str | Path, spacing: Sequence[float] | None = None) -> Volume:
    """Read a multi-page TIFF; page i is slice z = i."""
    path = Path(path)
    require_file(path)
    inp = _open(path)
    planes = []
    try:
        page = 0
        while inp.seek_subimage(page, 0):
            planes.append(_read_plane(inp, path, page))
            page += 1
    finally:
        inp.close()
    if len(planes) < 2:
        raise VolumeError(f"{path}: a TIFF volume needs at least 2 pages, found {len(planes)}")
    _check_same(planes, [f"page {i}" for i in range(len(planes))], path)
    sp = spacing_or_default(None, path) if spacing is None else spacing
    return make_volume(np.stack(planes), sp, path)
