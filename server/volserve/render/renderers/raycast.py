"""The GPU ray caster (thesis 2.4) as a plan: one full-screen pass of ``raycast.frag``."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..nodes import ProgramVariant, VolumeTexture
from ..plan import FrameRequest, FullScreenTriangle, Pass, Plan, VolumeMeta, frame_size, sorted_defines
from ..transfer import reference_step
from .. import adaptive
from ..window import projection_feature
from . import common

if TYPE_CHECKING:
    from ..scene import Scene

DESCRIPTION = "GPU ray casting: one ray per pixel, midpoint (or jittered) samples, early termination, empty-space skipping"
COMPOSITING = ("extinction", "alpha_corrected", "alpha_first_order", "mip", "minip", "average")

#: Compositing forms for which a brick with zero opacity contributes nothing; MIP, MinIP
#: and average look at every value, so skipping would change their result.
_SKIPPABLE = ("extinction", "alpha_corrected", "alpha_first_order")
#: Sampling options beyond the fixed step (render/preintegration.py, render/adaptive.py).
FEATURES = ("preintegrated", "adaptive", "gradient_opacity")


def plan(scene: "Scene", volume: VolumeMeta, request: FrameRequest) -> Plan:
    opts = scene.render.for_quality(request.interactive)
    width, height = frame_size(scene, request)
    f = common.Feature()
    common.camera(scene, width, height, f, volume)
    lo, hi = common.box(volume, opts, f)
    step = opts.step * reference_step(volume)
    f.uniforms.update({"u_step": step, "u_ert": opts.ert, "u_seed": opts.seed & 0xFFFFFFFF,
                       "u_jitter": 1.0 if opts.jitter else 0.0, "u_background": common.background(opts),
                       "u_max_steps": int(math.ceil(float(np.linalg.norm(hi - lo)) / step)) + 2,
                       "u_inv_extent": tuple(1.0 / (np.array(volume.dims, dtype=np.float64)
                                                    * np.array(volume.spacing)))})
    if request.floor:
        f.defines["FLOOR"] = True
        f.resources["u_volume"] = VolumeTexture(volume.version)
    else:
        # MIP/MinIP/average windowed by render.window (render/window.py) need the voxels, not the TF.
        if not projection_feature(opts, volume, f):
            common.classification(scene, volume, f)
        f.defines[f"COMPOSITING_{opts.compositing.upper()}"] = True
        if opts.compositing in _SKIPPABLE:
            if opts.skip_empty:
                common.skip_empty(scene, volume, f)
            adaptive.sampling(scene, volume, opts, f, float(np.linalg.norm(hi - lo)))
            common.gradient_opacity(scene, volume, opts, f)
            if common.shades(opts):
                common.shading(scene, volume, opts, f)
            common.illumination(scene, volume, opts, f)
        common.clip_planes(opts, f, volume)
    program = ProgramVariant("fullscreen.vert", "raycast.frag", sorted_defines(f.defines))
    raycast = Pass("raycast", program, f.resources, f.uniforms, FullScreenTriangle())
    return Plan(passes=(raycast,), width=width, height=height, step=opts.step, interactive=request.interactive)
