"""Axis-aligned sheet-buffer splatting (Westover 1990; thesis 2.5.2) as a plan.

Sheets are index-space planes perpendicular to the major axis of the view (the voxel axis
with the smallest angle to it), ``render.step`` voxels of the smallest spacing apart (1 is
Westover's one sheet per voxel slice). Every voxel puts the slabs of its radius-2 Gaussian
(Eq. 5.1) onto the sheets they touch: the in-plane disk footprint times the slab's share of
the kernel (1D cumulative table), so a voxel is splatted ~(4 / step + 1) times. The buckets
are the voxels' slices along the major axis (O(n) counting sort), so they are rebuilt only
when that axis changes (a 45-degree boundary, the orientation flip that makes axis-aligned
sheets "pop"); within a sector an orbit rebuilds nothing. Post-classification: sheets hold
(sum w s, sum w) and are classified per pixel. No jitter (sheets sit at fixed depths).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from ...splat.nodes import AxisBuckets, SheetTarget
from ..plan import FrameRequest, Plan, VolumeMeta
from . import splat_passes as sp

if TYPE_CHECKING:
    from ..scene import Scene

DESCRIPTION = ("Axis-aligned sheet-buffer splatting (Westover): Gaussian radius 2 kernel slabs onto sheets "
               "render.step apart along the major axis, post-classified, composited front to back")
#: The forms a front-to-back blend composites (as the slicing renderer): extinction and alpha.
from .slicing import COMPOSITING  # noqa: E402


def sheets(s: sp.Setup) -> tuple[int, int, float, int]:
    """(axis, sign, spacing in index units, sheet count) of the sheet stack."""
    axis, sign = sp.major_axis(s.fwd, s.spacing)
    d = sp.world_step(s) / float(s.spacing[axis])
    n = s.dims[axis]
    count = int(math.ceil((n - 1) / d - 0.5)) + 1
    return axis, sign, d, count


def plan(scene: "Scene", volume: VolumeMeta, request: FrameRequest) -> Plan:
    s = sp.setup(scene, volume, request)
    axis, sign, d, count = sheets(s)
    ua, va = sp.in_plane_axes(axis)
    source = AxisBuckets(sp.effective_splats(scene, volume, s.opts, sp.REACH_GAUSSIAN), axis)
    target = SheetTarget(s.width, s.height, "sheet", s.formats)
    reach = 2.0 + 0.5 * d     # a slice within the kernel radius of the sheet's slab
    passes = []
    for k in (range(count) if sign > 0 else range(count - 1, -1, -1)):
        c = k * d
        sheet = sp.Sheet(sp.unit(axis), sp.unit(ua), sp.unit(va), c, 0.5 * d)
        passes.append(sp.splat_pass(s, f"splat {k}", sheet, source, math.floor(c - reach), math.ceil(c + reach),
                                    target, "gaussian"))
        passes.append(sp.composite_pass(s, f"composite {k}", sheet, target))
    return sp.framed(s, passes, request.interactive)
