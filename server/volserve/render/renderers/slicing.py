"""3D texture slicing (thesis 1.2) as a plan: view-aligned proxy slices blended front to back, then the background.

Each slice is the plane at one depth along the view direction cut from the (cropped) box;
its fragments sample the volume once, classify with the same TF LUT as the ray caster
(post-classification, tau per reference step) and leave the compositing to the blend
stage ("under" into the float target). Perspective is exact: a fragment's segment is the
slice spacing divided by dot(ray, view), clipped to its ray's interval in the box and the
clip planes, so the sum over slices is the ray's full chord. Neither jitter nor early ray
termination applies: slices sit at fixed depths and blending cannot stop a pixel.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..geometry import box_corners
from ..nodes import ProgramVariant
from ..plan import (UNDER, FrameRequest, FullScreenTriangle, Pass, Plan, ProxySlices, VolumeMeta, frame_size,
                    sorted_defines)
from ..transfer import reference_step
from . import common

if TYPE_CHECKING:
    from ..scene import Scene

DESCRIPTION = "3D texture slicing: view-aligned proxy polygons, post-classified, composited front to back by blending"
COMPOSITING = ("extinction", "alpha_corrected", "alpha_first_order")
#: Beyond the fixed slice spacing: the TF's gradient opacity (include/gradient_opacity.glsl).
FEATURES = ("gradient_opacity",)


def plan(scene: "Scene", volume: VolumeMeta, request: FrameRequest) -> Plan:
    opts = scene.render.for_quality(request.interactive)
    width, height = frame_size(scene, request)
    f = common.Feature()
    eye, t_eye = common.camera(scene, width, height, f, volume)
    lo, hi = common.box(volume, opts, f)
    common.classification(scene, volume, f)
    f.defines[f"COMPOSITING_{opts.compositing.upper()}"] = True
    if opts.skip_empty:
        common.skip_empty(scene, volume, f)
    common.gradient_opacity(scene, volume, opts, f)
    if common.shades(opts):
        common.shading(scene, volume, opts, f)
    common.illumination(scene, volume, opts, f)
    common.clip_planes(opts, f, volume)

    spacing = opts.step * reference_step(volume)
    _, fwd, rs, us = common.view_basis(scene, volume, width / height)
    depth = (box_corners(lo, hi) - eye) @ fwd   # from the rays' origin (moved for orthographic views)
    near, far = max(float(depth.min()), t_eye), float(depth.max())
    n = int(math.ceil((far - near) / spacing)) if far > near else 0
    # Slice k stands for the depths [near + k s, near + (k+1) s]; a ray's part of that range
    # lies within s / (2 cos) of its point on the slice, cos = dot(ray, view) >= c_min over
    # the image, so the box grown by that much gives every such ray its fragment.
    if scene.camera.projection == "perspective":
        c_min = 1.0 / math.sqrt(1.0 + float(rs @ rs) + float(us @ us))
    else:
        c_min = 1.0
    margin = 0.5 * spacing / c_min * 1.01 + 1e-6 * float(np.linalg.norm(hi - lo))
    f.uniforms.update({"u_proxy_lo": tuple(lo - margin), "u_proxy_hi": tuple(hi + margin),
                       "u_slice0": near + 0.5 * spacing, "u_slice_spacing": spacing})
    slices = Pass("slices", ProgramVariant("slicing.vert", "slicing.frag", sorted_defines(f.defines)),
                  f.resources, f.uniforms, ProxySlices(n), blend=UNDER, clear=(0.0, 0.0, 0.0, 0.0))
    background = Pass("background", ProgramVariant("fullscreen.vert", "background.frag"),
                      uniforms={"u_background": common.background(opts)}, geometry=FullScreenTriangle(), blend=UNDER)
    return Plan(passes=(slices, background), width=width, height=height, step=opts.step,
                interactive=request.interactive)
