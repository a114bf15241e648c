"""volume/loaded.py: the worker's volumes — single-flight loads across lanes, LRU, evictions handed back."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from volserve.volume import Volume, VolumeError
from volserve.volume.loaded import LoadedVolumes


def _vol(v: int = 0) -> Volume:
    return Volume(np.full((2, 2, 2), v, np.uint8))


def test_two_lanes_asking_for_one_key_load_it_once():
    store = LoadedVolumes(4)
    calls = []
    started = threading.Event()

    def slow_load():
        calls.append(threading.current_thread().name)
        started.set()
        time.sleep(0.3)
        return _vol(1)

    got = {}
    io = threading.Thread(target=lambda: got.setdefault("io", store.get("k", slow_load, evict=False)[0]), name="io")
    io.start()
    started.wait(2)
    t0 = time.monotonic()
    got["main"] = store.get("k", slow_load)[0]          # waits for the io lane's load instead of reading again
    io.join()
    assert calls == ["io"] and store.loads == 1 and got["io"] is got["main"]
    assert time.monotonic() - t0 < 0.5


def test_a_slow_load_does_not_block_other_keys():
    store = LoadedVolumes(4)
    store.get("ready", lambda: _vol(2))
    release = threading.Event()
    t = threading.Thread(target=lambda: store.get("stuck", lambda: (release.wait(5), _vol(3))[1], evict=False))
    t.start()
    time.sleep(0.05)
    t0 = time.monotonic()
    assert store.get("ready", lambda: pytest.fail("reloaded"))[0].data[0, 0, 0] == 2
    assert time.monotonic() - t0 < 0.1
    release.set()
    t.join()


def test_a_failed_load_fails_its_waiters_and_is_not_kept():
    store = LoadedVolumes(4)
    gate = threading.Event()
    errors = []

    def bad():
        gate.wait(2)
        raise VolumeError("broken file")

    def ask(who: str) -> None:
        try:
            store.get("k", bad)
        except VolumeError as e:
            errors.append((who, str(e)))

    owner = threading.Thread(target=ask, args=("owner",))
    owner.start()
    time.sleep(0.05)
    waiter = threading.Thread(target=ask, args=("waiter",))
    waiter.start()
    time.sleep(0.05)
    gate.set()
    owner.join()
    waiter.join()
    assert sorted(errors) == [("owner", "broken file"), ("waiter", "broken file")] and "k" not in store
    assert store.get("k", lambda: _vol(5))[0].data[0, 0, 0] == 5   # the next try loads again


def test_evictions_are_returned_and_only_where_allowed():
    store = LoadedVolumes(2)
    a, _ = store.get("a", lambda: _vol(1))
    store.get("b", lambda: _vol(2))
    _, evicted = store.get("c", lambda: _vol(3), evict=False)  # the io lane: holds 3 for now
    assert evicted == [] and len(store) == 3
    _, evicted = store.get("b", lambda: _vol(9))             # the main lane trims, oldest first
    assert evicted == [a] and len(store) == 2 and "a" not in store
    assert store.pop("b") is not None and store.pop("b") is None
