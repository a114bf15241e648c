"""``volserve bench render``: ms per frame against error, ours beside VTK and a sampling-only floor.

Every row compares an image with the float64 ground truth (midpoint samples, the TF
evaluated exactly) on a seeded random sample of pixels (``--ref-pixels``; integrating whole
512^2 images in float64 would take minutes per row). The truth's step is chosen per scene:
halved from 1/4 voxel until one halving changes it by less than a tenth of the smallest
error it measures (``gt_step``, ``gt_change`` in every row). Errors are reported over the
whole sample (``rmse``) and over covered pixels (``rmse_covered``: either alpha > 1e-3);
compare on the latter. Timings are medians over ``--repeat`` frames after a warm-up frame,
read-back included, on whatever GL the machine has.

``--renderer raycast,slicing`` measures each renderer of the table on the same scenes
(rows ``volserve`` for the ray caster, ``volserve-<name>`` for the others), skipping the
compositing forms a renderer does not support. ``--pareto`` is bench/pareto.py.
"""

from __future__ import annotations

import json
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
import multiprocessing as mp

import numpy as np

from ..render.camera import framing_camera
from ..render.reference import converged_reference, error_metrics, sample_pixels
from ..render.renderer import Renderer
from ..render.renderers import RENDERERS
from ..render.scene import Scene
from ..render.transfer import reference_step, tf_table

#: The shading bench's fixed truth step (bench/shading.py records it as gt_step); this bench converges its own.
GROUND_TRUTH_STEP = 0.125

#: Forms that approximate the extinction integral, measured against its ground truth.
_SAME_INTEGRAL = ("extinction", "alpha_corrected", "alpha_first_order")

#: A TF that suits every bench dataset: air transparent, a warm ramp over the upper range.
BENCH_TF = {"points": [{"x": 0.0, "rgba": [0, 0, 0, 0]}, {"x": 0.25, "rgba": [0.8, 0.4, 0.2, 0.0]},
                       {"x": 0.6, "rgba": [1.0, 0.8, 0.6, 0.1]}, {"x": 1.0, "rgba": [1.0, 1.0, 1.0, 0.4]}]}


def bench_scene(vol, compositing: str, step: float, renderer: str = "raycast") -> Scene:
    lo, hi = vol.value_range
    tf = {"points": [{"x": lo + p["x"] * (hi - lo), "rgba": p["rgba"]} for p in BENCH_TF["points"]],
          "domain": [lo, hi]}
    return Scene.from_json({"tf": tf, "render": {"renderer": renderer, "compositing": compositing, "step": step,
                                                 "jitter": False}},
                           default_camera=framing_camera(vol.extent))


def row_label(renderer: str) -> str:
    """Row names: the ray caster keeps ``volserve`` (earlier tables and the VTK ratio use it)."""
    return "volserve" if renderer == "raycast" else f"volserve-{renderer}"


def _time(fn, repeat: int) -> list[float]:
    fn()  # warm-up: uploads, compiles
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def truth_form(comp: str) -> str:
    return "extinction" if comp in _SAME_INTEGRAL else comp


def vtk_tf(scene: Scene, vol) -> tuple[np.ndarray, np.ndarray]:
    """(values, rgba) points for VTK: the TF's own control points (VTK tabulates them itself),
    or our table for a basis TF."""
    tf = scene.tf.resolved(vol.value_range)
    if tf.basis is None:
        lo, hi = tf.domain
        pts = [(min(max(p.x, lo), hi), p.rgba) for p in tf.points]
        xs = np.array([lo] + [x for x, _ in pts] + [hi])
        rgba = np.array([tf.evaluate(lo)] + [c for _, c in pts] + [tf.evaluate(hi)], dtype=np.float64)
        rgba[:, 3] = np.minimum(rgba[:, 3] * tf.opacity_scale, 1.0)
        # VTK wants strictly increasing x: nudge equal x (steps) apart by a tiny amount.
        for i in range(1, len(xs)):
            if xs[i] <= xs[i - 1]:
                xs[i] = np.nextafter(xs[i - 1], np.inf) + 1e-9 * max(1.0, abs(xs[i - 1]))
        return xs, rgba
    table = tf_table(scene.tf, vol)
    return np.linspace(*table.domain, table.entries), table.rgba


def run(args) -> list[dict]:
    if getattr(args, "pareto", False):
        from . import pareto
        return pareto.run(args)
    from ..cli import volume_from_arg
    from . import vtk_peer
    datasets = args.dataset or ["synthetic:marschner_lobb"]
    compositings = [c.strip() for c in str(args.compositing).split(",")]
    sizes = [int(s) for s in str(args.sizes).split(",")]
    steps = [float(s) for s in str(args.steps).split(",")]
    names = [r.strip() for r in str(getattr(args, "renderer", None) or "raycast").split(",")]
    for name in names:
        if name not in RENDERERS:
            raise SystemExit(f"bench render: unknown renderer {name!r}; expected some of {sorted(RENDERERS)}")
    use_vtk = not args.no_vtk and vtk_peer.available()
    renderer = Renderer()
    rows: list[dict] = []
    pool = ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn")) if use_vtk else None
    try:
        for ds in datasets:
            vol = volume_from_arg(ds)
            for size in sizes:
                pix = sample_pixels(size, size, args.ref_pixels)
                pending: list[tuple[dict, np.ndarray | None]] = []   # rows with their images, before the truth
                for step, comp in [(s_, c_) for s_ in steps for c_ in compositings]:
                    base = {"dataset": vol.name, "dims": list(vol.dims), "width": size, "height": size, "step": step,
                            "compositing": comp, "ref_pixels": len(pix)}
                    ours = None
                    for name in names:
                        if comp not in RENDERERS[name].compositing:
                            continue
                        sc = bench_scene(vol, comp, step, name)
                        ms, img = _ours(renderer, sc, vol, size, args.repeat)
                        table = tf_table(sc.tf, vol)
                        row = {"renderer": row_label(name), "algorithm": name, **base, "ms_median": ms,
                               "lut_entries": table.entries, "lut_error": table.max_error}
                        ours = row if ours is None or name == "raycast" else ours
                        pending.append((row, img[pix[:, 1], pix[:, 0]]))
                    sc = bench_scene(vol, comp, step)
                    if comp == compositings[0]:  # the floor does not depend on the compositing form
                        tf_ = _time(lambda: renderer.render(sc, vol, size, size, floor=True), args.repeat)
                        pending.append(({"renderer": "floor", **base, "ms_median": statistics.median(tf_),
                                         "rmse": None, "max_abs": None, "psnr": None}, None))
                    # VTK composites opacity-corrected alpha: the extinction integral (module docstring).
                    if pool is not None and comp == "extinction" and ours is not None:
                        xs, rgba = vtk_tf(sc, vol)
                        times, vimg, _ = pool.submit(vtk_peer.render_vtk, vol.data, vol.spacing, rgba, xs,
                                                     sc.camera.to_json(), size, size, step * reference_step(vol),
                                                     args.repeat).result()
                        pending.append(({"renderer": "vtk", **base, "ms_median": statistics.median(times),
                                         "ratio_vtk_over_volserve": statistics.median(times) / ours["ms_median"]},
                                        vimg[pix[:, 1], pix[:, 0]]))
                for form in dict.fromkeys(truth_form(r["compositing"]) for r, i in pending if i is not None):
                    group = [(r, i) for r, i in pending if i is not None and truth_form(r["compositing"]) == form]
                    gt, info = converged_reference(bench_scene(vol, form, 1.0), vol, size, size,
                                                   images=[i for _, i in group], pixels=pix)
                    for r, i in group:
                        r.update(error_metrics(i, gt))
                        r.update({"gt_step": info["gt_step"], "gt_change": info["gt_change"],
                                  "gt_converged": info["converged"]})
                for r, _ in pending:
                    rows.append(r)
                    emit(r, args)
            # The interactive-quality frame the service streams while the camera moves.
            size = max(sizes)
            for name in names:
                if compositings[0] not in RENDERERS[name].compositing:
                    continue
                sc = bench_scene(vol, compositings[0], 0.5, name)
                t = _time(lambda: renderer.render(sc, vol, size, size, interactive=True), args.repeat)
                opts = sc.render.interactive
                rows.append({"renderer": f"{row_label(name)}-interactive", "algorithm": name, "dataset": vol.name,
                             "dims": list(vol.dims), "width": round(size * opts.scale),
                             "height": round(size * opts.scale), "step": opts.step, "compositing": compositings[0],
                             "ms_median": statistics.median(t), "rmse": None, "max_abs": None, "psnr": None})
                emit(rows[-1], args)
    finally:
        if pool is not None:
            pool.shutdown()
    return rows


def _ours(renderer: Renderer, sc: Scene, vol, size: int, repeat: int) -> tuple[float, np.ndarray]:
    """Median time of one renderer's frame, and the frame."""
    img = None

    def frame():
        nonlocal img
        img = renderer.render(sc, vol, size, size)
    t = _time(frame, repeat)
    return statistics.median(t), img


def emit(row: dict, args) -> None:
    if args.json:
        print(json.dumps(row), flush=True)
    else:
        err = "" if row.get("rmse") is None else (f"rmse {row['rmse']:.2e} covered {row['rmse_covered']:.2e} "
                                                  f"max {row['max_abs']:.2e} gt step {row.get('gt_step')}")
        extra = f"  vtk/ours {row['ratio_vtk_over_volserve']:.2f}x" if "ratio_vtk_over_volserve" in row else ""
        print(f"{row['renderer']:<21} {row['dataset']:<14} {row['width']}x{row['height']} step {row.get('step', '-'):<4} "
              f"{row['ms_median']:8.1f} ms  {err}{extra}", flush=True)


def main(args) -> int:
    run(args)
    return 0
