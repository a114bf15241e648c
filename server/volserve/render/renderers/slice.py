"""The slice renderer (issue 11 item 2) as a plan: one full-screen pass of ``slice.frag``.

Every pixel's primary ray meets the plane of ``render.slice`` (render/slice_options.py) once;
the value there (nearest or trilinear), or the slab along the normal reduced by
``render.compositing``, is mapped by ``render.window`` and ``render.slice.colormap`` — or
classified by the scene's TF. An orthographic camera facing the plane gives the 2D slice
views of the page; any other camera shows the plane where it lies in 3D.

World space is LPS centred on the volume; the plane is given there (``origin``, ``normal``)
or by a voxel axis and index, and the planner hands the shader both in the volume frame
(render/renderers/common.py: to_volume_frame).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..nodes import ProgramVariant, VolumeTexture
from ..plan import FrameRequest, FullScreenTriangle, Pass, Plan, VolumeMeta, frame_size, sorted_defines
from ..slice_options import AXES, INTERPOLATIONS, MAX_SLAB_SAMPLES, WINDOW_MODES, SliceOptions
from ..transfer import reference_step
from ..window import ColormapLut, window_for
from . import common

if TYPE_CHECKING:
    from ..scene import Scene

NAME = "slice"
DESCRIPTION = ("slice: the volume on a plane (origin + normal, or voxel axis + index), nearest or trilinear, "
               "window/level and colormap or the TF; a thick slab by MIP, MinIP or average")
#: A slab reduces its samples by one of these; a plane (thickness 0) is the same under all three.
COMPOSITING = ("average", "mip", "minip")


def capabilities() -> dict:
    """``server.hello`` capabilities.slices: which renderer draws planes and its options' values,
    so slice views (the page's, the desktop viewer's) hold no copy of them."""
    return {"renderer": NAME, "compositing": list(COMPOSITING), "interpolations": list(INTERPOLATIONS),
            "window_modes": list(WINDOW_MODES)}


def plane_in_volume_frame(opts: SliceOptions, volume: VolumeMeta) -> tuple[np.ndarray, np.ndarray]:
    """(point, unit normal) of the slice plane in the volume frame."""
    if opts.axis is not None:
        a = AXES.index(opts.axis)
        n = np.zeros(3)
        n[a] = 1.0
        point = n * (opts.index - (volume.dims[a] - 1) / 2.0) * volume.spacing[a]
        return point, n
    rt = common.to_volume_frame(volume)
    n = rt @ np.asarray(opts.normal, dtype=np.float64)
    return rt @ np.asarray(opts.origin, dtype=np.float64), n / np.linalg.norm(n)


def plane_in_world(opts: SliceOptions, volume: VolumeMeta) -> tuple[np.ndarray, np.ndarray]:
    """(point, unit normal) of the slice plane in world space."""
    point, n = plane_in_volume_frame(opts, volume)
    rot = np.asarray(volume.direction, dtype=np.float64)
    return rot @ point, rot @ n


def whole_voxels(volume: VolumeMeta, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The box faces at the volume's outer voxel centres moved out by half a voxel, so a slice
    shows its edge voxels whole, as slice viewers do (the texture clamps there: nearest gives the
    edge voxel, linear its value); faces of a crop box stay where the crop puts them."""
    half = 0.5 * volume.extent
    sp = 0.5 * np.asarray(volume.spacing, dtype=np.float64)
    tol = 1e-9 * np.maximum(half, 1.0)
    lo = np.where(lo <= -half + tol, lo - sp, lo)
    hi = np.where(hi >= half - tol, hi + sp, hi)
    return lo, hi


def slab_samples(opts: "SliceOptions", volume: VolumeMeta, step: float) -> int:
    """Samples across a slab: one per ``step`` reference steps of its thickness, at least 2."""
    if opts.thickness <= 0:
        return 0
    return int(min(MAX_SLAB_SAMPLES, max(2, math.ceil(opts.thickness / (step * reference_step(volume))))))


def plan(scene: "Scene", volume: VolumeMeta, request: FrameRequest) -> Plan:
    opts = scene.render.for_quality(request.interactive)
    s = opts.slice
    width, height = frame_size(scene, request)
    f = common.Feature()
    common.camera(scene, width, height, f, volume)
    lo, hi = common.box(volume, opts, f)
    lo, hi = whole_voxels(volume, lo, hi)
    f.uniforms.update({"u_box_lo": tuple(lo), "u_box_hi": tuple(hi)})
    common.clip_planes(opts, f, volume)
    point, normal = plane_in_volume_frame(s, volume)
    dims = np.array(volume.dims, dtype=np.float64)
    f.resources["u_volume"] = VolumeTexture(volume.version)
    f.uniforms.update({"u_plane_point": tuple(point), "u_plane_normal": tuple(normal),
                       "u_inv_extent": tuple(1.0 / (dims * np.array(volume.spacing))), "u_dims": tuple(dims),
                       "u_box_eps": 1e-5 * float(np.linalg.norm(hi - lo)),
                       "u_background": common.background(opts)})
    if s.interpolation == "nearest":
        f.defines["NEAREST"] = True
    n_slab = slab_samples(s, volume, opts.step)
    if n_slab:
        f.defines["SLAB"] = True
        f.defines[f"COMPOSITING_{opts.compositing.upper()}"] = True
        f.uniforms.update({"u_slab_half": 0.5 * s.thickness, "u_slab_samples": n_slab})
    if s.colormap == "tf" or opts.window == "tf":
        common.classification(scene, volume, f)
        f.defines["CLASSIFY_TF"] = True
    else:
        f.defines["WINDOW"] = True
        f.resources["u_cmap"] = ColormapLut(s.colormap)
        f.uniforms["u_window_k"] = window_for(opts.window, volume.value_range, volume.value_mapping)
    program = ProgramVariant("fullscreen.vert", "slice.frag", sorted_defines(f.defines))
    return Plan(passes=(Pass("slice", program, f.resources, f.uniforms, FullScreenTriangle()),), width=width,
                height=height, step=opts.step, interactive=request.interactive)
