"""Layered splatting (thesis ch. 5) as a plan.

Layers are the voxel slices perpendicular to the major axis of the view. Every effective
voxel is splatted exactly once, into its own layer, with the pre-computed oriented
footprint of the separable cubic kernel (Eq. 5.2) for the ray direction through it (one
of 29^2 images of 64^2, chosen in the vertex shader). The parts of a kernel inside the
neighbouring layers are not splatted: each layer is composited kappa-corrected from its
two neighbours (kappa = 0.09375, 0.8125, 0.09375, derived from the kernel), which is why
three layers are in flight, round robin: layer i is composited after layer i + 1 has been
splatted. Front to back with opacity culling of finished pixels (``render.ert``), classified
per pixel and composited with exponential extinction (Eq. 5.4) or alpha (Eq. 5.3). Voxels the
TF makes transparent are removed (``render.skip_empty``); the buckets are rebuilt only when
the major axis changes (45 degrees). ``render.step`` does not apply: a layer is one voxel.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ...splat.nodes import AxisBuckets, SheetTarget
from ..plan import FrameRequest, Plan, VolumeMeta
from . import splat_passes as sp

if TYPE_CHECKING:
    from ..scene import Scene

DESCRIPTION = ("Layered splatting (thesis ch. 5): one cubic-kernel splat per visible voxel into its own "
               "axis-aligned layer, kappa-corrected from the neighbouring layers, front to back with opacity culling")
from .slicing import COMPOSITING  # noqa: E402

#: Layers in flight: the previous, the current and the next.
SLOTS = 3


def plan(scene: "Scene", volume: VolumeMeta, request: FrameRequest) -> Plan:
    s = sp.setup(scene, volume, request)
    axis, sign = sp.major_axis(s.fwd, s.spacing)
    ua, va = sp.in_plane_axes(axis)
    source = AxisBuckets(sp.effective_splats(scene, volume, s.opts, sp.REACH_LAYERED), axis)
    slots = [SheetTarget(s.width, s.height, f"layer{i}", s.formats) for i in range(SLOTS)]
    count = s.dims[axis]
    order = list(range(count)) if sign > 0 else list(range(count - 1, -1, -1))

    def sheet(k: int) -> sp.Sheet:
        return sp.Sheet(sp.unit(axis), sp.unit(ua), sp.unit(va), float(k), 0.5)

    def splat(j: int):
        """Splat the j-th layer of the traversal into its slot (an empty, cleared slot past the ends)."""
        k = order[j] if 0 <= j < count else (order[0] - sign if j < 0 else order[-1] + sign)
        lo, hi = (k, k) if 0 <= j < count else (0, -1)
        return sp.splat_pass(s, f"splat layer {k}", sheet(k), source, lo, hi, slots[j % SLOTS], "cubic")

    passes = [splat(-1), splat(0)]
    for j in range(count):
        passes.append(splat(j + 1))
        passes.append(sp.composite_pass(s, f"composite layer {order[j]}", sheet(order[j]), slots[j % SLOTS],
                                        (slots[(j - 1) % SLOTS], slots[(j + 1) % SLOTS])))
    return sp.framed(s, passes, request.interactive)
