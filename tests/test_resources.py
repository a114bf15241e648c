"""The resource cache: typed keys, dropping a volume's dependants exactly, byte budgets, LRU order."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

from volserve.render.nodes import (EmptySpaceMap, FrameTarget, GradientField, MinMaxBricks, ProgramVariant, TfLut,
                                   TfTable, VolumeTexture)
from volserve.render.resources import BuildContext, Node, ResourceCache


class Blob:
    """A built value of known size that records its release."""

    released: list = []

    def __init__(self, name: str, nbytes: int) -> None:
        self.name, self.nbytes = name, nbytes

    def release(self) -> None:
        Blob.released.append(self.name)


@dataclass(frozen=True)
class Block(Node):
    """A test node: ``size`` bytes of host memory, optionally made from another block."""

    name: str
    size: int = 100
    parent: "Block | None" = None
    kind: ClassVar[str] = "block"
    memory: ClassVar[str] = "host"

    def inputs(self):
        return () if self.parent is None else (self.parent,)

    def build(self, ctx, *inputs):
        return Blob(self.name, self.size)


@pytest.fixture(autouse=True)
def _clear_released():
    Blob.released = []


def _fake_all(cache: ResourceCache, nodes) -> None:
    """Put built-looking values for real node types into the cache without GL or OpenCL."""
    for n in nodes:
        cache._entries[n] = type("E", (), {})()
        e = cache._entries[n]
        e.value, e.nbytes, e.memory = Blob(repr(n), 10), 10, n.memory
        cache._used[n.memory] += 10


def test_dropping_volume_8_keeps_nodes_whose_brick_size_is_8():
    cache = ResourceCache()
    v8, v3 = 8, 3
    doomed = [VolumeTexture(v8), TfTable(tf=5, volume=v8), TfLut(tf=5, volume=v8), MinMaxBricks(v8, 8),
              EmptySpaceMap(tf=5, volume=v8, brick=8), GradientField(v8)]
    kept = [VolumeTexture(v3), MinMaxBricks(v3, 8), EmptySpaceMap(tf=8, volume=v3, brick=8), TfTable(tf=8, volume=v3),
            FrameTarget(8, 8), ProgramVariant("fullscreen.vert", "raycast.frag", (("N_CLIP_PLANES", 8),))]
    _fake_all(cache, doomed + kept)
    gone = cache.drop_volume(8)
    assert set(gone) == set(doomed)
    assert all(n in cache for n in kept) and not any(n in cache for n in doomed)
    assert cache.used("host") + cache.used("gpu") == 10 * len(kept)


def test_dropping_volume_256_keeps_the_256x256_frame_target():
    cache = ResourceCache()
    _fake_all(cache, [FrameTarget(256, 256), VolumeTexture(256), TfLut(tf=256, volume=4)])
    assert cache.drop_volume(256) == [VolumeTexture(256)]
    assert FrameTarget(256, 256) in cache and TfLut(tf=256, volume=4) in cache


def test_typed_keys_with_equal_numbers_are_different_nodes():
    assert VolumeTexture(7) != GradientField(7)
    assert TfTable(tf=1, volume=2) != TfTable(tf=2, volume=1)
    assert len({VolumeTexture(7), GradientField(7), MinMaxBricks(7, 7), FrameTarget(7, 7)}) == 4


def test_drop_is_transitive_through_inputs():
    """A node without a volume field of its own still goes when an input depends on the volume."""

    @dataclass(frozen=True)
    class Derived(Node):
        tf: int
        kind: ClassVar[str] = "derived"

        def inputs(self):
            return (TfTable(self.tf, 42),)

    assert Derived(1).depends_on_volume(42) and not Derived(1).depends_on_volume(1)
    cache = ResourceCache()
    _fake_all(cache, [Derived(1), FrameTarget(42, 42)])
    assert cache.drop_volume(42) == [Derived(1)]


def test_byte_budget_evicts_least_recently_used_first():
    cache = ResourceCache(gpu_bytes=10**9, host_bytes=350)
    ctx = BuildContext()
    a, b, c, d = (Block(n) for n in "abcd")
    for n in (a, b, c):
        cache.get(n, ctx)
    cache.get(a, ctx)                      # a is now the most recently used
    cache.get(d, ctx)                      # 400 > 350: the oldest (b) goes
    assert Blob.released == ["b"]
    assert [n in cache for n in (a, b, c, d)] == [True, False, True, True]
    cache.get(Block("e", size=200), ctx)   # 500 > 350: c, then a
    assert Blob.released == ["b", "c", "a"]
    assert cache.used("host") == 300
    assert cache.stats()["evictions"] == {"block": 3}
    assert cache.stats()["builds"] == {"block": 5} and cache.stats()["hits"] == {"block": 1}


def test_budgets_are_separate_per_memory():
    @dataclass(frozen=True)
    class OnGpu(Block):
        memory: ClassVar[str] = "gpu"
        kind: ClassVar[str] = "gpu_block"

    cache = ResourceCache(gpu_bytes=150, host_bytes=150)
    ctx = BuildContext()
    cache.get(Block("h1"), ctx)
    cache.get(OnGpu("g1"), ctx)
    cache.get(OnGpu("g2"), ctx)            # only the GPU side is over: g1 goes, h1 stays
    assert Blob.released == ["g1"] and Block("h1") in cache
    assert (cache.used("gpu"), cache.used("host")) == (100, 100)


def test_a_frame_keeps_its_working_set_then_trims_to_budget():
    cache = ResourceCache(host_bytes=250)
    ctx = BuildContext()
    with cache.frame():
        for n in "xyz":
            cache.get(Block(n), ctx)
        assert Blob.released == [], "nothing the frame uses is evicted while it runs"
        assert cache.used("host") == 300
    assert Blob.released == ["x"] and cache.used("host") == 200


def test_inputs_build_once_and_count_as_hits_afterwards():
    cache = ResourceCache()
    ctx = BuildContext()
    base = Block("base")
    cache.get(Block("one", parent=base), ctx)
    cache.get(Block("two", parent=base), ctx)
    assert cache.builds["block"] == 3 and cache.hits["block"] == 1


def test_build_context_names_missing_sources():
    ctx = BuildContext(volumes={1: object()})
    with pytest.raises(LookupError, match="volume of version 2"):
        ctx.volume(2)
    with pytest.raises(LookupError, match="TF of version 3"):
        ctx.tf(3)


def test_sizes_of_real_resources(renderer):
    """Frame targets and textures are charged what they hold on the GPU."""
    from volserve.render.camera import framing_camera
    from volserve.render.scene import Scene
    from volserve.volume.synthetic import make_synthetic
    vol = make_synthetic({"kind": "sphere", "size": 16})
    sc = Scene.from_json({"render": {"shading": True}}, default_camera=framing_camera(vol.extent))
    renderer.render(sc, vol, 24, 20)
    e = renderer.cache._entries
    assert e[FrameTarget(24, 20)].nbytes == 24 * 20 * 16
    texel = {"u1": 2, "u2": 2, "i2": 2, "f4": 4}[vol.data.dtype.str[1:]]   # u1 is widened to R16
    assert e[VolumeTexture(vol.version)].nbytes == 16 ** 3 * texel
    assert e[GradientField(vol.version)].nbytes == 16 ** 3 * 3 * 2      # half-float RGB
    assert e[TfTable(sc.versions["tf"], vol.version)].memory == "host"
    assert np.isfinite(renderer.cache.used("gpu"))
