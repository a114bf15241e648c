"""``volserve bench splat``: thesis Table 5.2's protocol for the renderers of the table, error beside speed.

Per dataset (``--dataset``, repeatable):

* **splats**: the effective splat count of each splatter (the voxels its removal rule keeps,
  splat/buckets.py) beside the thesis's own-value count (voxels whose own value the TF
  shows, Table 5.1's notion) and the voxel count.
* **rotation**: ``--frames`` frames (125) of one full turn about the volume's y axis (camera
  from +z, y up, tilted by ``--elevation``) at a constant angular step, ``--size`` pixels square (512), elevation ``--elevation``, for every
  renderer of ``--renderer`` in this one run (``name:step`` sets one renderer's step, e.g.
  ``splat_view:0.5``, 2x z-supersampling), frame by frame in turn; mean frames per second
  (frames over wall time, read-back included, after one warm-up frame) and its ratio to
  ``splat_view``, and the ratio of median frame times.
* **error**: the first frame of each renderer, extinction and first-order alpha (thesis
  Fig. 5.3), against the converged float64 reference of the extinction integral (and the
  alpha image also against the reference of its own integral), on ``--ref-pixels`` pixels:
  covered-pixel RMSE, max abs, PSNR.
* **popping**: for each renderer, the image change (covered RMSE) between consecutive
  rotation frames: the mean over the steps where splat_axis's major axis changes (45-degree
  boundaries) against the median over the other steps; and the change between the views
  +-0.05 degrees around a boundary against the same pair a quarter of a sector further on (no
  rotation to speak of: what remains is the flip). Ray casting is the control (no flip).

Defaults: BENCH_TF (bench/render.py), step 1 voxel for every renderer (one sample, slice or
sheet per voxel; ``--step``), ``render.ert`` 0.002 (early ray termination and opacity
culling), no shading unless ``--shading``. Timings are one machine's: ratios in one run.
"""

from __future__ import annotations

import json
import math
import platform
import statistics
import time

import numpy as np

from ..render.camera import framing_camera
from ..render.reference import converged_reference, error_metrics, render_reference, sample_pixels
from ..render.plan import VolumeMeta
from ..render.renderer import Renderer
from ..render.renderers import RENDERERS
from ..render.renderers.common import to_volume_frame
from ..render.renderers.splat_passes import major_axis
from ..render.scene import Scene
from ..render.transfer import tf_table
from ..splat import buckets as bk
from .render import BENCH_TF

DEFAULT_RENDERERS = "raycast,slicing,splat_axis,splat_view,splat_layered"
#: Half the angle between the two views of the flip measurement (degrees).
FLIP_EPS = 0.05


def bench_tf(vol) -> dict:
    lo, hi = vol.value_range
    return {"points": [{"x": lo + p["x"] * (hi - lo), "rgba": p["rgba"]} for p in BENCH_TF["points"]],
            "domain": [lo, hi]}


def parse_renderer(label: str) -> tuple[str, float | None]:
    """``name`` or ``name:step`` (e.g. ``splat_view:0.5``, the 2x z-supersampled view-aligned splatter)."""
    name, _, step = label.partition(":")
    return name, (float(step) if step else None)


def scene(vol, label: str, args, compositing: str = "extinction", camera=None) -> Scene:
    renderer, step = parse_renderer(label)
    render = {"renderer": renderer, "compositing": compositing, "step": step or args.step, "jitter": False,
              "ert": args.ert, "shading": bool(args.shading)}
    return Scene.from_json({"tf": bench_tf(vol), "render": render}, default_camera=camera or framing_camera(vol.extent))


def splat_counts(vol) -> dict:
    """Effective splats of each splatter's rule, the own-value count, the voxels."""
    sc = Scene.from_json({"tf": bench_tf(vol)})
    table = tf_table(sc.tf, vol)
    out = {}
    for name, reach in (("own_value", 0), ("splat_layered", bk.REACH_LAYERED), ("sheets", bk.REACH_GAUSSIAN)):
        lo, hi = bk.neighbourhood_range(vol.data, reach)
        out[name] = int(bk.effective_indices(lo, hi, table.rgba[:, 3], table.domain).size)
    return {"voxels": int(vol.data.size), "own_value": out["own_value"], "splat_layered": out["splat_layered"],
            "splat_axis": out["sheets"], "splat_view": out["sheets"]}


def covered_change(a: np.ndarray, b: np.ndarray) -> float:
    """RMSE of RGBA over the pixels either image covers (alpha > 1e-3)."""
    m = (a[..., 3] > 1e-3) | (b[..., 3] > 1e-3)
    if not m.any():
        return 0.0
    return float(np.sqrt(np.mean((a[m] - b[m]) ** 2)))


def orbit_angles(frames: int) -> list[float]:
    return [360.0 * k / frames for k in range(frames)]


def axis_of(cam, vol, size: int) -> int:
    """The major axis the splatters use: the view direction in the volume frame, over the spacing."""
    _, fwd, _, _ = cam.basis(1.0)
    rt = to_volume_frame(VolumeMeta.of(vol))
    return major_axis(rt @ np.asarray(fwd, dtype=np.float64), np.asarray(vol.spacing))[0]


def flip_angles(base, vol, elevation: float, size: int) -> tuple[float | None, float | None]:
    """An azimuth where the major axis changes (bisection to 1e-4 deg) and a generic one of no flip:
    a quarter of the way to the next flip (halfway would be an axis-aligned view, where a grid's
    own aliasing makes a 0.1-degree turn change the image more than anywhere else)."""
    def ax(a):
        return axis_of(base.orbit(a, elevation), vol, size)
    grid = np.linspace(0.0, 360.0, 721)
    axes = [ax(a) for a in grid]
    for i in range(1, len(grid)):
        if axes[i] != axes[i - 1]:
            lo, hi = grid[i - 1], grid[i]
            while hi - lo > 1e-4:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if ax(mid) == axes[i - 1] else (lo, mid)
            j = next((k for k in range(i + 1, len(grid)) if axes[k] != axes[i]), len(grid) - 1)
            return 0.5 * (lo + hi), 0.75 * grid[i] + 0.25 * grid[j]
    return None, None


def run(args) -> list[dict]:
    from ..cli import volume_from_arg
    from ..render.context import gl_info
    # ``--renderer`` defaults to "raycast" for bench render; here the default is the five of Table 5.2.
    given = getattr(args, "renderer", None)
    names = [r.strip() for r in str(given if given not in (None, "", "raycast") else DEFAULT_RENDERERS).split(",")]
    for name in names:
        if parse_renderer(name)[0] not in RENDERERS:
            raise SystemExit(f"bench splat: unknown renderer {name!r}; expected some of {sorted(RENDERERS)}")
    size, frames = int(args.size), int(args.frames)
    renderer = Renderer()
    rows: list[dict] = []

    def emit(row):
        rows.append(row)
        if args.json:
            print(json.dumps(row), flush=True)
        else:
            print("  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()), flush=True)

    emit({"kind": "machine", "gl": gl_info(), "cpu": platform.processor() or platform.machine(),
          "python": platform.python_version(), "size": size, "frames": frames, "step": args.step, "ert": args.ert,
          "shading": bool(args.shading), "elevation": args.elevation})
    for ds in args.dataset or ["synthetic:marschner_lobb"]:
        vol = volume_from_arg(ds)
        base = {"dataset": vol.name, "dims": list(vol.dims)}
        emit({"kind": "splats", **base, **splat_counts(vol)})
        # From +z with y up, turned about y: the view's major axis alternates between x and z at
        # 45 + 90k degrees (y never leads below 45 degrees of elevation).
        cam0 = framing_camera(vol.extent, direction=(0.0, 0.0, 1.0))
        angles = orbit_angles(frames)
        cams = [cam0.orbit(a, args.elevation) for a in angles]
        flips = [k for k in range(1, frames) if axis_of(cams[k], vol, size) != axis_of(cams[k - 1], vol, size)]
        # Frame by frame, every renderer in turn on the same view: a shared machine's load then
        # falls on all of them alike (a renderer's frames in one block would not share it).
        scenes = {name: scene(vol, name, args, camera=cams[0]) for name in names}
        first = {name: renderer.render(sc, vol, size, size) for name, sc in scenes.items()}   # warm-up
        prev = dict(first)
        times: dict[str, list[float]] = {name: [] for name in names}
        changes: dict[str, list[float]] = {name: [] for name in names}
        for k, cam in enumerate(cams):
            for name, sc in scenes.items():
                sc.update({"camera": cam.to_json()})
                t0 = time.perf_counter()
                img = renderer.render(sc, vol, size, size)
                times[name].append(time.perf_counter() - t0)
                if k:
                    changes[name].append(covered_change(prev[name], img))
                prev[name] = img
        del prev
        fps = {name: frames / sum(t) for name, t in times.items()}
        med = {name: statistics.median(t) for name, t in times.items()}
        change_rows = list(changes.items())
        for name in names:   # ratios in one run, on one machine
            emit({"kind": "rotation", **base, "renderer": name, "frames": frames, "width": size, "height": size,
                  "fps": fps[name], "ms_mean": 1e3 / fps[name], "ms_median": 1e3 * med[name],
                  "fps_ratio_to_splat_view": fps[name] / fps["splat_view"] if "splat_view" in fps else None,
                  "median_ratio_to_splat_view": med["splat_view"] / med[name] if "splat_view" in med else None})
        # popping along the rotation, and at a boundary against a mid-sector pair
        at_flip, mid = flip_angles(cam0, vol, args.elevation, size)
        for name, changes in change_rows:
            flip_steps = [changes[k - 1] for k in flips]
            other = [c for k, c in enumerate(changes, start=1) if k not in flips]
            row = {"kind": "popping", **base, "renderer": name, "flip_frames": flips,
                   "change_at_flips_mean": statistics.fmean(flip_steps) if flip_steps else None,
                   "change_elsewhere_median": statistics.median(other) if other else None}
            if row["change_at_flips_mean"] is not None and row["change_elsewhere_median"]:
                row["flip_over_elsewhere"] = row["change_at_flips_mean"] / row["change_elsewhere_median"]
            if at_flip is not None:
                pair = []
                for centre in (at_flip, mid):
                    imgs = []
                    for a in (centre - FLIP_EPS, centre + FLIP_EPS):
                        sc = scene(vol, name, args, camera=cam0.orbit(a, args.elevation))
                        imgs.append(renderer.render(sc, vol, size, size))
                    pair.append(covered_change(*imgs))
                row.update({"flip_azimuth": at_flip, "change_across_flip": pair[0], "change_mid_sector": pair[1]})
            emit(row)
        # error beside speed: frame 0, extinction and first-order alpha
        pix = sample_pixels(size, size, args.ref_pixels)
        imgs = {}
        for name in names:
            for comp in ("extinction", "alpha_first_order"):
                if comp not in RENDERERS[parse_renderer(name)[0]].compositing:
                    continue
                img = first[name] if comp == "extinction" else renderer.render(
                    scene(vol, name, args, comp, cams[0]), vol, size, size)
                imgs[name, comp] = img[pix[:, 1], pix[:, 0]]
        truth_scene = scene(vol, "raycast", args, camera=cams[0])
        gt, info = converged_reference(truth_scene, vol, size, size, images=list(imgs.values()), pixels=pix)
        gt_alpha = render_reference(truth_scene, vol, size, size, step=info["gt_step"], jitter="midpoint",
                                    pixels=pix, compositing="alpha_first_order")
        for (name, comp), img in imgs.items():
            m = error_metrics(img, gt)
            row = {"kind": "error", **base, "renderer": name, "compositing": comp, "width": size, "height": size,
                   "ref_pixels": len(pix), "truth": "extinction", **m, "gt_step": info["gt_step"],
                   "gt_converged": info["converged"]}
            if comp == "alpha_first_order":
                own = error_metrics(img, gt_alpha)
                row.update({"rmse_covered_own_integral": own["rmse_covered"], "max_abs_own_integral": own["max_abs"]})
                row["alpha_minus_extinction_rmse"] = error_metrics(img, imgs[name, "extinction"])["rmse_covered"]
            emit(row)
    return rows


def main(args) -> int:
    run(args)
    return 0
