"""The benchmark commands run and keep their JSON contract; VTK sees the same scene we do."""

from __future__ import annotations

import argparse
import json

import pytest

from volserve.bench import render as bench_render
from volserve.bench.report import render_table
from volserve.bench.vtk_peer import available as vtk_available

KEYS = {"renderer", "dataset", "width", "height", "step", "compositing", "ms_median", "rmse", "max_abs", "psnr"}


def _args(**kw) -> argparse.Namespace:
    base = dict(json=True, dataset=["synthetic:marschner_lobb"], sizes="32", steps="1", compositing="extinction,alpha_first_order",
                repeat=1, ref_pixels=128, no_vtk=True)
    return argparse.Namespace(**{**base, **kw})


def test_bench_render_json_lines(capsys):
    rows = bench_render.run(_args())
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert lines == json.loads(json.dumps(rows))
    assert {r["renderer"] for r in rows} == {"volserve", "floor", "volserve-interactive"}
    for r in rows:
        assert KEYS <= set(r)
    ours = {r["compositing"]: r for r in rows if r["renderer"] == "volserve"}
    assert ours["extinction"]["rmse"] < ours["alpha_first_order"]["rmse"] < 0.1
    # every measured row names its converged ground truth and its covered-pixel error
    for r in rows:
        if r["renderer"] == "volserve":
            assert {"rmse_covered", "gt_step", "gt_change", "lut_entries", "lut_error"} <= set(r)
            assert r["rmse_covered"] >= r["rmse"] and r["gt_step"] <= 0.125
    assert "| dataset |" in render_table(rows)


@pytest.mark.skipif(not vtk_available(), reason="vtk wheel not installed (pip install '.[bench]')")
def test_vtk_peer_renders_the_same_scene(capsys):
    """VTK's image agrees with our ground truth about as well as ours does: same camera, TF, box."""
    rows = bench_render.run(_args(no_vtk=False, compositing="extinction", sizes="48", steps="0.5"))
    vtk = next(r for r in rows if r["renderer"] == "vtk")
    ours = next(r for r in rows if r["renderer"] == "volserve")
    assert vtk["rmse"] < 0.02 and ours["rmse"] < 0.02, (vtk, ours)
    assert vtk["ratio_vtk_over_volserve"] > 0


def test_bench_shading_rows(capsys):
    from volserve.bench.shading import main
    assert main(_args(sizes="24", steps="1", compositing="extinction")) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    by = {r["renderer"]: r for r in rows}
    assert set(by) == {"volserve-unshaded", "volserve-on_the_fly", "volserve-precomputed"}
    # Against the shaded reference both gradient sources beat leaving shading off.
    assert by["volserve-on_the_fly"]["rmse"] < by["volserve-unshaded"]["rmse"]
    assert by["volserve-precomputed"]["rmse"] < by["volserve-unshaded"]["rmse"]


def test_bench_render_both_renderers_side_by_side(capsys):
    """--renderer raycast,slicing: each renderer's error beside its time; slicing skips MIP."""
    rows = bench_render.run(_args(renderer="raycast,slicing", compositing="extinction,mip"))
    by = {(r["renderer"], r["compositing"]) for r in rows}
    assert {("volserve", "extinction"), ("volserve-slicing", "extinction"), ("volserve", "mip")} <= by
    assert ("volserve-slicing", "mip") not in by
    assert {"volserve-interactive", "volserve-slicing-interactive"} <= {r["renderer"] for r in rows}
    sl = next(r for r in rows if r["renderer"] == "volserve-slicing" and r["compositing"] == "extinction")
    ray = next(r for r in rows if r["renderer"] == "volserve" and r["compositing"] == "extinction")
    assert KEYS <= set(sl) and sl["algorithm"] == "slicing"
    assert sl["rmse"] < 2 * ray["rmse"] + 1e-3
    table = render_table(rows)
    assert "volserve-slicing ms" in table and "(volserve-slicing)" in table
    with pytest.raises(SystemExit):
        bench_render.run(_args(renderer="splat"))
