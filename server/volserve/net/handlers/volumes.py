"""``volume.*``: list the data directory, open files and synthetic volumes, uploads, close.

The gateway keeps a volume's description (:class:`~volserve.net.volumes.LoadedVolume`),
never its voxels: the render worker loads and describes them (``backend.describe``) from
the spec that every render request carries again.
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
from typing import Callable

from ...volume import VolumeError
from ...volume.readers import list_datasets
from ...volume.synthetic import describe_synthetic
from ..errors import BadVolume, InvalidParams, LimitExceeded, RpcError, UnknownId, UploadError
from ..protocol import ITEMSIZE
from ..session import OpenVolume, Session, new_id
from ..volumes import LoadedVolume, Upload, resolve_data_path
from . import method

log = logging.getLogger("volserve.net.session")


@method("volume.list", params="volume.json#/$defs/list_params", result="volume.json#/$defs/list_result",
        concurrent=True)
async def volume_list(session: Session, params: dict) -> dict:
    try:
        datasets = await asyncio.to_thread(list_datasets, session.services.data_dir)
    except VolumeError as e:
        log.warning("volume.list: %s", e)
        datasets = []
    return {"datasets": datasets, "synthetic": describe_synthetic()}


@method("volume.open", params="volume.json#/$defs/open_params", result="volume.json#/$defs/opened",
        concurrent=True)
async def volume_open(session: Session, params: dict) -> dict:
    session.check_volume_count()
    limits = session.limits
    if "path" in params:
        rel = params["path"]
        target = resolve_data_path(session.services.data_dir, rel)
        st = target.stat()
        # Refuse before reading what cannot fit: stored data may shrink at most 2x on load
        # (float64 -> float32), so a file above twice the limit never makes it.
        if target.is_file() and st.st_size > 2 * limits.max_volume_bytes:
            raise LimitExceeded("max_volume_bytes", st.st_size, limits.max_volume_bytes, path="/params/path",
                                message=f"{rel!r} is {st.st_size} bytes, too big for max_volume_bytes="
                                        f"{limits.max_volume_bytes}")
        key = f"file:{target}:{st.st_mtime_ns}:{st.st_size}"
        spec: dict = {"path": str(target)}
        where = "/params/path"
    else:
        synth = params["synthetic"]
        key = "synthetic:" + json.dumps(synth, sort_keys=True, separators=(",", ":"))
        spec = {"synthetic": synth}
        where = "/params/synthetic"
    loaded = await acquire(session, key, spec, where, is_file="path" in params)
    return add_volume(session, key, spec, loaded)


async def acquire(session: Session, key: str, spec: dict, where: str, is_file: bool,
                  on_free: Callable[[], None] | None = None, name: str | None = None) -> LoadedVolume:
    """The shared description of volume ``key`` (the worker loads and describes it if nobody holds
    it, within ``limits.load_timeout_s``), errors mapped to the wire."""
    try:
        loaded = await session.services.volumes.acquire(
            key, spec, session.services.backend.describe, timeout_s=session.limits.load_timeout_s,
            on_free=on_free, name=name)
    except VolumeError as e:
        if is_file:
            # Name the file as the client knows it, not by the server's directory layout.
            text = str(e).replace(str(session.services.data_dir) + os.sep, "")
            raise BadVolume(text, path=where) from None
        raise InvalidParams(f"{where}: {e}", path=where, reason="synthetic") from None
    except RpcError as e:  # timeout, worker lost or unavailable (net/volumes.py): point at the field
        e.data.setdefault("path", where)
        raise
    try:
        session.limits.check_volume_bytes(loaded.nbytes, path=where)
    except LimitExceeded:
        session.free_key(key)
        raise
    return loaded


def add_volume(session: Session, key: str, spec: dict, loaded: LoadedVolume) -> dict:
    """Give the connection a volume id for a loaded volume; the ``volume.open``/``commit`` result."""
    if session.closed:  # the connection went away while the file loaded
        session.free_key(key)
        raise UnknownId("volume", key)
    try:  # again: concurrent opens all passed the check before their loads
        session.check_volume_count()
    except LimitExceeded:
        session.free_key(key)
        raise
    vid = new_id("v")
    session.volumes[vid] = OpenVolume(vid, key, spec, loaded)
    return {"id": vid, "info": loaded.info}


@method("volume.info", params="volume.json#/$defs/id_params", result="volume.json#/$defs/info")
async def volume_info(session: Session, params: dict) -> dict:
    return session.volume(params["id"], "/params/id").loaded.info


@method("volume.close", params="volume.json#/$defs/id_params", result="volume.json#/$defs/close_result")
async def volume_close(session: Session, params: dict) -> dict:
    vid = params["id"]
    session.volume(vid, "/params/id")
    # Scenes cannot outlive their volume: closing it deletes them (and their streams).
    for sid in [s.id for s in session.scenes.values() if s.volume_id == vid]:
        session.delete_scene(sid)
    session.release_volume(vid)
    return {}


@method("volume.upload", params="volume.json#/$defs/upload_params", result="volume.json#/$defs/upload_result",
        checks=("volume_bytes",))
async def volume_upload(session: Session, params: dict) -> dict:
    session.check_volume_count()
    limits = session.limits
    x, y, z = (int(d) for d in params["dims"])
    dtype = params["dtype"]
    nbytes = x * y * z * ITEMSIZE[dtype]
    limits.check_volume_bytes(nbytes, path="/params/dims")  # also in the core; kept for direct callers
    uid = new_id("u")
    path = session.services.uploads_dir / f"{uid}.raw"

    def create() -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as fh:
            fh.truncate(nbytes)  # sparse: chunks land at their offsets in any order

    await asyncio.to_thread(create)
    session.uploads[uid] = Upload(uid, params["name"], (x, y, z), dtype,
                                  tuple(float(s) for s in params.get("spacing", (1.0, 1.0, 1.0))),  # type: ignore[arg-type]
                                  params.get("endian", "little"), nbytes, limits.upload_chunk_bytes, path)
    return {"upload": uid, "bytes": nbytes, "chunk_bytes": limits.upload_chunk_bytes}


async def upload_chunk(session: Session, header: dict, payload: bytes) -> None:
    """One binary upload chunk (header already valid against ``binary.json#/$defs/upload``)."""
    up = session.uploads.get(header["upload"])
    if up is None:
        raise UnknownId("upload", header["upload"], path="/upload")
    offset = int(header["offset"])
    if offset % up.chunk or offset >= up.nbytes:
        raise UploadError(f"upload {up.id}: offset {offset} must be a multiple of chunk_bytes={up.chunk} "
                          f"below {up.nbytes}", path="/offset", data={"upload": up.id})
    expected = min(up.chunk, up.nbytes - offset)
    if len(payload) != expected:
        raise UploadError(f"upload {up.id}: chunk at offset {offset} has {len(payload)} bytes, "
                          f"expected {expected}", data={"upload": up.id, "offset": offset})

    def write() -> None:
        fd = os.open(up.path, os.O_WRONLY)
        try:
            os.pwrite(fd, payload, offset)
        finally:
            os.close(fd)

    await asyncio.to_thread(write)
    up.received.add(offset // up.chunk)


@method("volume.commit", params="volume.json#/$defs/commit_params", result="volume.json#/$defs/opened",
        concurrent=True)
async def volume_commit(session: Session, params: dict) -> dict:
    uid = params["upload"]
    up = session.uploads.get(uid)
    if up is None:
        raise UnknownId("upload", uid, path="/params/upload")
    missing = sorted(set(range(up.n_chunks)) - up.received)
    if missing:
        raise UploadError(f"upload {uid}: {len(missing)} of {up.n_chunks} chunks missing "
                          f"(first at offset {missing[0] * up.chunk}); send them, then commit again",
                          path="/params/upload", data={"missing": len(missing)})
    del session.uploads[uid]  # it counted against max_volumes_per_connection already
    key = f"upload:{uid}"
    spec = {"raw": {"path": str(up.path), "dims": list(up.dims), "dtype": up.dtype,
                    "spacing": list(up.spacing), "endian": up.endian}}
    try:
        loaded = await acquire(session, key, spec, "/params/upload", is_file=True,
                               on_free=lambda: session.remove_file(up.path), name=up.name)
    except BadVolume as e:
        session.remove_file(up.path)
        text = e.message.replace(str(up.path), repr(up.name))
        raise UploadError(f"upload {uid} is not a valid volume: {text}", path="/params/upload") from None
    return add_volume(session, key, spec, loaded)
