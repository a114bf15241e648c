"""Volumes as the gateway holds them: shared loads, data-directory paths, histograms, uploads.

The gateway keeps a volume's description (for ``volume.info`` and default cameras), never
its voxels: the render worker loads those itself from the spec the gateway sends.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..compute.fields import histogram as cl_histogram
from ..tf.auto import BINS, auto_tf_from_histogram
from ..volume import Volume
from ..volume.paths import PathError, resolve_inside
from .errors import FileNotFound, InvalidParams, PathOutsideDataDir


def histogram_counts(volume: Volume, bins: int = BINS) -> np.ndarray:
    """Counts over the value range, on the OpenCL device (compute/fields.py)."""
    lo, hi = volume.value_range
    return cl_histogram(volume.data, bins=bins, value_range=(lo, hi if hi > lo else lo + 1.0))


def histogram(volume: Volume, bins: int = BINS, counts: np.ndarray | None = None) -> dict:
    """``volume.info`` histogram: counts over the value range and log10(1+count) for display."""
    lo, hi = volume.value_range
    counts = histogram_counts(volume, bins) if counts is None else counts
    return {"bins": np.asarray(counts, dtype=np.int64).tolist(), "range": [lo, hi],
            "log": np.round(np.log10(1.0 + np.asarray(counts, dtype=np.float64)), 5).tolist()}


@dataclass
class LoadedVolume:
    """What the gateway keeps of a volume: its description, not its voxels.

    The worker holds the voxels (it reloads them from the spec); keeping a second copy
    here would double the memory of every open volume for nothing.
    """

    info: dict
    extent: tuple[float, float, float]
    nbytes: int
    #: The first TF a scene of this volume gets when it names none (tf/auto.py).
    default_tf: dict | None = None


def _describe(load: Callable[[], Volume]) -> LoadedVolume:
    """Load, describe, histogram — in a worker thread; the voxels are dropped afterwards."""
    vol = load()
    counts = histogram_counts(vol)  # once: for volume.info and for the first TF
    info = {**vol.describe(), "histogram": histogram(vol, counts=counts)}
    return LoadedVolume(info, tuple(float(e) for e in vol.extent), vol.nbytes,  # type: ignore[arg-type]
                        default_tf=auto_tf_from_histogram(counts, vol.value_range))


@dataclass
class _Entry:
    load: asyncio.Task
    refs: int
    on_free: Callable[[], None] | None


class VolumeCache:
    """Loaded volumes shared between sessions, keyed by what defines them, reference counted.

    Two sessions opening the same file share one load (and the worker's one texture,
    because the key is the same); the last release frees it and tells the worker. The
    load runs in its own task, so a requester that goes away (connection closed) does not
    cancel it for the others waiting on the same key.
    """

    def __init__(self) -> None:
        self._entries: dict[str, _Entry] = {}

    def __len__(self) -> int:
        return len(self._entries)

    async def acquire(self, key: str, load: Callable[[], Volume],
                      on_free: Callable[[], None] | None = None) -> LoadedVolume:
        """The description of the volume ``key``, loading it with ``load`` (in a thread) if needed.

        Every successful or failed acquire takes one reference; a failed one gives it back itself.
        """
        entry = self._entries.get(key)
        if entry is None:
            task = asyncio.ensure_future(asyncio.to_thread(_describe, load))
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


@dataclass
class Upload:
    """A volume arriving in binary chunks at offsets that are multiples of ``chunk``."""

    id: str
    name: str
    dims: tuple[int, int, int]
    dtype: str
    spacing: tuple[float, float, float]
    endian: str
    nbytes: int
    chunk: int
    path: Path
    received: set[int] = field(default_factory=set)

    @property
    def n_chunks(self) -> int:
        return -(-self.nbytes // self.chunk)
