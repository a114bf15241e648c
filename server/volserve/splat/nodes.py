"""Splatting's resource nodes: effective splats, buckets, footprints and the sheet/layer targets.

Invalidation follows the keys (render/resources.py): the effective splats key on the TF and
the volume (a TF edit rebuilds them, the neighbourhood ranges stay); the buckets key on the
effective splats and the major axis (an orbit that stays inside one 45-degree sector of
axis-aligned sheets rebuilds nothing; view-aligned buckets key on the view direction and
are rebuilt per view, the cost thesis 5.1.1 describes); footprints key on nothing but
their size. Tests read the cache's build counters per ``kind``.

Render targets are nodes too (their key is the size and a slot). A pass samples a target's
texture through :class:`TargetTexture`, which looks the target up when it is bound rather
than holding its texture, so a target evicted and rebuilt never leaves a stale binding.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..render.nodes import TfTable
from ..render.resources import BuildContext, Node
from . import buckets as bk
from . import kernels

#: Records per row of a splat texture (RGBA16UI, one voxel (x, y, z, 0) per texel).
SPLAT_ROW = 4096
#: Entries of the Gaussian slab table (its cumulative integral over [-2, 2]).
SLAB_TABLE_ENTRIES = 1024


@dataclass(frozen=True)
class NeighbourhoodRange(Node):
    """Per voxel (min, max) of the values within ``reach`` voxels: the effective-splat rule's input."""

    volume: int
    reach: int
    kind: ClassVar[str] = "splat_neighbourhood"
    memory: ClassVar[str] = "host"

    def build(self, ctx: BuildContext) -> "RangePair":
        lo, hi = bk.neighbourhood_range(ctx.volume(self.volume).data, self.reach)
        return RangePair(lo, hi)


class RangePair:
    def __init__(self, lo: np.ndarray, hi: np.ndarray) -> None:
        self.lo, self.hi = lo, hi
        self.nbytes = int(lo.nbytes + hi.nbytes)


@dataclass(frozen=True)
class EffectiveSplats(Node):
    """The voxels splatted: those the TF can make visible by the rule of splat/buckets.py
    (``reach`` >= 0), or all of them (``tf`` = 0, ``reach`` = -1: ``render.skip_empty`` off).
    Value: :class:`SplatSet`."""

    tf: int
    volume: int
    reach: int
    kind: ClassVar[str] = "effective_splats"
    memory: ClassVar[str] = "host"

    def inputs(self) -> tuple[Node, ...]:
        if self.reach < 0:
            return ()
        return (TfTable(self.tf, self.volume), NeighbourhoodRange(self.volume, self.reach))

    def build(self, ctx: BuildContext, *inputs: Any) -> "SplatSet":
        volume = ctx.volume(self.volume)
        if self.reach < 0:
            idx = np.arange(volume.data.size, dtype=np.int64)
        else:
            table, ranges = inputs
            idx = bk.effective_indices(ranges.lo, ranges.hi, table.rgba[:, 3], table.domain)
        return SplatSet(bk.voxel_coordinates(idx, volume.dims).astype(np.uint16), volume.data.size)


class SplatSet:
    """(n, 3) uint16 voxel coordinates (x, y, z), raster order; ``total`` voxels in the volume."""

    def __init__(self, coords: np.ndarray, total: int) -> None:
        self.coords = coords
        self.total = int(total)
        self.nbytes = int(coords.nbytes)

    @property
    def count(self) -> int:
        return int(self.coords.shape[0])


@dataclass(frozen=True)
class AxisBuckets(Node):
    """Effective splats bucketed by their slice along ``axis`` (0, 1, 2 = x, y, z), on the GPU."""

    splats: EffectiveSplats
    axis: int
    kind: ClassVar[str] = "splat_buckets"

    def inputs(self) -> tuple[Node, ...]:
        return (self.splats,)

    def build(self, ctx: BuildContext, splats: SplatSet) -> "SplatBuffer":
        dims = ctx.volume(self.splats.volume).dims
        return SplatBuffer(ctx.gl, bk.axis_buckets(splats.coords, dims, self.axis))


@dataclass(frozen=True)
class ViewBuckets(Node):
    """Effective splats bucketed by the view-aligned sheet holding their centre (one per view)."""

    splats: EffectiveSplats
    stack: bk.SheetStack
    kind: ClassVar[str] = "splat_view_buckets"

    def inputs(self) -> tuple[Node, ...]:
        return (self.splats,)

    def build(self, ctx: BuildContext, splats: SplatSet) -> "SplatBuffer":
        return SplatBuffer(ctx.gl, bk.view_buckets(splats.coords, self.stack))


class SplatBuffer:
    """The bucketed voxels as an RGBA16UI texture (record r at texel (r % SPLAT_ROW, r // SPLAT_ROW))
    and their bucket offsets: what an :class:`~volserve.render.plan.InstancedSplats` draws."""

    def __init__(self, gl: Any, b: bk.Buckets) -> None:
        import moderngl
        n = b.coords.shape[0]
        rows = max(1, math.ceil(n / SPLAT_ROW))
        width = SPLAT_ROW if n > SPLAT_ROW else max(n, 1)
        data = np.zeros((rows * width, 4), dtype=np.uint16)
        data[:n, :3] = b.coords
        self.texture = gl.texture((width, rows), 4, data.tobytes(), dtype="u2")
        self.texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.offsets = b.offsets
        self.count = n
        self.nbytes = int(data.nbytes)
        self._buckets = b

    def bucket_range(self, lo: int, hi: int) -> tuple[int, int]:
        return self._buckets.range(lo, hi)

    def use(self, location: int = 0) -> None:
        self.texture.use(location=location)

    def release(self) -> None:
        self.texture.release()


@dataclass(frozen=True)
class GaussianFootprint(Node):
    """The in-plane footprint of Eq. 5.1, ``e^(-2(u^2+v^2))`` over [-2, 2]^2, as an R32F texture."""

    size: int = kernels.FOOTPRINT_SIZE
    kind: ClassVar[str] = "splat_footprints"

    def build(self, ctx: BuildContext) -> Any:
        import moderngl
        img = kernels.gaussian_footprint_image(self.size)
        tex = ctx.gl.texture((self.size, self.size), 1, np.ascontiguousarray(img).tobytes(), dtype="f4")
        tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        tex.repeat_x = tex.repeat_y = False
        return tex


@dataclass(frozen=True)
class GaussianSlabTable(Node):
    """The Gaussian's cumulative slab integral over [-2, 2] (``entries`` x 1, R32F): a sheet's slab
    [t0, t1] of a kernel holds cdf(t1) - cdf(t0) of it."""

    entries: int = SLAB_TABLE_ENTRIES
    kind: ClassVar[str] = "splat_footprints"

    def build(self, ctx: BuildContext) -> Any:
        import moderngl
        t = kernels.GAUSS_RADIUS * (-1.0 + 2.0 * np.arange(self.entries) / (self.entries - 1))
        cdf = kernels.gaussian_slab_cdf(t).astype(np.float32)
        tex = ctx.gl.texture((self.entries, 1), 1, cdf.tobytes(), dtype="f4")
        tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        tex.repeat_x = tex.repeat_y = False
        return tex


@dataclass(frozen=True)
class CubicFootprints(Node):
    """The oriented footprints of the cubic (kernels.oriented_footprints) as an R32F 2D texture array."""

    steps: int = kernels.SHEAR_STEPS
    size: int = kernels.FOOTPRINT_SIZE
    kind: ClassVar[str] = "splat_footprints"

    def build(self, ctx: BuildContext) -> Any:
        import moderngl
        imgs = kernels.oriented_footprints(self.steps, self.size)
        tex = ctx.gl.texture_array((self.size, self.size, imgs.shape[0]), 1,
                                   np.ascontiguousarray(imgs).tobytes(), dtype="f4")
        tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        tex.repeat_x = tex.repeat_y = False
        return tex

    def nbytes(self, value: Any) -> int:
        return self.steps * self.steps * self.size * self.size * 4


#: The latest built buffers of each target node: a view whose target was evicted and rebuilt
#: (views own no memory, so the cache may keep one longer than its target) rebinds through it.
_LIVE: "weakref.WeakValueDictionary[Node, SheetBuffers]" = weakref.WeakValueDictionary()


@dataclass(frozen=True)
class SheetTarget(Node):
    """A float render target for sheets, layers or the compositing accumulator.

    ``formats`` are the colour attachments' component counts (all float32); ``slot`` tells
    apart targets of one size (the three layers in flight, the accumulator). Bound as a
    sampler, the value binds attachment 0; :class:`TargetTexture` binds the others."""

    width: int
    height: int
    slot: str
    formats: tuple[int, ...] = (4,)
    kind: ClassVar[str] = "splat_target"

    def build(self, ctx: BuildContext) -> "SheetBuffers":
        buf = SheetBuffers(ctx.gl, self.width, self.height, self.formats)
        _LIVE[self] = buf
        return buf

    def nbytes(self, value: Any) -> int:
        return self.width * self.height * 4 * sum(self.formats)


class SheetBuffers:
    def __init__(self, gl: Any, width: int, height: int, formats: tuple[int, ...]) -> None:
        import moderngl
        self.colors = [gl.texture((width, height), c, dtype="f4") for c in formats]
        for t in self.colors:
            t.filter = (moderngl.NEAREST, moderngl.NEAREST)
            t.repeat_x = t.repeat_y = False
        self.fbo = gl.framebuffer(color_attachments=self.colors)
        self.released = False

    def use(self, location: int = 0) -> None:
        self.colors[0].use(location=location)

    def release(self) -> None:
        self.released = True
        self.fbo.release()
        for t in self.colors:
            t.release()


@dataclass(frozen=True)
class TargetTexture(Node):
    """Attachment ``attachment`` of a :class:`SheetTarget`, bound as a sampler (a view: owns nothing)."""

    target: SheetTarget
    attachment: int = 0
    kind: ClassVar[str] = "splat_target_view"

    def inputs(self) -> tuple[Node, ...]:
        return (self.target,)

    def build(self, ctx: BuildContext, target: SheetBuffers) -> "_View":
        return _View(self.target, self.attachment, target)

    def nbytes(self, value: Any) -> int:
        return 0


class _View:
    def __init__(self, target: SheetTarget, attachment: int, buffers: SheetBuffers) -> None:
        self.target, self.attachment, self.buffers = target, attachment, buffers

    def use(self, location: int = 0) -> None:
        if self.buffers.released:
            buf = _LIVE.get(self.target)
            if buf is None or buf.released:
                raise LookupError(f"{self.target} is not built: a pass must draw into it before it is sampled")
            self.buffers = buf
        self.buffers.colors[self.attachment].use(location=location)


__all__ = ["AxisBuckets", "CubicFootprints", "EffectiveSplats", "GaussianFootprint", "GaussianSlabTable",
           "NeighbourhoodRange", "SheetTarget", "SplatBuffer", "SplatSet", "TargetTexture", "ViewBuckets"]
