"""Derived resources: built lazily, keyed by (kind, params, input versions), with counters.

A resource's key names what defines it, never its contents; checking a key changes no
state. The counters (builds, hits per kind) let tests say "orbiting rebuilt nothing".
"""

from __future__ import annotations

from collections import Counter, OrderedDict
from typing import Any, Callable, Hashable


class ResourceCache:
    """LRU cache of built resources, bounded per kind so old volumes' textures get released."""

    def __init__(self, capacity_per_kind: int = 8) -> None:
        self.capacity = capacity_per_kind
        self._entries: dict[str, OrderedDict[Hashable, Any]] = {}
        self.builds: Counter[str] = Counter()
        self.hits: Counter[str] = Counter()

    def get(self, kind: str, key: Hashable, build: Callable[[], Any]) -> Any:
        entries = self._entries.setdefault(kind, OrderedDict())
        if key in entries:
            entries.move_to_end(key)
            self.hits[kind] += 1
            return entries[key]
        value = build()
        self.builds[kind] += 1
        entries[key] = value
        while len(entries) > self.capacity:
            _, old = entries.popitem(last=False)
            _release(old)
        return value

    def drop(self, predicate: Callable[[str, Hashable], bool]) -> None:
        """Release every entry whose (kind, key) matches, e.g. all resources of a closed volume."""
        for kind, entries in self._entries.items():
            for key in [k for k in entries if predicate(kind, k)]:
                _release(entries.pop(key))

    def stats(self) -> dict:
        return {"builds": dict(self.builds), "hits": dict(self.hits)}


def _release(value: Any) -> None:
    # GL objects (textures, programs) own driver memory: free them now, not at GC time.
    rel = getattr(value, "release", None)
    if callable(rel):
        rel()
