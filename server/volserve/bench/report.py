"""Markdown tables from ``volserve bench render --json`` output (for docs/BENCHMARKS.md)."""

from __future__ import annotations

import json
import sys
from collections import defaultdict


def _f(x, fmt):
    return "–" if x is None else format(x, fmt)


def render_table(rows: list[dict]) -> str:
    groups: dict[tuple, dict[str, dict]] = defaultdict(dict)
    inter = []
    for r in rows:
        if r["renderer"].endswith("-interactive"):
            inter.append(r)
            continue
        groups[(r["dataset"], tuple(r["dims"]), r["width"], r["step"])].setdefault(r["renderer"], {})[r["compositing"]] = r
    out = ["| dataset | image | step | volserve ms | RMSE | max abs | PSNR | VTK ms | VTK RMSE | VTK max abs | VTK/volserve time | floor ms |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    comps = sorted({c for g in groups.values() for c in g.get("volserve", {})})
    others = sorted({r["renderer"] for r in rows if r.get("algorithm") not in (None, "raycast")
                     and not r["renderer"].endswith("-interactive")})
    if others:
        return renderers_table(groups, ["volserve", *others], inter)
    if comps != ["extinction"]:
        return compositing_table(groups, comps, inter)
    for (ds, dims, w, step), g in groups.items():
        o = g.get("volserve", {}).get("extinction", {})
        v = g.get("vtk", {}).get("extinction", {})
        f = next(iter(g.get("floor", {}).values()), {})
        ratio = v.get("ratio_vtk_over_volserve")
        out.append(f"| {ds} {'×'.join(map(str, dims))} | {w}² | {step} | {_f(o.get('ms_median'), '.1f')} | "
                   f"{_f(o.get('rmse'), '.2e')} | {_f(o.get('max_abs'), '.3f')} | {_f(o.get('psnr'), '.1f')} | "
                   f"{_f(v.get('ms_median'), '.1f')} | {_f(v.get('rmse'), '.2e')} | {_f(v.get('max_abs'), '.3f')} | "
                   f"{_f(ratio, '.2f')} | {_f(f.get('ms_median'), '.1f')} |")
    return "\n".join(out + _interactive(inter))


def _interactive(inter: list[dict]) -> list[str]:
    if not inter:
        return []
    out = ["", "| interactive frame | image | step | ms |", "|---|---|---|---|"]
    for r in inter:
        who = "" if r["renderer"] == "volserve-interactive" else f" ({r['renderer'][:-len('-interactive')]})"
        out.append(f"| {r['dataset']} {'×'.join(map(str, r['dims']))}{who} | {r['width']}² | {r['step']} | "
                   f"{r['ms_median']:.1f} |")
    return out


def compositing_table(groups: dict, comps: list[str], inter: list[dict]) -> str:
    """One row per configuration, time and error of each compositing form side by side."""
    head = "| dataset | image | step | " + " | ".join(f"{c} ms | {c} RMSE | {c} max abs" for c in comps) + " |"
    out = [head, "|" + "---|" * (3 + 3 * len(comps))]
    for (ds, dims, w, step), g in groups.items():
        cells = []
        for c in comps:
            r = g.get("volserve", {}).get(c, {})
            cells += [_f(r.get("ms_median"), ".1f"), _f(r.get("rmse"), ".2e"), _f(r.get("max_abs"), ".3f")]
        out.append(f"| {ds} {'×'.join(map(str, dims))} | {w}² | {step} | " + " | ".join(cells) + " |")
    return "\n".join(out + _interactive(inter))


def renderers_table(groups: dict, names: list[str], inter: list[dict]) -> str:
    """``--renderer raycast,slicing``: per configuration and compositing form, each renderer's time and error."""
    head = "| dataset | image | step | compositing | " + " | ".join(f"{n} ms | {n} RMSE" for n in names) + " |"
    out = [head, "|" + "---|" * (4 + 2 * len(names))]
    for (ds, dims, w, step), g in groups.items():
        for c in sorted({c for n in names for c in g.get(n, {})}):
            cells = []
            for n in names:
                r = g.get(n, {}).get(c, {})
                cells += [_f(r.get("ms_median"), ".1f"), _f(r.get("rmse"), ".2e")]
            out.append(f"| {ds} {'×'.join(map(str, dims))} | {w}² | {step} | {c} | " + " | ".join(cells) + " |")
    return "\n".join(out + _interactive(inter))


if __name__ == "__main__":
    print(render_table([json.loads(line) for line in open(sys.argv[1]) if line.strip()]))
