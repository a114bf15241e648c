"""View-aligned sheet-buffer splatting (Mueller & Crawfis 1998; thesis 2.5.2) as a plan.

Sheets are perpendicular to the view direction, ``render.step`` voxels of the smallest
spacing apart (0.5 is the 2x z-supersampling of thesis 5.5; 1 the plain method). As in
index space the kernel is an isotropic Gaussian of radius 2 (Eq. 5.1), a voxel's slab on a
sheet is the in-plane disk footprint times the slab's share of the 1D kernel, which
depends on the voxel's offset from the sheet (the "footprint for any offset" of 2.5.2, a
cumulative table here). The buckets are the sheets holding the voxels' centres (O(n)
counting sort); a sheet draws the run of buckets within the kernel radius. They depend on
the view direction, so every rotation re-sorts (the cost thesis 5.1.1 charges this method)
and there is no orientation flip to pop at. Post-classification as splat_axis.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ...splat.buckets import view_bucket_span, view_stack
from ...splat.nodes import SheetTarget, ViewBuckets
from ..plan import FrameRequest, Plan, VolumeMeta
from . import splat_passes as sp

if TYPE_CHECKING:
    from ..scene import Scene

DESCRIPTION = ("View-aligned sheet-buffer splatting (Mueller & Crawfis): Gaussian radius 2 kernel slabs onto "
               "sheets render.step apart perpendicular to the view (0.5: 2x z-supersampling), post-classified")
from .slicing import COMPOSITING  # noqa: E402


def in_plane(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An orthonormal pair perpendicular to the unit vector n."""
    e = np.eye(3)[int(np.argmin(np.abs(n)))]
    u = np.cross(n, e)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def plan(scene: "Scene", volume: VolumeMeta, request: FrameRequest) -> Plan:
    s = sp.setup(scene, volume, request)
    # World planes fwd . p = const are index planes (spacing * fwd) . x = const'.
    m = s.spacing * s.fwd
    d = sp.world_step(s) / float(np.linalg.norm(m))
    stack = view_stack(m, s.dims, d)
    n = np.asarray(stack.normal)
    u, v = in_plane(n)
    source = ViewBuckets(sp.effective_splats(scene, volume, s.opts, sp.REACH_GAUSSIAN), stack)
    target = SheetTarget(s.width, s.height, "sheet", s.formats)
    span = view_bucket_span(stack.spacing, 2.0)
    passes = []
    for k in range(stack.count):   # n . (ray direction) > 0 for every ray: increasing c is front to back
        sheet = sp.Sheet(stack.normal, tuple(u), tuple(v), stack.centre(k), 0.5 * stack.spacing)
        passes.append(sp.splat_pass(s, f"splat {k}", sheet, source, k - span, k + span, target, "gaussian"))
        passes.append(sp.composite_pass(s, f"composite {k}", sheet, target))
    return sp.framed(s, passes, request.interactive)
