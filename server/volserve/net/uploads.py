"""Uploads: a volume arriving in binary chunks, as raw voxels or as files the server's readers parse.

An upload is one byte stream: raw voxels (``volume.upload {dims, dtype}``), or the
concatenation of the files a client names in ``volume.upload {files: [{name, bytes}]}``
(one NRRD, NIfTI, VTI, npy, TIFF stack or raw file; or every slice of a DICOM or image-stack
folder). Chunks land at their offsets in that stream, in any order; a chunk that spans two
files is split between them. ``volume.commit`` hands the stored files to the render worker,
which parses them with the same readers as ``volume.open`` (volume/readers.py).

Where the bytes go: ``STATE_DIR/uploads/<upload id>.raw`` for raw voxels,
``STATE_DIR/uploads/<upload id>/<file name>`` for files. They live as long as the upload or
the volume made from it, and belong to the connection that sent them (the volume's key is
the upload id, so no other connection can open it).

Loads in flight (a commit, or a ``volume.open``) are registered per connection so that
``volume.cancel`` can abandon them: the wait is cancelled, the shared load loses its last
reference and the worker is told to stop (net/volumes.py), and an upload's files are removed.
"""

from __future__ import annotations

import asyncio
import os
import re
import shutil
import weakref
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..volume.readers import FILE_EXTENSIONS
from .errors import InvalidParams

if TYPE_CHECKING:
    from .session import Session

#: Longest stored file name; browsers give DICOM slices names like ``IM-0001-0001.dcm``.
MAX_NAME = 128
_UNSAFE = re.compile(r"[^A-Za-z0-9._+()\- ]")
#: Extensions of the folders' slices: DICOM (also without extension) and image stacks.
FOLDER_KINDS = ("dicom", "stack")


def safe_name(name: str) -> str:
    """The base name of a client's file name with only harmless characters, never hidden or empty.

    Folder parts (a browser's ``webkitRelativePath``, a Windows path) are dropped: files are
    stored side by side in the upload's folder, where the readers look for a series.
    """
    base = re.split(r"[\\/]", name)[-1].strip()
    base = _UNSAFE.sub("_", base)[:MAX_NAME]
    if not base or base.startswith("."):
        base = "_" + base
    return base


def extension(name: str) -> str:
    low = name.lower()
    return ".nii.gz" if low.endswith(".nii.gz") else os.path.splitext(low)[1]


#: What server.hello's ``capabilities.upload`` says (the page's file picker reads it).
def upload_capabilities() -> dict[str, Any]:
    return {"extensions": list(FILE_EXTENSIONS), "folders": list(FOLDER_KINDS),
            "raw_dtypes": ["u1", "u2", "i2", "f4"], "endian": ["little", "big"]}


@dataclass
class UploadFile:
    """One file of an upload: where it starts in the upload's byte stream and where it is stored."""

    name: str
    offset: int
    nbytes: int
    path: Path

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "offset": self.offset, "bytes": self.nbytes}


@dataclass
class Upload:
    """A volume arriving in binary chunks at offsets that are multiples of ``chunk``.

    ``root`` is what to delete when the upload or its volume goes away (the raw file, or the
    folder holding the files); ``spec`` is what the worker reads once every chunk arrived.
    """

    id: str
    name: str
    nbytes: int
    chunk: int
    root: Path
    files: list[UploadFile]
    spec: dict
    received: set[int] = field(default_factory=set)
    #: the commit reading it now (volume.cancel stops it); None while bytes are still arriving
    committing: asyncio.Future | None = None
    cancelled: bool = False

    @property
    def path(self) -> Path:
        """What to remove (session.close removes it for uploads never committed)."""
        return self.root

    @property
    def n_chunks(self) -> int:
        return -(-self.nbytes // self.chunk)

    def create(self) -> None:
        """Make the (sparse) files, so chunks can land at their offsets in any order. Blocking."""
        for f in self.files:
            f.path.parent.mkdir(parents=True, exist_ok=True)
            with open(f.path, "wb") as fh:
                fh.truncate(f.nbytes)

    def write(self, offset: int, payload: bytes) -> None:
        """Write one chunk, split over the files it spans. Blocking (run it in a thread)."""
        end = offset + len(payload)
        for f in self.files:
            lo, hi = max(offset, f.offset), min(end, f.offset + f.nbytes)
            if lo >= hi:
                continue
            fd = os.open(f.path, os.O_WRONLY)
            try:
                os.pwrite(fd, payload[lo - offset:hi - offset], lo - f.offset)
            finally:
                os.close(fd)

    def result(self) -> dict[str, Any]:
        """``volume.upload``'s result."""
        out: dict[str, Any] = {"upload": self.id, "bytes": self.nbytes, "chunk_bytes": self.chunk}
        if self.spec.get("path") is not None:
            out["files"] = [f.to_json() for f in self.files]
        return out


def raw_upload(uid: str, params: dict, itemsize: int, chunk: int, uploads_dir: Path) -> Upload:
    """Raw voxels: ``{name, dims, dtype, spacing?, endian?}`` (the protocol's first upload form)."""
    x, y, z = (int(d) for d in params["dims"])
    nbytes = x * y * z * itemsize
    path = uploads_dir / f"{uid}.raw"
    spec = {"raw": {"path": str(path), "dims": [x, y, z], "dtype": params["dtype"],
                    "spacing": [float(s) for s in params.get("spacing", (1.0, 1.0, 1.0))],
                    "endian": params.get("endian", "little")}}
    return Upload(uid, params["name"], nbytes, chunk, path, [UploadFile(path.name, 0, nbytes, path)], spec)


def file_upload(uid: str, params: dict, chunk: int, uploads_dir: Path) -> Upload:
    """Files the server's readers parse: ``{name, files: [{name, bytes}], raw?, spacing?}``.

    One file is opened by its extension (or content); several are a folder (a DICOM series
    or an image stack). ``raw`` describes a headerless raw file (dims, dtype, endian, offset).

    Raises:
        InvalidParams: a file name repeats (after dropping folders), a lone DICOM slice or 2D
            image, an extension no reader knows (without ``raw``), ``raw`` with several files,
            or ``endian`` outside ``raw``.
    """
    if "endian" in params:
        raise InvalidParams("/params/endian: applies to raw voxels (dims, dtype); for a raw file give raw.endian",
                            path="/params/endian", reason="upload form")
    root = uploads_dir / uid
    files, seen, offset = [], {}, 0
    for i, f in enumerate(params["files"]):
        name = safe_name(f["name"])
        if name in seen:
            raise InvalidParams(f"/params/files/{i}/name: {f['name']!r} repeats file {seen[name]} ({name!r}); "
                                "a folder upload takes the files of one folder, without subfolders",
                                path=f"/params/files/{i}/name", reason="duplicate name")
        seen[name] = i
        files.append(UploadFile(name, offset, int(f["bytes"]), root / name))
        offset += int(f["bytes"])
    raw = params.get("raw")
    options: dict[str, Any] = {}
    if "spacing" in params:
        options["spacing"] = [float(s) for s in params["spacing"]]
    if raw is not None:
        if len(files) != 1:
            raise InvalidParams("/params/raw: describes one headerless raw file; upload it alone",
                                path="/params/raw", reason="upload form")
        options.update({"dims": [int(d) for d in raw["dims"]], "dtype": raw["dtype"],
                        "endian": raw.get("endian", "little"), "offset": int(raw.get("offset", 0))})
    if len(files) == 1:
        ext = extension(files[0].name)
        if raw is None and ext in (".dcm", ".png"):
            what = "a single DICOM slice" if ext == ".dcm" else "a single 2D image"
            raise InvalidParams(f"/params/files/0/name: {what}; upload the folder that holds the series",
                                path="/params/files/0/name", reason="single slice")
        if raw is None and ext and ext not in FILE_EXTENSIONS:
            raise InvalidParams(f"/params/files/0/name: no reader for {ext!r} files; the server reads "
                                f"{', '.join(FILE_EXTENSIONS)} and folders of DICOM or image slices "
                                "(give raw: {dims, dtype} for a headerless raw file)",
                                path="/params/files/0/name", reason="format")
        target = files[0].path
    else:
        target = root
    spec = {"path": str(target), "options": options}
    return Upload(uid, params["name"], offset, chunk, root, files, spec)


def remove_tree(path: Path) -> None:
    """Delete an upload's file or folder (blocking); gone already is fine."""
    try:
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()
    except FileNotFoundError:
        pass


# -- loads volume.cancel can stop -------------------------------------------------------------------

_loads: "weakref.WeakKeyDictionary[Session, dict[str, asyncio.Future]]" = weakref.WeakKeyDictionary()


def track_load(session: "Session", key: str, fut: asyncio.Future) -> None:
    """Register a load in flight under ``key`` (``upload:<id>`` or ``request:<id>``) until it settles."""
    table = _loads.setdefault(session, {})
    table[key] = fut
    fut.add_done_callback(lambda f, k=key: table.get(k) is f and table.pop(k))


def cancel_load(session: "Session", key: str) -> bool:
    """Cancel the load registered under ``key``; False when there is none (finished, or never was)."""
    fut = _loads.get(session, {}).get(key)
    if fut is None or fut.done():
        return False
    fut.cancel()
    return True


def upload_bytes(session: "Session") -> int:
    """Bytes this connection holds on the server's disk in uploads: in progress and committed (open)."""
    held = sum(up.nbytes for up in session.uploads.values())
    return held + sum(int(v.spec.get("upload_bytes", 0)) for v in session.volumes.values())
