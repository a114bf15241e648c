"""``volserve bench render``: ms per frame against error, ours beside VTK and a sampling-only floor.

Every row compares an image with the float64 ground truth (fine step, midpoint samples) on
a seeded random sample of pixels (``--ref-pixels``; integrating whole 512^2 images in
float64 would take minutes per row). Timings are medians over ``--repeat`` frames after
a warm-up frame, read-back included, on whatever GL the machine has.

``--renderer raycast,slicing`` measures each renderer of the table on the same scenes
(rows ``volserve`` for the ray caster, ``volserve-<name>`` for the others), skipping the
compositing forms a renderer does not support.
"""

from __future__ import annotations

import json
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
import multiprocessing as mp

import numpy as np

from ..render.camera import framing_camera
from ..render.reference import error_metrics, render_reference, sample_pixels
from ..render.renderer import Renderer
from ..render.renderers import RENDERERS
from ..render.scene import Scene
from ..render.transfer import reference_step, tf_table

#: Ground-truth step in voxels. Measured against step 1/32 on 1024 pixels of the bench scenes:
#: RMSE 2.4e-5 (aneurism) and 9.6e-6 (Marschner–Lobb), 8x below the smallest error we report.
GROUND_TRUTH_STEP = 0.125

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


def run(args) -> list[dict]:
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
                # alpha (Eq. 2.26) and extinction (Eq. 2.28) approximate the same integral:
                # both are measured against its extinction-form fine-step ground truth.
                gts = {c: render_reference(bench_scene(vol, "extinction" if c == "alpha" else c, 1.0), vol, size,
                                           size, step=GROUND_TRUTH_STEP, jitter="midpoint", pixels=pix)
                       for c in dict.fromkeys("extinction" if c == "alpha" else c for c in compositings)}
                for step, comp in [(s_, c_) for s_ in steps for c_ in compositings]:
                    gt = gts["extinction" if comp == "alpha" else comp]
                    base = {"dataset": vol.name, "dims": list(vol.dims), "width": size, "height": size, "step": step,
                            "compositing": comp, "ref_pixels": len(pix)}
                    ours = None
                    for name in names:
                        if comp not in RENDERERS[name].compositing:
                            continue
                        row = _ours(renderer, bench_scene(vol, comp, step, name), vol, size, pix, gt, args.repeat)
                        row = {"renderer": row_label(name), "algorithm": name, **base, **row}
                        ours = row if ours is None or name == "raycast" else ours
                        rows.append(row)
                        emit(row, args)
                    sc = bench_scene(vol, comp, step)
                    if comp == compositings[0]:  # the floor does not depend on the compositing form
                        tf_ = _time(lambda: renderer.render(sc, vol, size, size, floor=True), args.repeat)
                        rows.append({"renderer": "floor", **base, "ms_median": statistics.median(tf_),
                                     "rmse": None, "max_abs": None, "psnr": None})
                        emit(rows[-1], args)
                    # VTK composites opacity-corrected alpha = our extinction form (module docstring).
                    if pool is not None and comp == "extinction" and ours is not None:
                        table = tf_table(sc.tf, vol)
                        times, vimg, _ = pool.submit(vtk_peer.render_vtk, vol.data, vol.spacing, table.rgba,
                                                     table.domain, sc.camera.to_json(), size, size,
                                                     step * reference_step(vol), args.repeat).result()
                        m = error_metrics(vimg[pix[:, 1], pix[:, 0]], gt)
                        rows.append({"renderer": "vtk", **base, "ms_median": statistics.median(times), **m,
                                     "ratio_vtk_over_volserve": statistics.median(times) / ours["ms_median"]})
                        emit(rows[-1], args)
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


def _ours(renderer: Renderer, sc: Scene, vol, size: int, pix, gt, repeat: int) -> dict:
    """Median time of one renderer's frame and its error on the sampled pixels."""
    img = None

    def frame():
        nonlocal img
        img = renderer.render(sc, vol, size, size)
    t = _time(frame, repeat)
    return {"ms_median": statistics.median(t), **error_metrics(img[pix[:, 1], pix[:, 0]], gt)}


def emit(row: dict, args) -> None:
    if args.json:
        print(json.dumps(row), flush=True)
    else:
        err = "" if row["rmse"] is None else f"rmse {row['rmse']:.2e} max {row['max_abs']:.2e} psnr {row['psnr']:.1f}"
        extra = f"  vtk/ours {row['ratio_vtk_over_volserve']:.2f}x" if "ratio_vtk_over_volserve" in row else ""
        print(f"{row['renderer']:<21} {row['dataset']:<14} {row['width']}x{row['height']} step {row['step']:<4} "
              f"{row['ms_median']:8.1f} ms  {err}{extra}", flush=True)


def main(args) -> int:
    run(args)
    return 0
