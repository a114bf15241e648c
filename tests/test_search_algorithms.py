"""TF search on synthetic objectives: each algorithm finds the maxima; seeded runs are reproducible, also across
checkpoint/restore and however the run is stepped; budgets and progress."""

from __future__ import annotations

import json

import numpy as np
import pytest

from volserve.search.algorithms import GradientAscent, LocalParams, SimulatedAnnealing, central_gradient, probes
from volserve.search.run import SearchConfig, SearchRun, unit_space

PEAK = np.array([0.3, 0.7, 0.55, 0.2])
PEAKS = [(6.0, PEAK), (4.5, np.array([0.8, 0.2, 0.3, 0.7])), (4.0, np.array([0.15, 0.15, 0.85, 0.85]))]


def smooth(x: np.ndarray) -> np.ndarray:
    """One broad bump, maximum 6 at PEAK (below the annealing abort threshold of 7)."""
    return 6.0 * np.exp(-((x - PEAK) ** 2).sum(axis=1) / (2 * 0.2 ** 2))


def multimodal(x: np.ndarray) -> np.ndarray:
    """Three narrow bumps plus a ripple of many small local maxima; global maximum ≈ 6.3 near PEAK."""
    v = sum(w * np.exp(-((x - c) ** 2).sum(axis=1) / (2 * 0.08 ** 2)) for w, c in PEAKS)
    return v + 0.3 * np.prod(np.cos(12 * np.pi * x), axis=1)


def _global_max(f, centre: np.ndarray) -> float:
    g = np.stack(np.meshgrid(*[np.linspace(c - 0.03, c + 0.03, 25) for c in centre], indexing="ij"), -1)
    return float(f(g.reshape(-1, 4)).max())


SPACE = unit_space(4)        # 6⁴ cells; parameters are the cube coordinates


# Annealing uses κ (Eq. 3.28): with Table 3.1's absolute σ thresholds an annealing seed in a smooth area records
# values that vary by less than 0.6 in its first 5 iterations and is cancelled by design, so on its own it would
# report the best first evaluation. Gradient ascent and the combined search pass with the table's σ thresholds.
CASES = [("gradient", "sigma"), ("combined", "sigma"), ("annealing", "kappa")]


@pytest.mark.parametrize("algorithm,threshold_on", CASES)
@pytest.mark.parametrize("objective", [smooth, multimodal], ids=["smooth", "multimodal"])
def test_each_algorithm_finds_the_maximum(algorithm, threshold_on, objective):
    run = SearchRun(SPACE, objective, SearchConfig(algorithm=algorithm, seed=3, threshold_on=threshold_on))
    progress = run.run()
    best = run.results()[0]
    top = _global_max(objective, PEAK)
    tolerance = 0.02 if algorithm != "annealing" else 0.05
    assert best["score"] >= (1 - tolerance) * top, (best, top)
    assert np.linalg.norm(np.array(best["unit"]) - PEAK) < 0.06
    assert progress.fraction == 1.0 and not progress.budget_exhausted
    assert len(run.results()) <= 20
    if objective is multimodal and algorithm != "annealing":
        # The top list keeps distinct maxima, not 20 copies of the best one (Eq. 3.29).
        units = np.array([r["unit"] for r in run.results()])
        found = [np.min(np.linalg.norm(units - c, axis=1)) < 0.05 for _, c in PEAKS]
        assert sum(found) >= 2, found


def test_gradient_ascent_alone_climbs_a_bump():
    h = SPACE.gradient_step()
    x0 = np.array([0.45, 0.55, 0.4, 0.35])
    ga = GradientAscent(x=x0, fx=float(smooth(x0[None])[0]), h=h)
    rng = np.random.default_rng(0)
    while not ga.done:
        pts = ga.propose(rng)
        ga.observe(smooth(pts), rng)
    assert ga.fx > 5.95 and np.linalg.norm(ga.x - PEAK) < 0.02
    assert ga.reason in ("converged", "step exhausted") and ga.iteration <= 50


def test_central_differences_and_clipping():
    x = np.array([0.0, 0.5])
    pts = probes(x, np.array([0.1, 0.1]))
    assert pts[1, 0] == 0.0 and pts[0, 0] == pytest.approx(0.1)     # clipped at the cube's face: one-sided
    g = central_gradient(pts, pts @ np.array([2.0, -3.0]))
    assert g == pytest.approx([2.0, -3.0])


def test_annealing_temperature_and_abort_threshold():
    rng = np.random.default_rng(1)
    sa = SimulatedAnnealing(x=np.full(2, 0.5), fx=1.0, radius=np.full(2, 0.05), p=LocalParams(sa_max_iterations=10))
    for n in range(10):
        sa.propose(rng)
        sa.observe(np.array([1.0 - 100.0]), rng)      # much worse: exp(-99/T) ~ 0 for every T ≤ 1
    assert sa.fx == 1.0 and sa.done and sa.reason == "max iterations" and len(sa.recorded) == 11
    sa = SimulatedAnnealing(x=np.full(2, 0.5), fx=1.0, radius=np.full(2, 0.05))
    sa.propose(rng)
    sa.observe(np.array([7.5]), rng)
    assert sa.done and sa.reason == "abort threshold" and sa.fx == 7.5


def _config(**kw) -> SearchConfig:
    return SearchConfig(**{"algorithm": "combined", "seed": 11, **kw})


def _signature(run: SearchRun):
    return json.dumps(run.results(), sort_keys=True), run.evaluations, run.retired


@pytest.mark.parametrize("algorithm", ["gradient", "annealing", "combined"])
def test_same_seed_same_results_however_stepped_and_restored(algorithm):
    cfg = _config(algorithm=algorithm, chunk=37)
    ref = SearchRun(SPACE, multimodal, cfg)
    ref.run()
    assert ref.evaluations > 1296
    # Stepped with another chunk size: the same sequence of evaluations, the same results.
    other = SearchRun(SPACE, multimodal, _config(algorithm=algorithm, chunk=500))
    other.run()
    assert _signature(other) == _signature(ref)
    # Checkpoint → JSON text → restore, at several points: inside the first iteration's batch, at a round
    # boundary, and deep in the local searches.
    for stop in (5, 36, 40, 80):
        run = SearchRun(SPACE, multimodal, cfg)
        for _ in range(stop):
            run.step()
        text = json.dumps(run.checkpoint(), allow_nan=False)
        resumed = SearchRun.restore(json.loads(text), multimodal, SPACE)
        resumed.run()
        assert _signature(resumed) == _signature(ref), stop
    different = SearchRun(SPACE, multimodal, _config(algorithm=algorithm, seed=12, chunk=37))
    different.run()
    assert _signature(different) != _signature(ref)


class Recorder:
    def __init__(self, f):
        self.f, self.points = f, []

    def __call__(self, x):
        self.points.extend(x.tolist())
        return self.f(x)


def test_evaluation_budget_is_exact_and_a_prefix_of_the_full_run():
    full = Recorder(multimodal)
    SearchRun(SPACE, full, _config(chunk=50)).run()
    cut = Recorder(multimodal)
    run = SearchRun(SPACE, cut, _config(chunk=50, max_evaluations=1500))
    progress = run.run()
    assert progress.evaluations == 1500 and progress.budget_exhausted and progress.fraction == 1.0
    assert cut.points == full.points[:1500]
    # Restored halfway through, the budgeted run ends the same.
    half = SearchRun(SPACE, multimodal, _config(chunk=50, max_evaluations=1500))
    for _ in range(28):
        half.step()
    resumed = SearchRun.restore(json.loads(json.dumps(half.checkpoint())), multimodal, SPACE)
    resumed.run()
    assert _signature(resumed) == _signature(run)


def test_progress_is_monotone_and_ends_at_one():
    run = SearchRun(SPACE, smooth, _config(chunk=64))
    fractions, bests = [], []
    while not run.finished:
        p = run.step()
        fractions.append(p.fraction)
        if p.best_score is not None:
            bests.append(p.best_score)
        assert p.eta_s is None or p.eta_s >= 0
    assert all(0 <= f <= 1 for f in fractions) and fractions == sorted(fractions) and fractions[-1] == 1.0
    assert bests == sorted(bests)
    assert p.active_seeds == 0 and p.phase == "finished"


def test_seconds_budget_stops_the_run():
    def slow(x):
        import time
        time.sleep(0.002 * len(x))
        return smooth(x)

    run = SearchRun(SPACE, slow, _config(max_seconds=0.3, chunk=16))
    p = run.run()
    assert p.budget_exhausted and p.evaluations < 1296 and run.results()


def test_table_3_1_seed_counts_and_keep_25():
    from volserve.search.space import SPACES
    assert {k: s.seeds for k, s in SPACES.items()} == {"gaussian": 216, "ramp": 216, "double_gaussian": 2500,
                                                       "ramp_gaussian": 2500}
    from volserve.search.space import GAUSSIAN
    run = SearchRun(GAUSSIAN, lambda x: x[:, 0] * 5 + x[:, 1], _config())
    first = run.step()
    assert first.phase == "init" and first.evaluations == 64
    while run.phase == "init":
        run.step()
    assert run.evaluations == 216 and len(run.seeds) == 25


def test_bad_objectives_and_checkpoints_are_refused():
    with pytest.raises(ValueError):
        SearchRun(SPACE, lambda x: np.full(len(x), np.nan), _config()).step()
    with pytest.raises(ValueError):
        SearchRun(SPACE, lambda x: np.zeros(len(x) + 1), _config()).step()
    run = SearchRun(SPACE, smooth, _config())
    run.step()
    with pytest.raises(ValueError):
        SearchRun.restore(run.checkpoint(), smooth, unit_space(4, cells=5))
    with pytest.raises(ValueError):
        SearchRun.restore({**run.checkpoint(), "version": 99}, smooth, SPACE)
    with pytest.raises(ValueError):
        SearchConfig(algorithm="hill-climbing")
