"""Open any supported volume file by extension or content, and list the datasets in a folder.

The per-format readers live in :mod:`volserve.volume.formats`; this module
only decides which one applies.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .formats import dat, dicom, nifti, npy, nrrd, raw, stack, vti
from .formats.common import dataset_name
from .formats.raw import read_raw
from .model import Volume, VolumeError
from .paths import contained

__all__ = ["open_volume", "list_datasets", "read_raw", "RAW_OPTIONS", "FILE_EXTENSIONS"]

log = logging.getLogger(__name__)

#: Keyword options of :func:`open_volume`; all but ``spacing`` and ``orientation`` describe a
#: headerless raw file.
RAW_OPTIONS = ("dims", "dtype", "endian", "spacing", "offset", "orientation")

#: File extensions with a self-describing reader (lower case; ".nii.gz" is matched first).
_READERS: dict[str, Callable[[Path], Volume]] = {
    ".nii.gz": nifti.read_nifti,
    ".nii": nifti.read_nifti,
    ".nrrd": nrrd.read_nrrd,
    ".nhdr": nrrd.read_nrrd,
    ".vti": vti.read_vti,
    ".npy": npy.read_npy,
    ".npz": npy.read_npy,
    ".dat": dat.read_dat,
    ".tif": stack.read_multipage_tiff,
    ".tiff": stack.read_multipage_tiff,
}

FILE_EXTENSIONS = tuple(_READERS) + (".raw",)

#: Readers that take a spacing themselves because their files carry none.
_TAKES_SPACING = {npy.read_npy, stack.read_multipage_tiff}

# Deepest folder level list_datasets looks into: data folders are shallow, and a
# bound keeps a mistaken data_dir ("/") from walking the whole disk.
_MAX_DEPTH = 4


def _extension(path: Path) -> str:
    name = path.name.lower()
    return ".nii.gz" if name.endswith(".nii.gz") else path.suffix.lower()


def _sniff(path: Path) -> Callable[[Path], Volume] | None:
    """Pick a reader from the first bytes of a file with an unknown extension."""
    with open(path, "rb") as fh:
        head = fh.read(132)
    if head.startswith(b"NRRD"):
        return nrrd.read_nrrd
    if head.startswith(b"\x93NUMPY"):
        return npy.read_npy
    if head.lstrip().startswith((b"<?xml", b"<VTKFile")):
        return vti.read_vti
    if head[128:132] == b"DICM":
        raise VolumeError(f"{path}: a single DICOM slice; open the directory that holds the series")
    return None


def _header_for_raw(path: Path) -> Path | None:
    """A .nhdr or .dat beside a raw file that reads it, so the raw file opens without options."""
    target = path.resolve()
    # Only headers whose own targets stay in the folder (a symlinked header is not read).
    for candidate in sorted(contained(path.parent, list(path.parent.glob("*.nhdr")))):
        if target in {p.resolve() for p in nrrd.data_file_of(candidate)}:
            return candidate
    for candidate in sorted(contained(path.parent, list(path.parent.glob("*.dat")))):
        ref = dat.raw_file_of(candidate)
        if ref is not None and ref.resolve() == target:
            return candidate
    return None


def _with_spacing(vol: Volume, spacing: Any) -> Volume:
    """The same voxels with a caller-given spacing (overrides what the file says)."""
    try:
        return Volume(vol.data, spacing=tuple(spacing), name=vol.name, source=vol.source,
                      nonfinite_replaced=vol.nonfinite_replaced, direction=vol.direction, origin=vol.origin,
                      orientation=vol.orientation)
    except (TypeError, VolumeError) as e:
        raise VolumeError(f"{vol.source}: bad spacing option {spacing!r}: {e}") from e


def _open_raw(path: Path, options: dict[str, Any]) -> Volume:
    if "dims" in options:
        return read_raw(path, **options)
    header = _header_for_raw(path)
    if header is not None:
        if set(options) - {"spacing"}:
            raise VolumeError(f"{path}: {header.name} describes this raw file; give dims= to override it")
        vol = _READERS[_extension(header)](header)
        return _with_spacing(vol, options["spacing"]) if "spacing" in options else vol
    named = raw.dims_from_name(path)
    if named is not None:
        dims, dtype = named
        return read_raw(path, dims=dims, **{"dtype": dtype, **options})
    raise VolumeError(f"{path}: a raw file needs dims=(x, y, z) and dtype= options "
                      "(or a .nhdr/.dat header beside it, or a name like vol_64x64x64_uint8.raw)")


def open_volume(path: str | Path, **raw_options: Any) -> Volume:
    """Open a volume (see :func:`_open`); ``orientation`` (axis codes such as ``RPI``) then
    replaces the direction the file gives, for files that carry none or a wrong one."""
    codes = raw_options.pop("orientation", None)
    vol = _open(path, **raw_options)
    return vol if codes is None else with_axes(vol, codes)


def with_axes(vol: Volume, codes: str) -> Volume:
    """The same voxels with the voxel axes pointing where ``codes`` says (i, j, k; LPS letters).

    The origin is kept; ``orientation`` records that the caller named the axes.
    """
    from .formats.orientation import axes_direction
    try:
        direction = axes_direction(str(codes))
    except (KeyError, ValueError) as e:
        raise VolumeError(f"{vol.source}: orientation {codes!r} must be three letters from L/R, P/A, S/I, "
                          f"one per patient axis (e.g. RPI): {e}") from None
    try:
        return Volume(vol.data, spacing=vol.spacing, name=vol.name, source=vol.source,
                      nonfinite_replaced=vol.nonfinite_replaced, direction=direction, origin=vol.origin,
                      orientation=f"request: {str(codes).upper()}")
    except (TypeError, VolumeError) as e:
        raise VolumeError(f"{vol.source}: bad orientation {codes!r}: {e}") from e


def _open(path: str | Path, **raw_options: Any) -> Volume:
    """Open a volume file or directory, choosing the reader by extension or content.

    Args:
        path: a file (.nrrd, .nhdr, .nii, .nii.gz, .vti, .npy, .npz, .dat,
            .tif/.tiff multi-page, .raw) or a directory (DICOM series or a
            stack of .tif/.tiff/.png slices).
        **raw_options: ``dims``, ``dtype``, ``endian``, ``offset`` describe a
            headerless raw file (any extension; see :func:`read_raw`).
            ``spacing`` applies to every format and overrides the file's.

    Raises:
        VolumeError: missing path, unknown format, bad options or a bad file;
            the message names the path.
    """
    path = Path(path)
    unknown = sorted(set(raw_options) - set(RAW_OPTIONS))
    if unknown:
        raise VolumeError(f"{path}: unknown option(s) {', '.join(unknown)}; known: {', '.join(RAW_OPTIONS)}")
    if not path.exists():
        raise VolumeError(f"{path}: no such file or directory")
    spacing = raw_options.get("spacing")
    layout = {k: v for k, v in raw_options.items() if k != "spacing"}

    if path.is_dir():
        if layout:
            raise VolumeError(f"{path}: option(s) {', '.join(sorted(layout))} only apply to raw files")
        if dicom.dicom_files(path):
            vol = dicom.read_dicom_series(path)
            return _with_spacing(vol, spacing) if spacing is not None else vol
        if stack.stack_files(path):
            return stack.read_stack_dir(path, spacing)
        raise VolumeError(f"{path}: directory holds no DICOM series (*.dcm) and no image slices "
                          f"({', '.join(stack.STACK_EXTENSIONS)})")

    ext = _extension(path)
    if ext == ".dcm":
        raise VolumeError(f"{path}: a single DICOM slice; open the directory that holds the series")
    if ext == ".png":
        raise VolumeError(f"{path}: a single 2D image; open the directory that holds the slices")
    reader = _READERS.get(ext)
    if reader is None and "dims" not in layout and ext != ".raw":
        reader = _sniff(path)
    if reader is None:
        return _open_raw(path, raw_options)
    if layout:
        raise VolumeError(f"{path}: option(s) {', '.join(sorted(layout))} only apply to raw files; "
                          f"{ext or 'this file'} has its own header")
    if reader in _TAKES_SPACING:
        return reader(path, spacing)  # type: ignore[call-arg]
    vol = reader(path)
    return _with_spacing(vol, spacing) if spacing is not None else vol


def _entry(root: Path, path: Path, name: str, nbytes: int) -> dict:
    return {"path": path.relative_to(root).as_posix(), "name": name, "bytes": int(nbytes)}


def _size(paths: list[Path]) -> int:
    return sum(p.stat().st_size for p in paths if p.is_file())


def _scan(root: Path, directory: Path, depth: int, out: list[dict], seen: set[Path]) -> None:
    try:
        # Entries whose targets leave the data directory are not there for clients (volume.open
        # refuses them too): a symlink out would list names and sizes from outside.
        children = sorted(contained(root, [p for p in directory.iterdir() if not p.name.startswith(".")]))
    except OSError as e:
        log.warning("%s: cannot list: %s", directory, e)
        return
    files = [p for p in children if p.is_file()]
    # Data files that a header reads are part of that header's dataset, not datasets themselves.
    nhdr_data = {d for f in files if _extension(f) == ".nhdr" for d in nrrd.data_file_of(f)}
    dat_data = {f: dat.raw_file_of(f) for f in files if _extension(f) == ".dat"}
    for f in files:
        ext = _extension(f)
        if ext == ".nhdr":
            out.append(_entry(root, f, dataset_name(f), _size([f, *nrrd.data_file_of(f)])))
        elif ext == ".dat":
            ref = dat_data[f]
            if ref is None or ref in nhdr_data:
                continue  # the same voxels are listed through the NRRD header
            out.append(_entry(root, f, dataset_name(f), _size([f, ref])))
        elif ext == ".raw":
            if f in nhdr_data or f in dat_data.values() or raw.dims_from_name(f) is None:
                continue
            out.append(_entry(root, f, dataset_name(f), f.stat().st_size))
        elif ext in (".tif", ".tiff"):
            if stack.count_pages(f) >= 2:
                out.append(_entry(root, f, dataset_name(f), f.stat().st_size))
        elif ext in _READERS:
            out.append(_entry(root, f, dataset_name(f), f.stat().st_size))
    if depth >= _MAX_DEPTH:
        return
    for d in children:
        if not d.is_dir():
            continue
        real = d.resolve()
        if real in seen:  # a link back up ("loop -> .") or a second link to the same folder
            continue
        seen.add(real)
        slices = dicom.dicom_files(d) or stack.stack_files(d)
        if len(slices) >= 2:
            out.append(_entry(root, d, d.name, _size(slices)))
        else:
            _scan(root, d, depth + 1, out, seen)


def list_datasets(data_dir: str | Path) -> list[dict]:
    """List the openable datasets under a directory.

    Returns dicts ``{"path": relative POSIX path, "name": str, "bytes": int}``
    sorted by path. A DICOM or image-stack directory is one entry; a raw file
    that a .nhdr or .dat header reads is not listed on its own, and a .dat
    whose raw file a .nhdr also reads is left out as a duplicate. Names are
    file names without extension, or the relative path where two would clash.
    Only headers are read, so a listed file can still fail to open. Entries
    whose symlinks lead out of ``data_dir`` are skipped, and each folder is
    visited once (a ``loop -> .`` link adds nothing).
    """
    root = Path(data_dir).resolve()
    if not root.is_dir():
        raise VolumeError(f"{root}: no such directory")
    out: list[dict] = []
    _scan(root, root, 0, out, {root})
    counts: dict[str, int] = {}
    for e in out:
        counts[e["name"]] = counts.get(e["name"], 0) + 1
    for e in out:
        if counts[e["name"]] > 1:
            e["name"] = e["path"]
    return sorted(out, key=lambda e: e["path"])
