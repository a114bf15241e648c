"""The volumes a worker process holds, by the gateway's key: each loaded once, least recently used out.

Two lanes of the render worker ask for volumes at once (``describe`` in the io lane,
``render`` in the GL lane): a key being loaded by one is waited for by the other rather
than read twice, and a slow load of one key never blocks a lookup of another.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import Future

from .model import Volume


class LoadedVolumes:
    """A thread-safe LRU of volumes with single-flight loads.

    Args:
        capacity: volumes kept; older ones are evicted on the next :meth:`get` that allows it.
    """

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self._volumes: OrderedDict[str, Volume] = OrderedDict()
        self._loading: dict[str, Future] = {}
        self._lock = threading.Lock()
        #: reads (loads that ran), for tests and stats
        self.loads = 0

    def __len__(self) -> int:
        with self._lock:
            return len(self._volumes)

    def __contains__(self, key: str) -> bool:
        with self._lock:
            return key in self._volumes

    def get(self, key: str, load: Callable[[], Volume], evict: bool = True) -> tuple[Volume, list[Volume]]:
        """The volume ``key`` (calling ``load`` unless it is held or being loaded) and the volumes evicted.

        ``evict=False`` keeps everything (the caller is not the thread that may free their
        GL resources); the next ``get`` with ``evict=True`` trims to ``capacity``.
        Evicted volumes are returned, not freed: the caller drops their resources.
        """
        with self._lock:
            vol = self._volumes.get(key)
            if vol is not None:
                self._volumes.move_to_end(key)
                return vol, self._trim() if evict else []
            fut = self._loading.get(key)
            owner = fut is None
            if owner:
                fut = self._loading[key] = Future()
        if not owner:
            vol = fut.result()  # the other lane's load: its error is ours too
            with self._lock:
                return vol, self._trim() if evict else []
        try:
            vol = load()
        except BaseException as e:
            with self._lock:
                del self._loading[key]
            fut.set_exception(e)
            raise
        with self._lock:
            del self._loading[key]
            self.loads += 1
            self._volumes[key] = vol
            evicted = self._trim() if evict else []
        fut.set_result(vol)
        return vol, evicted

    def pop(self, key: str, default: Volume | None = None) -> Volume | None:
        with self._lock:
            return self._volumes.pop(key, default)

    def _trim(self) -> list[Volume]:
        out = []
        while len(self._volumes) > self.capacity:
            out.append(self._volumes.popitem(last=False)[1])
        return out
