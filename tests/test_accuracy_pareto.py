"""``volserve bench render --pareto``: its rows, the summary per VTK point, the frontier and the plot."""

from __future__ import annotations

import argparse

import pytest

from volserve.bench import pareto
from volserve.bench.vtk_peer import available as vtk_available

FRAME_KEYS = {"renderer", "settings", "ms_median", "rmse", "rmse_covered", "max_abs", "gt_step"}


def test_frontier_and_summary_pick_the_fastest_setting_no_worse_than_vtk():
    rows = [{"renderer": "volserve", "settings": {"step": s}, "ms_median": ms, "rmse_covered": e}
            for s, ms, e in ((0.5, 10.0, 1e-4), (1.0, 5.0, 4e-4), (2.0, 3.0, 2e-3), (4.0, 4.0, 5e-3))]
    rows += [{"renderer": "vtk", "settings": {"sample_distance": 1.0}, "ms_median": 20.0, "rmse_covered": 5e-4,
              "dataset": "x", "dims": [1, 1, 1], "width": 8},
             {"renderer": "vtk", "settings": {"sample_distance": 0.1}, "ms_median": 90.0, "rmse_covered": 1e-5,
              "dataset": "x", "dims": [1, 1, 1], "width": 8}]
    assert [r["settings"]["step"] for r in pareto.frontier(rows)] == [2.0, 1.0, 0.5]    # step 4 is dominated
    s = pareto.summarise(rows)
    assert s[0]["settings"] == {"step": 1.0} and s[0]["ratio_vtk_over_volserve"] == pytest.approx(4.0)
    assert s[1]["settings"] is None and s[1]["ratio_vtk_over_volserve"] is None
    assert "no setting as accurate" in pareto.pareto_table(s)


@pytest.mark.skipif(not vtk_available(), reason="vtk wheel not installed (pip install '.[bench]')")
def test_pareto_bench_rows_and_plot(tmp_path, monkeypatch):
    monkeypatch.setattr(pareto, "OUR_STEPS", (1.0, 2.0))
    monkeypatch.setattr(pareto, "VTK_STEPS", (1.0,))
    args = argparse.Namespace(json=True, dataset=["synthetic:marschner_lobb"], sizes="24", repeat=1, ref_pixels=64,
                              no_vtk=False, plot=str(tmp_path / "p.png"))
    rows = pareto.run(args)
    frames = [r for r in rows if r["kind"] == "frame"]
    assert {r["renderer"] for r in frames} == {"volserve", "vtk"}
    assert len([r for r in frames if r["renderer"] == "volserve"]) == 2 * len(pareto.PREINTEGRATED) * len(pareto.ADAPTIVE)
    for r in frames:
        assert FRAME_KEYS <= set(r) and r["rmse_covered"] >= r["rmse"]
    (summary,) = [r for r in rows if r["kind"] == "pareto"]
    if summary["settings"] is not None:
        assert summary["rmse_covered"] <= summary["vtk_rmse_covered"]
    assert any(r["kind"] == "floor_ratio" for r in rows)
    assert (tmp_path / "p.png").stat().st_size > 10_000
