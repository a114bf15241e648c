"""Volumes as the gateway holds them: shared descriptions, data-directory paths (uploads: uploads.py).

The gateway keeps a volume's description (for ``volume.info``, default cameras and a new
scene's first TF), never its voxels: the render worker loads the voxels from the spec the
gateway sends and describes them (engine op ``describe``), and keeps them for the renders
that follow. So the gateway process imports no OpenCL and no decoder, a file is read once
per process that needs it, and a load that never returns (a FIFO, a stalled network mount)
is abandoned by killing the worker after ``limits.load_timeout_s`` rather than by holding
a gateway thread forever.
"""

from __future__ import annotations

import asyncio
import logging
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Awaitable, Callable

from ..proc.errors import (EngineFailure, EngineValueError, RequestTimeout, WorkerCrashed, WorkerUnavailable)
from ..volume import VolumeError
from ..volume.paths import PathError, resolve_inside
from .errors import (BadVolume, FileNotFound, InternalError, InvalidParams, LimitExceeded, PathOutsideDataDir,
                     RenderFailed)
from .uploads import Upload  # noqa: F401 - the session's uploads; defined with the upload forms

log = logging.getLogger("volserve.net.volumes")

#: The backend's describe: ({key, spec}, timeout seconds) -> {info, extent, nbytes, default_tf}.
Describe = Callable[[dict, "float | None"], Awaitable[dict]]


@dataclass
class LoadedVolume:
    """What the gateway keeps of a volume: its description, not its voxels.

    The worker holds the voxels (loaded from the spec); keeping a second copy here would
    double the memory of every open volume for nothing.
    """

    info: dict
    extent: tuple[float, float, float]
    nbytes: int
    #: The first TF a scene of this volume gets when it names none (tf/auto.py).
    default_tf: dict | None = None

    @classmethod
    def from_description(cls, d: dict, name: str | None = None) -> "LoadedVolume":
        """From the engine's ``describe`` answer; ``name`` replaces the one the worker saw (uploads)."""
        info = dict(d["info"])
        if name is not None:
            info["name"] = name
        return cls(info, tuple(float(e) for e in d["extent"]), int(d["nbytes"]),  # type: ignore[arg-type]
                   default_tf=d.get("default_tf"))


async def describe_in_worker(describe: Describe, key: str, spec: dict, timeout_s: float | None,
                             name: str | None = None) -> LoadedVolume:
    """Ask the worker for a volume's description; its failures become VolumeErrors or wire errors.

    Raises:
        VolumeError: the volume cannot be read (the handler names the file for the client).
        LimitExceeded: the load ran past ``timeout_s`` (``load_timeout_s``); the worker was restarted.
        BadVolume: the worker died while reading it.
        RenderFailed: no worker is available (reason ``worker unavailable``).
        InternalError: a bug in the engine (traceback in the log, id to the client).
    """
    t0 = time.monotonic()
    try:
        return LoadedVolume.from_description(await describe({"key": key, "spec": spec}, timeout_s), name)
    except EngineValueError as e:
        raise VolumeError(str(e)) from None
    except RequestTimeout as e:
        waited = round(time.monotonic() - t0, 1)
        raise LimitExceeded("load_timeout_s", waited, timeout_s, message=(
            f"reading the volume took longer than load_timeout_s={timeout_s:g} s and was abandoned (the file may "
            "be a FIFO or device, on a stalled network mount, or too slow to decode); the render worker was "
            f"restarted ({e})")) from None
    except WorkerCrashed as e:
        raise BadVolume(f"the render worker died while reading the volume ({e}); it may not fit the worker's "
                        "memory or may trip a reader bug", reason="worker crashed") from None
    except WorkerUnavailable as e:
        raise RenderFailed(f"no render worker is available to read the volume: {e}",
                           reason="worker unavailable") from None
    except EngineFailure as e:
        error_id = uuid.uuid4().hex[:12]
        log.error("internal error %s describing %s in the worker: %s\n%s", error_id, key, e, e.child_traceback)
        raise InternalError(error_id) from None


@dataclass
class _Entry:
    load: asyncio.Task
    refs: int
    on_free: Callable[[], None] | None


class VolumeCache:
    """Volume descriptions shared between sessions, keyed by what defines them, reference counted.

    Two sessions opening the same file share one description (and the worker's one
    loaded volume and texture, because the key is the same); the last release frees it
    and tells the worker. The describe runs in its own task, so a requester that goes
    away (connection closed) does not cancel it for the others waiting on the same key.
    """

    def __init__(self) -> None:
        self._entries: dict[str, _Entry] = {}

    def __len__(self) -> int:
        return len(self._entries)

    async def acquire(self, key: str, spec: dict, describe: Describe, *, timeout_s: float | None = None,
                      on_free: Callable[[], None] | None = None, name: str | None = None) -> LoadedVolume:
        """The description of the volume ``key``, asking the worker (``describe``) if nobody holds it.

        Every successful or failed acquire takes one reference; a failed one gives it back itself.
        Raises what :func:`describe_in_worker` raises.
        """
        entry = self._entries.get(key)
        if entry is None:
            task = asyncio.ensure_future(describe_in_worker(describe, key, spec, timeout_s, name))
            entry = self._entries[key] = _Entry(task, 0, on_free)
            task.add_done_callback(lambda t, k=key: self._settled(k, t))
        entry.refs += 1
        try:
            return await asyncio.shield(entry.load)
        except BaseException:
            self.release(key)
            raise

    def _settled(self, key: str, task: asyncio.Task) -> None:
        # A failed load must not stay cached: the next open tries again (the file may be fixed).
        if task.cancelled() or task.exception() is not None:
            entry = self._entries.get(key)
            if entry is not None and entry.load is task:
                del self._entries[key]

    def release(self, key: str) -> bool:
        """Drop one reference; True when it was the last (the caller tells the worker)."""
        entry = self._entries.get(key)
        if entry is None:
            return False
        entry.refs -= 1
        if entry.refs > 0:
            return False
        del self._entries[key]
        if not entry.load.done():
            entry.load.cancel()  # nobody waits any more: the worker is told to stop (and its answer dropped)
        if entry.on_free is not None:
            entry.on_free()
        return True


def resolve_data_path(data_dir: Path, rel: str) -> Path:
    """Resolve a client path inside the data directory (through volume/paths.py, as readers do).

    Symlinks are followed before the check, so a link pointing out of the data
    directory is refused like ``../``.

    Raises:
        InvalidParams (-32602: NUL, lone surrogate, name too long), PathOutsideDataDir (-32003),
        FileNotFound (-32004: missing, symlink loop, unreadable).
    """
    try:
        return resolve_inside(data_dir, rel, must_exist=True)
    except PathError as e:
        if e.kind == "outside":
            raise PathOutsideDataDir(f"{rel!r} is outside the data directory; give a path relative to it "
                                     "(volume.list shows what is there)") from None
        if e.kind == "bad name":
            raise InvalidParams(f"/params/path: {e}", path="/params/path", reason="bad name") from None
        if e.kind == "missing":
            raise FileNotFound(f"{rel!r}: no such file or folder in the data directory "
                               "(volume.list shows what is there)") from None
        raise FileNotFound(f"{rel!r}: {str(e).split(': ', 1)[-1]}", reason=e.kind) from None
