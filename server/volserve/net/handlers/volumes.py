"""``volume.*``: list the data directory, open files and synthetic volumes, uploads, close.

The gateway keeps a volume's description (:class:`~volserve.net.volumes.LoadedVolume`),
never its voxels: the render worker loads and describes them (``backend.describe``) from
the spec that every render request carries again.
"""

from __future__ import annotations

import asyncio
import errno
import json
import logging
import os
import shutil
from typing import Callable

from ...volume import VolumeError
from ...volume.readers import list_datasets
from ...volume.synthetic import describe_synthetic
from ..errors import (BadVolume, Cancelled, InvalidParams, LimitExceeded, RpcError, StorageFull, UnknownId,
                      UploadError)
from ..protocol import ITEMSIZE, current_request
from ..session import OpenVolume, Session, new_id, render_error
from ..uploads import cancel_load, file_upload, raw_upload, remove_tree, track_load, upload_bytes
from ..volumes import LoadedVolume, resolve_data_path
from . import method

log = logging.getLogger("volserve.net.session")


@method("volume.list", params="volume.json#/$defs/list_params", result="volume.json#/$defs/list_result",
        concurrent=True)
async def volume_list(session: Session, params: dict) -> dict:
    try:
        datasets = await session.services.in_files(list_datasets, session.services.data_dir,
                                                   timeout=session.limits.load_timeout_s,
                                                   what="listing the data directory")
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
        if "orientation" in params:
            codes = axis_codes_param(params["orientation"])
            spec["options"] = {"orientation": codes}
            key += f":axes={codes}"   # the same file with other axes is another volume
    else:
        synth = params["synthetic"]
        key = "synthetic:" + json.dumps(synth, sort_keys=True, separators=(",", ":"))
        spec = {"synthetic": synth}
        where = "/params/synthetic"
    loaded = await cancellable(session, acquire(session, key, spec, where, is_file="path" in params),
                               what=f"opening {params.get('path') or 'the synthetic volume'}", where=where)
    return add_volume(session, key, spec, loaded)


def axis_codes_param(codes: str) -> str:
    """``volume.open``'s ``orientation``: three letters, one per patient axis (the schema checks the letters)."""
    codes = codes.upper()
    if sorted("LRPASI".index(c) // 2 for c in codes) != [0, 1, 2]:
        raise InvalidParams(f"/params/orientation: {codes!r} names a patient axis twice; give one of L/R, "
                            "one of P/A and one of S/I, in the order of the voxel axes i, j, k (e.g. RPI)",
                            path="/params/orientation", reason="orientation")
    return codes


async def cancellable(session: Session, load, what: str, where: str, keys: tuple[str, ...] = ()) -> LoadedVolume:
    """Await ``load`` where ``volume.cancel`` can stop it: by this request's id, or by ``keys``.

    Raises:
        Cancelled: volume.cancel stopped it (the shared load lost this reference; the worker
            is told to stop when nobody else waits for it).
    """
    fut = asyncio.ensure_future(load)
    req = current_request.get(None)
    if req is not None and not req.notification:
        track_load(session, "request:" + json.dumps(req.id), fut)
    for key in keys:
        track_load(session, key, fut)
    try:
        return await fut
    except asyncio.CancelledError:
        task = asyncio.current_task()
        if task is not None and task.cancelling():
            fut.cancel()
            raise  # the connection went away: no answer to give
        raise Cancelled(f"{what} was cancelled (volume.cancel)", path=where) from None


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


@method("volume.probe", params="volume.json#/$defs/probe_params", result="volume.json#/$defs/probe_result",
        concurrent=True)
async def volume_probe(session: Session, params: dict) -> dict:
    """Values under world points (the cursor on a slice view), in data units: the render worker
    holds the voxels (volume/probe.py); the gateway only forwards the points."""
    vol = session.volume(params["id"], "/params/id")
    request = {"volume": {"key": vol.key, "spec": vol.spec}, "points": params["points"],
               "interpolation": params.get("interpolation", "linear")}
    try:
        return await session.services.backend.probe(request)
    except asyncio.CancelledError:
        raise
    except BaseException as e:  # noqa: BLE001 - mapped to a wire error
        raise render_error(e) from None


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
    """Raw voxels (dims, dtype) or files the worker parses with the readers of volume.open (files)."""
    session.check_volume_count()
    limits = session.limits
    uid = new_id("u")
    uploads = session.services.uploads_dir
    if "files" in params:
        limits.check_upload_files(len(params["files"]), sum(int(f["bytes"]) for f in params["files"]),
                                  path="/params/files")  # also in the core; kept for direct callers
        up = file_upload(uid, params, limits.upload_chunk_bytes, uploads)
        where = "/params/files"
    else:
        if "raw" in params:
            raise InvalidParams("/params/raw: describes a raw file of a files upload; raw voxels give dims and dtype",
                                path="/params/raw", reason="upload form")
        up = raw_upload(uid, params, ITEMSIZE[params["dtype"]], limits.upload_chunk_bytes, uploads)
        limits.check_volume_bytes(up.nbytes, path="/params/dims")  # also in the core; kept for direct callers
        where = "/params/dims"
    held = upload_bytes(session)
    if held + up.nbytes > limits.max_upload_bytes_per_connection:
        raise LimitExceeded("max_upload_bytes_per_connection", held + up.nbytes,
                            limits.max_upload_bytes_per_connection, path=where, message=(
                                f"this upload ({up.nbytes} bytes) and the {held} bytes this connection already keeps "
                                f"in uploads exceed max_upload_bytes_per_connection="
                                f"{limits.max_upload_bytes_per_connection}; close an uploaded volume first"))
    check_storage(session, up.nbytes, where)
    try:
        await session.services.in_files(up.create)
    except OSError as e:
        session.services.background(session.services.in_files(remove_tree, up.root))
        raise storage_error(e, up.id, where) from None
    session.uploads[uid] = up
    return up.result()


def check_storage(session: Session, nbytes: int, where: str) -> None:
    """Server-wide: the uploads of every connection within max_upload_bytes_total, and room on the
    disk for this one plus upload_free_reserve_bytes; -32009 otherwise, before a byte is written."""
    limits = session.limits
    total = session.services.upload_bytes_total()
    if total + nbytes > limits.max_upload_bytes_total:
        raise StorageFull(f"uploads of all connections would hold {total + nbytes} bytes, more than "
                          f"max_upload_bytes_total={limits.max_upload_bytes_total}; try again later or close "
                          "uploaded volumes", path=where, reason="quota",
                          data={"limit": "max_upload_bytes_total", "value": total + nbytes,
                                "max": limits.max_upload_bytes_total})
    uploads = session.services.uploads_dir
    try:
        free = shutil.disk_usage(uploads if uploads.exists() else uploads.parent).free
    except OSError:
        return
    if nbytes + limits.upload_free_reserve_bytes > free:
        raise StorageFull(f"the server's disk has {free} bytes free, not enough for {nbytes} bytes and the "
                          f"reserve of upload_free_reserve_bytes={limits.upload_free_reserve_bytes}",
                          path=where, reason="disk", data={"free": free, "bytes": nbytes})


def storage_error(e: OSError, upload: str, where: str | None, offset: int | None = None) -> RpcError:
    """ENOSPC/EDQUOT -> -32009 naming the upload (and chunk); other OS errors stay internal."""
    if e.errno not in (errno.ENOSPC, errno.EDQUOT):
        raise e
    at = "" if offset is None else f" at offset {offset}"
    data: dict = {"upload": upload, "errno": errno.errorcode.get(e.errno, str(e.errno))}
    if offset is not None:
        data["offset"] = offset
    return StorageFull(f"upload {upload}: the server's disk is full ({os.strerror(e.errno)}){at}; the chunk was "
                       "not stored, send it again once space is free (or volume.cancel the upload)",
                       path=where, reason="disk full", data=data)


async def upload_chunk(session: Session, header: dict, payload: bytes) -> None:
    """One binary upload chunk (header already valid against ``binary.json#/$defs/upload``)."""
    up = session.uploads.get(header["upload"])
    if up is None:
        raise UnknownId("upload", header["upload"], path="/upload")
    if up.committing is not None:
        raise UploadError(f"upload {up.id} is committed; the server reads it now and takes no more chunks",
                          path="/upload", data={"upload": up.id})
    offset = int(header["offset"])
    if offset % up.chunk or offset >= up.nbytes:
        raise UploadError(f"upload {up.id}: offset {offset} must be a multiple of chunk_bytes={up.chunk} "
                          f"below {up.nbytes}", path="/offset", data={"upload": up.id})
    expected = min(up.chunk, up.nbytes - offset)
    if len(payload) != expected:
        raise UploadError(f"upload {up.id}: chunk at offset {offset} has {len(payload)} bytes, "
                          f"expected {expected}", data={"upload": up.id, "offset": offset})
    try:
        await session.services.in_files(up.write, offset, payload)
    except OSError as e:
        raise storage_error(e, up.id, "/offset", offset) from None
    up.received.add(offset // up.chunk)


@method("volume.commit", params="volume.json#/$defs/commit_params", result="volume.json#/$defs/opened",
        concurrent=True)
async def volume_commit(session: Session, params: dict) -> dict:
    uid = params["upload"]
    up = session.uploads.get(uid)
    if up is None:
        raise UnknownId("upload", uid, path="/params/upload")
    if up.committing is not None:
        raise UploadError(f"upload {uid} is being committed already", path="/params/upload", reason="committing")
    missing = sorted(set(range(up.n_chunks)) - up.received)
    if missing:
        raise UploadError(f"upload {uid}: {len(missing)} of {up.n_chunks} chunks missing "
                          f"(first at offset {missing[0] * up.chunk}); send them, then commit again",
                          path="/params/upload", data={"missing": len(missing)})
    key = f"upload:{uid}"
    spec = dict(up.spec, upload_bytes=up.nbytes)
    root = up.root

    def remove() -> None:
        session.services.background(session.services.in_files(remove_tree, root))

    up.committing = asyncio.get_running_loop().create_future()  # chunks are refused from now on
    try:
        loaded = await cancellable(session, acquire(session, key, spec, "/params/upload", is_file=True,
                                                    on_free=remove, name=up.name),
                                   what=f"reading upload {uid} ({up.name!r})", where="/params/upload",
                                   keys=(f"upload:{uid}",))
    except BadVolume as e:
        remove()
        text = e.message.replace(str(root) + os.sep, "").replace(str(root), repr(up.name))
        raise UploadError(f"upload {uid} is not a valid volume: {text}", path="/params/upload") from None
    except BaseException:
        remove()  # a failed or cancelled load keeps no cache entry, so nothing else frees the files
        raise
    finally:
        up.committing.cancel()
        session.uploads.pop(uid, None)  # spent either way; it counted against max_volumes_per_connection
    return add_volume(session, key, spec, loaded)


@method("volume.cancel", params="volume.json#/$defs/cancel_params", result="volume.json#/$defs/cancel_result")
async def volume_cancel(session: Session, params: dict) -> dict:
    """Stop an upload (bytes still arriving: it is dropped with its files) or a load in flight
    (a commit reading the upload, a volume.open): that call answers −32008."""
    if "upload" in params:
        uid = params["upload"]
        up = session.uploads.get(uid)
        if up is None:
            raise UnknownId("upload", uid, path="/params/upload")
        if up.committing is None:
            del session.uploads[uid]
            session.services.background(session.services.in_files(remove_tree, up.root))
            return {"cancelled": True, "phase": "upload"}
        up.cancelled = True
        return {"cancelled": cancel_load(session, f"upload:{uid}"), "phase": "loading"}
    stopped = cancel_load(session, "request:" + json.dumps(params["request"]))
    return {"cancelled": stopped, "phase": "loading" if stopped else "none"}
