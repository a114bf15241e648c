"""``volserve bench serve --scenario job`` (issue 7): orbit without and with a running TF search, alternately.

The embedded server renders with the fake engine (no GL frames); its job worker runs a real, tiny GL search
(phantom 32³, 16² images, 2 views), so the row shows the job worked during its phase and was cancelled.
Phases of 2.5 s span several of the job's 0.5 s progress reports. No timing is checked: only the row's structure and what the job did.
"""

from __future__ import annotations

import argparse
import json
import os

import pytest

from conftest import ROOT
from volserve.bench import serve as bench_serve

pytestmark = [pytest.mark.e2e]

PHASE_KEYS = {"phase", "repeat", "seconds", "updates", "frames", "frames_per_s", "latency_ms_p50", "latency_ms_p95",
              "render_ms_p50", "frame_size", "frame_pixels_p50", "lod_rung_p50"}


def test_bench_serve_job_row(capsys, monkeypatch):
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(ROOT / "tests"), str(ROOT / "server"), str(ROOT / "client"),
                                                      os.environ.get("PYTHONPATH", "")]))
    args = argparse.Namespace(scenario="job", json=True, url=None, dataset=["synthetic:phantom"], seconds=2.5,
                              repeat=1, engine="fake_engine:FakeEngine",
                              job_params=json.dumps({"resolution": 16, "views": 2}), clients=1,
                              # nice 1, not 10: on a machine loaded by other tests a nice-10 job can get no
                              # CPU for a whole 2.5 s phase (the niceness working); reports every 0.5 s
                              jobs_config={"nice": 1, "report_s": 0.5})
    assert bench_serve.main(args) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(rows) == 1
    row = rows[0]
    assert row["scenario"] == "job" and row["engine"] == "fake_engine:FakeEngine"
    assert row["jobs_config"] == {"workers": 1, "nice": 1, "report_s": 0.5}
    assert row["volume"] == {"synthetic": {"kind": "phantom"}}
    # without, with, without: the with-phase sits between two without-phases
    assert [p["phase"] for p in row["phases"]] == ["without", "with_job", "without"]
    for p in row["phases"]:
        assert PHASE_KEYS <= set(p), p
        assert p["updates"] >= 1 and p["frames"] >= 1 and p["latency_ms_p50"] is not None
        assert p["render_ms_p50"] is not None
    with_job = row["phases"][1]["job"]
    assert with_job["state_during"] == "running"
    assert with_job["evaluations"] > 0 and row["job_evaluations"] == with_job["evaluations"]
    assert with_job["end_state"] == "cancelled" and row["jobs_cancelled"] == 1
    assert with_job["params"]["resolution"] == 16 and with_job["params"]["views"] == 2
    assert set(row["medians"]) == {"without", "with_job"}
    assert row["medians"]["with_job"]["evaluations_per_s"] > 0
    # the embedded server's processes (/proc): the job worker runs at the configured niceness above the
    # gateway's, the render worker at the gateway's
    nice = row["phases"][1]["nice"]
    assert nice["job_worker"] == [nice["gateway"][0] + 1] and nice["render_worker"] == nice["gateway"], nice
    assert row["phases"][1]["cpu_s"]["job_worker"] > 0
    assert "with_job" in bench_serve._describe(row)
