"""``volserve search`` and ``volserve jobs`` against an embedded server (GL search on a small phantom), and the
``[jobs]`` configuration table."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from conftest import ROOT
from volserve.jobs.config import JobsConfig

ENV = {**os.environ, "PYTHONPATH": f"{ROOT / 'server'}{os.pathsep}{ROOT / 'client'}"}


def _volserve(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "volserve", *args], env=ENV, capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.slow
def test_search_then_jobs_ls_and_results_on_the_same_state_dir(tmp_path):
    state, out = tmp_path / "state", tmp_path / "out"
    r = _volserve("search", "synthetic:phantom:32", "--resolution", "32", "--evaluations", "120", "--seed", "4",
                  "--colormap", "ct", "--state-dir", str(state), "--out", str(out), "--json", "--no-progress")
    assert r.returncode == 0, r.stderr[-3000:]
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    job, results = doc["job"], doc["results"]
    assert job["state"] == "finished" and job["evaluations"] == 120
    assert 1 <= len(results) <= 20 and results[0]["rank"] == 1
    assert results[0]["score"] == pytest.approx(job["best_score"])
    assert results[0]["tf"]["colormap"] == "ct" and results[0]["group"] == 0
    for row in results:
        assert (out / f"rank-{row['rank']:02d}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert json.loads((out / f"rank-{row['rank']:02d}.json").read_text())["tf"] == row["tf"]
    ls = _volserve("jobs", "ls", "--state-dir", str(state), "--json")
    assert ls.returncode == 0, ls.stderr[-3000:]
    listed = json.loads(ls.stdout)
    assert [j["id"] for j in listed] == [job["id"]] and listed[0]["state"] == "finished"
    table = _volserve("jobs", "results", job["id"], "--state-dir", str(state))
    assert table.returncode == 0, table.stderr[-3000:]
    lines = table.stdout.splitlines()
    assert lines[0].startswith(f"job {job['id']}: finished")
    assert lines[1].split()[:4] == ["rank", "score", "group", "mu"] and len(lines) == 3 + len(results)
    bad = _volserve("jobs", "cancel", "j-nope", "--state-dir", str(state))
    assert bad.returncode != 0 and "no job 'j-nope'" in bad.stderr


def test_jobs_config_from_the_config_file(tmp_path):
    cfg = tmp_path / "volserve.toml"
    cfg.write_text("[limits]\nmax_image_side = 2048\n\n[jobs]\nworkers = 2\nthreads = 3\nlease_s = 6\n")
    jc = JobsConfig.load(cfg, {"nice": 5})
    assert (jc.workers, jc.threads, jc.lease_s, jc.nice) == (2, 3, 6.0, 5)
    assert jc.worker_env() == {"LP_NUM_THREADS": "3"}
    from volserve.net.limits import Limits
    assert Limits.load(cfg).max_image_side == 2048          # the limits reader skips the [jobs] table
    with pytest.raises(ValueError, match="unknown jobs setting"):
        JobsConfig.from_mapping({"wokers": 2})
    with pytest.raises(ValueError, match="lease_s"):
        JobsConfig(lease_s=1.0, report_s=1.0)
    assert JobsConfig.load(None) == JobsConfig()
