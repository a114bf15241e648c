"""``volserve bench light`` runs and reports what it claims (numbers, not speed: timings are never pass/fail)."""

from __future__ import annotations

import json

from volserve.cli import main


def test_bench_light_sat_rows(capsys):
    assert main(["bench", "light", "--json", "--parts", "sat", "--sat-sizes", "16,40", "--repeat", "1"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines() if line.startswith("{")]
    sat = [r for r in rows if r["section"] == "sat"]
    assert [r["cells"] for r in sat] == ["16^3", "40^3"]
    for r in sat:
        assert r["max_rel_error"] <= 1e-4 and r["max_abs_error_per_cell"] <= r["bound_abs_per_cell"]
        assert r["build_ms"] > 0 and r["bytes"] == (int(r["cells"].split("^")[0]) + 1) ** 3 * 8
    assert rows[0]["section"] == "machine" and rows[0]["cl_fp64"] in (True, False)
