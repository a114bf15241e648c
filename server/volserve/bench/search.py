"""``volserve bench search``: the TF search's speed against its error, and the phantom quality study (issue 7).

Parts (``--parts``, default all; ``--json`` prints one JSON object per row):

* ``rate``: candidate evaluations per second (6 views at 64², Gaussian candidates) for the render paths
  side by side, interleaved, medians of ``--repeat`` runs: a frame per view (the old path), all views in
  one pass and one read-back (``search/views.py``), and 4 candidates per pass.
* ``searches``: total time, evaluations and best score of a whole Table 3.1 search (combined, seed 1)
  with the Gaussian and the double-Gaussian basis per dataset; thesis Table 3.2 gives 9:42 min average per
  Gaussian search at 800² on a GTX 285.
* ``accuracy``: the fast settings (64², step 1) against a slow reference (256², step 0.5) on the same
  random candidates: Spearman's ρ of the scores and the overlap of the top 10; and the fast search's top
  20 re-rated by the reference.
* ``phantoms``: multi-material phantoms (``volume/phantoms.py``), a whole Gaussian search each; how many
  materials some top-20 result isolates (``search/quality.py``), against what an exhaustive grid of
  Gaussians can isolate at all. Target: >= 90 %.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from typing import Any

import numpy as np

DEFAULT_DATASETS = ["neghip.nrrd", "engine.nrrd", "aneurism.vti"]
PARTS = ("rate", "searches", "accuracy", "phantoms")


def _emit(row: dict, args) -> None:
    if getattr(args, "json", False):
        print(json.dumps(row), flush=True)
    else:
        print("  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()), flush=True)


def _datasets(args) -> list[str]:
    if args.dataset:
        return list(args.dataset)
    shared = os.environ.get("VOLSERVE_SHARED", os.path.join(os.path.dirname(__file__), "../../../../shared"))
    folder = os.path.join(shared, "datasets")
    return [os.path.join(folder, d) for d in DEFAULT_DATASETS if os.path.exists(os.path.join(folder, d))]


def machine() -> dict:
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    return {"part": "machine", "cpus": os.cpu_count(), "platform": platform.platform(), "load_1min": load}


def _evaluator(vol, basis: str = "gaussian", **kw):
    from ..search.evaluate import CandidateEvaluator
    from ..search.space import space
    return CandidateEvaluator(vol, space(basis), **kw)


def rate(vol, repeat: int, count: int = 24, seed: int = 0) -> list[dict]:
    """Evaluations per second of the render paths, interleaved run by run (same machine state)."""
    from ..search.evaluate import RenderCore
    core = RenderCore()
    variants = {"frame_per_view": dict(one_pass=False, batch=1), "one_pass": dict(one_pass=True, batch=1),
                "one_pass_4_candidates": dict(one_pass=True, batch=4)}
    evs = {name: _evaluator(vol, core=core, **kw) for name, kw in variants.items()}
    pts = np.random.default_rng(seed).random((count, 4))
    scores, times = {}, {name: [] for name in variants}
    for ev in evs.values():
        ev(pts[:4])                                  # programs, textures, LUTs outside the timing
    for _ in range(repeat):
        for name, ev in evs.items():
            t = time.perf_counter()
            scores[name] = ev(pts)
            times[name].append(time.perf_counter() - t)
    base = statistics.median(times["frame_per_view"])
    rows = []
    for name in variants:
        med = statistics.median(times[name])
        rows.append({"part": "rate", "dataset": vol.name, "dims": list(vol.dims), "path": name, "size": 64,
                     "views": 6, "evals_per_s": count / med, "speedup": base / med, "repeat": repeat,
                     "same_scores": bool(np.array_equal(scores[name], scores["frame_per_view"]))})
    return rows


def search(vol, basis: str, seed: int = 1, **config: Any) -> dict:
    """One whole search; its time, evaluations, best score and top 20."""
    from ..search.run import SearchConfig, SearchRun
    ev = _evaluator(vol, basis, batch=4)
    run = SearchRun(ev.space, ev, SearchConfig(seed=seed, **config))
    t = time.perf_counter()
    p = run.run()
    dt = time.perf_counter() - t
    return {"part": "searches", "dataset": vol.name, "dims": list(vol.dims), "basis": basis, "seconds": dt,
            "evaluations": p.evaluations, "evals_per_s": p.evaluations / dt, "best_score": p.best_score,
            "minutes_per_search": dt / 60.0, "thesis_minutes_table_3_2": 9.7 if basis == "gaussian" else 27.7,
            "_run": run, "_evaluator": ev}


def _spearman(a, b) -> float:
    from ..search.evaluate import spearman
    return spearman(np.asarray(a), np.asarray(b))


def accuracy(vol, count: int = 60, seed: int = 2, fast_run=None) -> list[dict]:
    """Fast settings against the slow reference on the same candidates (and on the fast search's top 20)."""
    fast = _evaluator(vol, size=64, batch=4)
    slow = _evaluator(vol, size=256, step=0.5, batch=1)
    pts = np.random.default_rng(seed).random((count, 4))
    rows = []
    for name, ev in (("fast_128", _evaluator(vol, size=128, batch=2)), ("fast_64", fast),
                     ("fast_64_views4", _evaluator(vol, size=64, views=4, batch=4))):
        t = time.perf_counter()
        a = ev(pts)
        ta = (time.perf_counter() - t) / count
        if "ref" not in locals():
            t = time.perf_counter()
            ref = slow(pts)
            tref = (time.perf_counter() - t) / count
        k = 10
        top_a, top_r = set(np.argsort(-a)[:k]), set(np.argsort(-ref)[:k])
        rows.append({"part": "accuracy", "dataset": vol.name, "settings": name, "reference": "256² step 0.5",
                     "candidates": count, "spearman": _spearman(a, ref), f"top{k}_overlap": len(top_a & top_r) / k,
                     "ms_per_eval": 1e3 * ta, "ms_per_eval_reference": 1e3 * tref})
    if fast_run is not None:
        units = np.array([r["unit"] for r in fast_run.results()])
        fs = np.array([r["score"] for r in fast_run.results()])
        rs = slow(units)
        rows.append({"part": "accuracy", "dataset": vol.name, "settings": "fast_64 search top 20",
                     "reference": "256² step 0.5", "candidates": len(units), "spearman": _spearman(fs, rs),
                     "reference_scores_median": float(np.median(rs)),
                     "reference_random_median": float(np.median(ref))})
    return rows


def oracle(phantom) -> list[bool]:
    """Which materials any Gaussian of a grid (µ 40 steps, σ 4, a 2; no offset) isolates."""
    from ..search.quality import isolated_materials, opacity_volume
    from ..search.space import space
    sp = space("gaussian")
    x = np.linspace(0, 1, 256)
    lo, hi = phantom.volume.value_range
    found = [False] * len(phantom.materials)
    for mu in np.linspace(0.025, 1.0, 40):
        for sigma in (0.01, 0.02, 0.04, 0.08):
            for a in (0.5, 1.0):
                op = sp.opacity(sp.unit(np.array([mu, sigma, a, 0.0])), x)
                iso = isolated_materials(opacity_volume(phantom.volume.data, (0.0, 255.0), op), phantom.masks)
                found = [f or i for f, i in zip(found, iso)]
    return found


def phantoms(seeds: list[int], materials: int = 4, size: int = 64, with_oracle: bool = True) -> list[dict]:
    from ..search.quality import study
    from ..search.results import result_rows
    from ..volume.phantoms import make_phantom
    rows = []
    for seed in seeds:
        ph = make_phantom(seed, size=size, materials=materials)
        res = search(ph.volume, "gaussian", seed=1)
        run, ev = res.pop("_run"), res.pop("_evaluator")
        tops = result_rows(run, ev.domain)
        st = study(ph.masks, ph.volume.data, ev.domain, [np.array(r["opacity"]["values"]) for r in tops])
        row = {"part": "phantoms", "phantom": seed, "materials": st["materials"], "isolated": st["isolated"],
               "fraction": st["fraction"], "isolated_by": st["isolated_by"], "seconds": res["seconds"],
               "evaluations": res["evaluations"], "values": [round(m.value, 3) for m in ph.materials],
               "voxels": [int(m.sum()) for m in ph.masks]}
        if with_oracle:
            row["isolable"] = int(sum(oracle(ph)))
        rows.append(row)
    return rows


def main(args) -> int:
    from ..cli import volume_from_arg
    parts = [p for p in (args.parts or ",".join(PARTS)).split(",") if p]
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        raise SystemExit(f"volserve bench search: unknown part {unknown[0]!r}; parts: {', '.join(PARTS)}")
    _emit(machine(), args)
    vols = [volume_from_arg(d) for d in _datasets(args)] if set(parts) & {"rate", "searches", "accuracy"} else []
    for vol in vols:
        if "rate" in parts:
            for row in rate(vol, args.repeat):
                _emit(row, args)
        fast_run = None
        if "searches" in parts:
            for basis in ("gaussian", "double_gaussian"):
                res = search(vol, basis)
                run = res.pop("_run")
                res.pop("_evaluator")
                if basis == "gaussian":
                    fast_run = run
                _emit(res, args)
        if "accuracy" in parts:
            for row in accuracy(vol, fast_run=fast_run):
                _emit(row, args)
    if "phantoms" in parts:
        rows = phantoms(list(range(1, 1 + int(os.environ.get("VOLSERVE_BENCH_PHANTOMS", "5")))))
        for row in rows:
            _emit(row, args)
        total = sum(r["materials"] for r in rows)
        _emit({"part": "phantoms_total", "phantoms": len(rows), "materials": total,
               "isolated": sum(r["isolated"] for r in rows),
               "fraction": sum(r["isolated"] for r in rows) / max(1, total),
               "isolable": sum(r.get("isolable", 0) for r in rows)}, args)
    return 0
