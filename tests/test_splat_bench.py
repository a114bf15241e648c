"""``volserve bench splat`` runs and keeps its JSON contract (speed is never asserted)."""

from __future__ import annotations

import argparse
import json

from volserve.bench import splat as bench_splat
from volserve.cli import build_parser


def test_bench_splat_json_lines(capsys):
    args = build_parser().parse_args(["bench", "splat", "--json", "--dataset", "synthetic:marschner_lobb:24",
                                      "--frames", "8", "--size", "32", "--ref-pixels", "96"])
    rows = bench_splat.run(args)
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert lines == json.loads(json.dumps(rows))
    kinds = [r["kind"] for r in rows]
    assert kinds[0] == "machine" and rows[0]["gl"]["renderer"] and {"splats", "rotation", "popping", "error"} <= set(kinds)
    names = ["raycast", "slicing", "splat_axis", "splat_view", "splat_layered"]
    splats = next(r for r in rows if r["kind"] == "splats")
    assert splats["own_value"] <= splats["splat_layered"] <= splats["splat_axis"] == splats["splat_view"]
    assert splats["splat_axis"] <= splats["voxels"] == 24 ** 3
    rot = {r["renderer"]: r for r in rows if r["kind"] == "rotation"}
    assert list(rot) == names and rot["splat_view"]["fps_ratio_to_splat_view"] == 1.0
    for r in rot.values():
        assert r["frames"] == 8 and r["fps"] > 0 and r["fps_ratio_to_splat_view"] == r["fps"] / rot["splat_view"]["fps"]
    pop = {r["renderer"]: r for r in rows if r["kind"] == "popping"}
    assert list(pop) == names
    for r in pop.values():
        assert r["flip_frames"] and r["change_across_flip"] >= 0 and r["change_mid_sector"] >= 0
        assert 0 < r["flip_azimuth"] < 360
    # the view-independent renderers do not pop: the +-0.05 degree pair changes as little at the flip
    assert pop["raycast"]["change_across_flip"] < 2 * pop["raycast"]["change_mid_sector"] + 1e-4
    err = {(r["renderer"], r["compositing"]): r for r in rows if r["kind"] == "error"}
    assert set(err) == {(n, c) for n in names for c in ("extinction", "alpha_first_order")}
    for (n, c), r in err.items():
        assert {"rmse", "rmse_covered", "max_abs", "psnr", "gt_step"} <= set(r)
        if c == "alpha_first_order":
            assert r["rmse_covered"] > err[n, "extinction"]["rmse_covered"] and r["alpha_minus_extinction_rmse"] > 0


def test_bench_splat_refuses_unknown_renderers():
    args = argparse.Namespace(renderer="splat_sheet", dataset=None, size=16, frames=2, json=True, step=1.0, ert=0.0,
                              shading=False, elevation=20.0, ref_pixels=16)
    try:
        bench_splat.run(args)
    except SystemExit as e:
        assert "splat_sheet" in str(e)
    else:
        raise AssertionError("an unknown renderer must be refused")
