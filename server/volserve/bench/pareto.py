"""``volserve bench render --pareto --json``: time against covered-pixel error, ours against VTK's.

For every dataset of at least 64^3 voxels in ``--dataset`` (default: every volume in
``../shared/datasets``) plus Marschner-Lobb, at ``--sizes`` (default 512^2): VTK's
``vtkGPUVolumeRayCastMapper`` at a sweep of sample distances, and our ray caster over a sweep
of settings (step x pre-integration x adaptive budget). Each image is compared with one
ground truth per dataset (render/reference.py: exact TF, midpoint samples, the step halved
until it changes less than a tenth of the smallest error measured; ``gt_step`` in each row)
on a seeded sample of pixels. For every VTK point the summary row names our fastest setting
whose covered-pixel RMSE is no worse, and the time ratio; the floor row is our fastest
frame's time over the texture-fetch-only loop at the same step.

Rows (JSON Lines): ``kind`` = "frame" (``renderer``, ``settings``, ``ms_median``, ``rmse``,
``rmse_covered``, ``max_abs``, ``gt_step``, ...), "floor", or "pareto" (per VTK point).
"""

from __future__ import annotations

import json
import math
import os
import multiprocessing as mp
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from ..render.reference import converged_reference, error_metrics, sample_pixels
from ..render.renderer import Renderer
from ..render.transfer import reference_step
from .render import _time, bench_scene, vtk_tf

#: VTK's sample distances and our steps, voxels of the smallest spacing.
VTK_STEPS = (0.25, 0.5, 1.0, 2.0)
OUR_STEPS = (0.5, 1.0, 2.0, 4.0)
PREINTEGRATED = (False, True)
ADAPTIVE = (0.0, 0.004)
MIN_VOXELS = 64 ** 3


def shared_datasets(root: Path) -> list[str]:
    """Every volume under ``root`` (files a reader opens, DICOM folders); size is checked on load."""
    skip = {".raw", ".md", ".dat"}
    out = []
    for p in sorted(root.iterdir()):
        if p.name.startswith(".") or p.suffix in skip:
            continue
        out.append(str(p))
    return out


def settings_of(step: float, pre: bool, adaptive: float) -> dict:
    return {"step": step, "preintegrated": pre, "adaptive_error": adaptive}


def _scene(vol, settings: dict):
    sc = bench_scene(vol, "extinction", settings["step"])
    sc.update({"render": {"preintegrated": settings["preintegrated"], "adaptive_error": settings["adaptive_error"]}})
    return sc


def frontier(rows: list[dict]) -> list[dict]:
    """Our rows on the Pareto frontier: no other setting is both faster and more accurate."""
    ours = sorted((r for r in rows if r["renderer"] == "volserve"), key=lambda r: (r["ms_median"], r["rmse_covered"]))
    out, best = [], math.inf
    for r in ours:
        if r["rmse_covered"] < best:
            out.append(r)
            best = r["rmse_covered"]
    return out


def summarise(rows: list[dict]) -> list[dict]:
    """Per VTK point: our fastest setting with covered RMSE <= VTK's, and VTK's time over ours."""
    out = []
    ours = [r for r in rows if r["renderer"] == "volserve"]
    for v in (r for r in rows if r["renderer"] == "vtk"):
        ok = [r for r in ours if r["rmse_covered"] <= v["rmse_covered"]]
        best = min(ok, key=lambda r: r["ms_median"]) if ok else None
        out.append({"kind": "pareto", "dataset": v["dataset"], "dims": v["dims"], "width": v["width"],
                    "vtk_settings": v["settings"], "vtk_ms": v["ms_median"], "vtk_rmse_covered": v["rmse_covered"],
                    "settings": best["settings"] if best else None, "ms_median": best["ms_median"] if best else None,
                    "rmse_covered": best["rmse_covered"] if best else None,
                    "ratio_vtk_over_volserve": v["ms_median"] / best["ms_median"] if best else None})
    return out


def run(args) -> list[dict]:
    from ..cli import volume_from_arg
    from . import vtk_peer
    from .render import emit
    shared = Path(os.environ.get("VOLSERVE_SHARED", Path(__file__).resolve().parents[4] / "shared"))
    datasets = args.dataset or shared_datasets(shared / "datasets")
    if not any("marschner_lobb" in d for d in datasets):
        datasets = [*datasets, "synthetic:marschner_lobb"]
    sizes = [int(s) for s in str(args.sizes).split(",")] if args.sizes != "256,512" else [512]
    use_vtk = not args.no_vtk and vtk_peer.available()
    renderer = Renderer()
    rows: list[dict] = []
    pool = ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn")) if use_vtk else None

    def out(row):
        rows.append(row)
        if args.json:
            print(json.dumps(row), flush=True)
    try:
        for ds in datasets:
            try:
                vol = volume_from_arg(ds)
            except Exception as e:  # noqa: BLE001 - a file no reader opens is not a dataset
                print(json.dumps({"kind": "skipped", "dataset": ds, "reason": str(e)[:200]}), flush=True)
                continue
            if math.prod(vol.dims) < MIN_VOXELS and "marschner_lobb" not in ds:
                continue
            for size in sizes:
                pix = sample_pixels(size, size, args.ref_pixels)
                base = {"dataset": vol.name, "dims": list(vol.dims), "width": size, "height": size,
                        "compositing": "extinction", "ref_pixels": len(pix)}
                pending: list[tuple[dict, np.ndarray]] = []
                for step in OUR_STEPS:
                    for pre in PREINTEGRATED:
                        for ad in ADAPTIVE:
                            st = settings_of(step, pre, ad)
                            sc = _scene(vol, st)
                            img = None

                            def frame():
                                nonlocal img
                                img = renderer.render(sc, vol, size, size)
                            ms = statistics.median(_time(frame, args.repeat))
                            pending.append(({"kind": "frame", "renderer": "volserve", "settings": st, **base,
                                             "ms_median": ms}, img[pix[:, 1], pix[:, 0]]))
                    sc = bench_scene(vol, "extinction", step)
                    ms = statistics.median(_time(lambda: renderer.render(sc, vol, size, size, floor=True), args.repeat))
                    out({"kind": "floor", "renderer": "floor", "settings": {"step": step}, **base, "ms_median": ms})
                if pool is not None:
                    sc = bench_scene(vol, "extinction", 1.0)
                    xs, rgba = vtk_tf(sc, vol)
                    for step in VTK_STEPS:
                        times, vimg, _ = pool.submit(vtk_peer.render_vtk, vol.data, vol.spacing, rgba, xs,
                                                     sc.camera.to_json(), size, size, step * reference_step(vol),
                                                     args.repeat).result()
                        pending.append(({"kind": "frame", "renderer": "vtk", "settings": {"sample_distance": step},
                                         **base, "ms_median": statistics.median(times)}, vimg[pix[:, 1], pix[:, 0]]))
                gt, info = converged_reference(bench_scene(vol, "extinction", 1.0), vol, size, size,
                                               images=[i for _, i in pending], pixels=pix, finest=1 / 32)
                here = []
                for r, i in pending:
                    r.update(error_metrics(i, gt))
                    r.update({"gt_step": info["gt_step"], "gt_change": info["gt_change"],
                              "gt_converged": info["converged"]})
                    out(r)
                    here.append(r)
                for s in summarise(here):
                    out(s)
                front = frontier(here)
                if front:
                    fastest = min(front, key=lambda r: r["ms_median"])
                    fl = next(r for r in rows if r["kind"] == "floor" and r["dataset"] == vol.name
                              and r["width"] == size and r["settings"]["step"] == fastest["settings"]["step"])
                    out({"kind": "floor_ratio", "dataset": vol.name, "width": size, "settings": fastest["settings"],
                         "ms_median": fastest["ms_median"], "floor_ms": fl["ms_median"],
                         "ratio": fastest["ms_median"] / fl["ms_median"]})
    finally:
        if pool is not None:
            pool.shutdown()
    if getattr(args, "plot", None):
        plot(rows, args.plot)
    if not args.json:
        print(pareto_table(rows))
    return rows


def _label(settings: dict | None) -> str:
    if not settings:
        return "–"
    if "sample_distance" in settings:
        return f"d {settings['sample_distance']:g}"
    out = f"step {settings['step']:g}"
    if settings.get("preintegrated"):
        out += " pre"
    if settings.get("adaptive_error"):
        out += f" adapt {settings['adaptive_error']:g}"
    return out


def pareto_table(rows: list[dict]) -> str:
    """Markdown: per dataset and VTK point, our fastest setting at equal or lower covered RMSE."""
    lines = ["| dataset | VTK setting | VTK ms | VTK RMSE (covered) | our setting | our ms | our RMSE (covered) | VTK/ours time |",
             "|---|---|---|---|---|---|---|---|"]
    for r in (r for r in rows if r.get("kind") == "pareto"):
        ratio = "no setting as accurate" if r["ratio_vtk_over_volserve"] is None else f"{r['ratio_vtk_over_volserve']:.2f}×"
        ours_ms = "–" if r["ms_median"] is None else f"{r['ms_median']:.1f}"
        ours_e = "–" if r["rmse_covered"] is None else f"{r['rmse_covered']:.2e}"
        lines.append(f"| {r['dataset']} {'×'.join(map(str, r['dims']))} | {_label(r['vtk_settings'])} | "
                     f"{r['vtk_ms']:.1f} | {r['vtk_rmse_covered']:.2e} | {_label(r['settings'])} | {ours_ms} | "
                     f"{ours_e} | {ratio} |")
    fl = [r for r in rows if r.get("kind") == "floor_ratio"]
    if fl:
        lines += ["", "| dataset | our fastest frontier setting | ms | floor ms (same step) | ratio |", "|---|---|---|---|---|"]
        lines += [f"| {r['dataset']} | {_label(r['settings'])} | {r['ms_median']:.1f} | {r['floor_ms']:.1f} | "
                  f"{r['ratio']:.2f}× |" for r in fl]
    return "\n".join(lines)


def plot(rows: list[dict], path: str) -> None:
    """Log-log time against covered-pixel RMSE, one panel per dataset: ours (frontier line), VTK's."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    frames = [r for r in rows if r.get("kind") == "frame"]
    names = list(dict.fromkeys(r["dataset"] for r in frames))
    cols = min(3, len(names)) or 1
    nrows = math.ceil(len(names) / cols) or 1
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 3.4 * nrows), squeeze=False)
    for ax, name in zip(axes.ravel(), names):
        here = [r for r in frames if r["dataset"] == name]
        ours = [r for r in here if r["renderer"] == "volserve"]
        vtk = sorted((r for r in here if r["renderer"] == "vtk"), key=lambda r: r["ms_median"])
        ax.scatter([r["rmse_covered"] for r in ours], [r["ms_median"] for r in ours], s=10, c="0.6", label="volserve settings")
        front = frontier(here)
        ax.plot([r["rmse_covered"] for r in front], [r["ms_median"] for r in front], "-o", c="tab:blue", ms=4,
                label="volserve frontier")
        if vtk:
            ax.plot([r["rmse_covered"] for r in vtk], [r["ms_median"] for r in vtk], "-s", c="tab:red", ms=4,
                    label="VTK (sample distance)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(f"{name} {'×'.join(map(str, here[0]['dims']))}", fontsize=9)
        ax.set_xlabel("RMSE over covered pixels")
        ax.set_ylabel("ms per frame (median)")
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes.ravel()[len(names):]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
