"""The resource graph's cache: typed node keys, LRU eviction under byte budgets, per-kind counters.

A node (``render/nodes.py``) is a frozen dataclass whose fields are its key — what defines
the resource, never its contents — and which declares its inputs (other nodes) and one
``build(ctx, *inputs)``. Looking a node up changes no state but the LRU order and the
counters (builds, hits, evictions per kind), which let tests say "orbiting rebuilt nothing".

No GL import here: the cache stores whatever ``build`` returns and frees it through its
``release`` method, so plans and tests of the eviction rules run without a context.
"""

from __future__ import annotations

from collections import Counter, OrderedDict
from contextlib import contextmanager
from dataclasses import dataclass, field, fields
from typing import Any, Callable, ClassVar, Iterator, Mapping

import numpy as np

#: Default GPU budget: four 256^3 16-bit volumes with their half-float gradient fields
#: (4 x (32 + 96) MiB) plus LUTs, maps, programs and a few float frame targets fit, and
#: so does one 512^3 float volume; small enough for a shared 4 GiB card.
DEFAULT_GPU_BYTES = 1536 * 2**20
#: Default host budget: min-max bricks (8 bytes per 512 voxels) and TF tables (4096 x 40
#: bytes) are small; 256 MiB holds them for hundreds of volume/TF pairs.
DEFAULT_HOST_BYTES = 256 * 2**20
#: What a compiled program is charged: driver code and state of a few hundred KiB on
#: llvmpipe; only its order of magnitude matters, so that programs count at all.
PROGRAM_BYTES = 256 * 2**10

MEMORIES = ("gpu", "host")


class BuildContext:
    """What builds read: the GL context and the objects the current frame's versions name.

    A node's key holds versions only; the frame that asks for it supplies the volume and
    TF those versions stand for (``volumes``/``tfs``: version -> object).
    """

    def __init__(self, gl: Any = None, volumes: Mapping[int, Any] | None = None,
                 tfs: Mapping[int, Any] | None = None) -> None:
        self.gl = gl
        self.volumes = dict(volumes or {})
        self.tfs = dict(tfs or {})

    def volume(self, version: int) -> Any:
        try:
            return self.volumes[version]
        except KeyError:
            raise LookupError(f"no volume of version {version} in this frame") from None

    def tf(self, version: int) -> Any:
        try:
            return self.tfs[version]
        except KeyError:
            raise LookupError(f"no TF of version {version} in this frame") from None


@dataclass(frozen=True)
class Node:
    """Base of resource nodes. Subclasses are frozen dataclasses: their fields are the key.

    A field named ``volume`` holds a volume version; it is what :meth:`ResourceCache.drop_volume`
    matches (no other field, however equal its number, makes a node depend on a volume).
    """

    kind: ClassVar[str] = "node"
    memory: ClassVar[str] = "gpu"

    def inputs(self) -> tuple["Node", ...]:
        return ()

    def build(self, ctx: BuildContext, *inputs: Any) -> Any:
        raise NotImplementedError(f"{type(self).__name__}.build")

    def nbytes(self, value: Any) -> int:
        return size_of(value)

    def depends_on_volume(self, version: int) -> bool:
        """True when this node or any of its inputs (transitively) is keyed by that volume version."""
        own = any(f.name == "volume" and getattr(self, f.name) == version for f in fields(self))
        return own or any(i.depends_on_volume(version) for i in self.inputs())


def size_of(value: Any) -> int:
    """Bytes a built value holds: numpy arrays, GL textures, objects with ``nbytes``."""
    if isinstance(value, np.ndarray):
        return int(value.nbytes)
    n = getattr(value, "nbytes", None)
    if isinstance(n, (int, np.integer)):
        return int(n)
    size, comps, dtype = getattr(value, "size", None), getattr(value, "components", None), getattr(value, "dtype", None)
    if size is not None and comps is not None and dtype is not None:  # moderngl Texture / Texture3D
        texels = int(np.prod(size))
        return texels * int(comps) * _DTYPE_BYTES.get(str(dtype), 4)
    return 0


_DTYPE_BYTES = {"f1": 1, "u1": 1, "i1": 1, "f2": 2, "u2": 2, "i2": 2, "nu2": 2, "ni2": 2, "f4": 4, "u4": 4, "i4": 4}


@dataclass
class _Entry:
    value: Any
    nbytes: int
    memory: str


@dataclass
class CacheStats:
    builds: Counter = field(default_factory=Counter)
    hits: Counter = field(default_factory=Counter)
    evictions: Counter = field(default_factory=Counter)


class ResourceCache:
    """Built resources keyed by node, least recently used first out, within byte budgets.

    Args:
        gpu_bytes: budget for nodes with ``memory = "gpu"`` (textures, programs, targets).
        host_bytes: budget for ``memory = "host"`` nodes (numpy tables and bricks).

    Nodes used by the frame in progress (inside :meth:`frame`) are never evicted: a frame
    whose working set exceeds a budget still renders, and the excess goes when it ends.
    """

    def __init__(self, gpu_bytes: int = DEFAULT_GPU_BYTES, host_bytes: int = DEFAULT_HOST_BYTES) -> None:
        self.budgets = {"gpu": int(gpu_bytes), "host": int(host_bytes)}
        self._entries: OrderedDict[Node, _Entry] = OrderedDict()
        self._used = {m: 0 for m in MEMORIES}
        self._pinned: set[Node] | None = None
        self._stats = CacheStats()

    # counters as plain Counters so tests can diff them
    @property
    def builds(self) -> Counter:
        return self._stats.builds

    @property
    def hits(self) -> Counter:
        return self._stats.hits

    @property
    def evictions(self) -> Counter:
        return self._stats.evictions

    def __contains__(self, node: Node) -> bool:
        return node in self._entries

    def __len__(self) -> int:
        return len(self._entries)

    def used(self, memory: str) -> int:
        return self._used[memory]

    def get(self, node: Node, ctx: BuildContext) -> Any:
        """The built value of ``node``, building it (and missing inputs first) on a miss."""
        entry = self._entries.get(node)
        if entry is not None:
            self._entries.move_to_end(node)
            self._stats.hits[node.kind] += 1
            self._pin(node)
            return entry.value
        inputs = [self.get(i, ctx) for i in node.inputs()]
        value = node.build(ctx, *inputs)
        self._stats.builds[node.kind] += 1
        entry = _Entry(value, int(node.nbytes(value)), node.memory)
        self._entries[node] = entry
        self._used[entry.memory] += entry.nbytes
        self._pin(node)
        self._evict(entry.memory)
        return value

    @contextmanager
    def frame(self) -> Iterator[None]:
        """Pin every node used until the block ends, then evict down to the budgets."""
        outer = self._pinned
        self._pinned = set() if outer is None else outer
        try:
            yield
        finally:
            self._pinned = outer
            if outer is None:
                for memory in MEMORIES:
                    self._evict(memory)

    def drop_volume(self, version: int) -> list[Node]:
        """Release exactly the nodes that depend on volume ``version`` (transitively); returns them."""
        return self.drop(lambda node: node.depends_on_volume(version))

    def drop(self, predicate: Callable[[Node], bool]) -> list[Node]:
        gone = [n for n in self._entries if predicate(n)]
        for node in gone:
            self._remove(node)
        return gone

    def clear(self) -> None:
        self.drop(lambda node: True)

    def stats(self) -> dict:
        return {"builds": dict(self.builds), "hits": dict(self.hits), "evictions": dict(self.evictions),
                "bytes": dict(self._used), "budgets": dict(self.budgets), "entries": len(self._entries)}

    # -- internals ----------------------------------------------------------------------
    def _pin(self, node: Node) -> None:
        if self._pinned is not None:
            self._pinned.add(node)

    def _evict(self, memory: str) -> None:
        if self._used[memory] <= self.budgets[memory]:
            return
        pinned = self._pinned or set()
        for node in [n for n, e in self._entries.items() if e.memory == memory and n not in pinned]:
            if self._used[memory] <= self.budgets[memory]:
                break
            self._remove(node)
            self._stats.evictions[node.kind] += 1

    def _remove(self, node: Node) -> None:
        entry = self._entries.pop(node)
        self._used[entry.memory] -= entry.nbytes
        _release(entry.value)


def _release(value: Any) -> None:
    # GL objects (textures, programs) own driver memory: free them now, not at GC time.
    rel = getattr(value, "release", None)
    if callable(rel):
        rel()
