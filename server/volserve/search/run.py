"""One TF search as a resumable state machine (thesis Sections 3.5–3.6, Algorithm 3).

Flow: one seed per grid cell at a random position in its cell; the first
iteration (evaluating every seed) is done for all, then the best
``keep_seeds`` (25) go on; every active seed runs its local search
(:mod:`.algorithms`) one iteration per round; every ``decision_interval``
(5) iterations a seed's cell is cancelled or subdivided by the σ (Eq. 3.27)
of the values it obtained in those iterations — or by κ (Eq. 3.28) when
``threshold_on == "kappa"``; every evaluation is offered to the top list
(:mod:`.toplist`). The run ends when no seed is active or the budget is spent.

Subdivision: the cell is cut into thirds along its widest axis; the seed keeps
the third that holds its current point and the other two get one injected seed
each, at a random position (Table 3.1: 2 injected seeds per subdivision), so
every cell keeps one seed. At most ``max_depth`` subdivisions per lineage.

Driving it: :meth:`SearchRun.step` evaluates at most ``chunk`` points (one
objective call) and, when a round's batch is complete, runs that round's
logic; a caller loops ``while not run.finished: run.step()`` and may
:meth:`checkpoint` between any two steps. The objective is injected (a
callable from an (n, d) array of unit-cube points to n scores), so tests use
synthetic functions and the job worker the renderer.

Reproducibility: every random draw comes from one seeded ``numpy`` PCG64
generator, drawn only in the round logic in a fixed order; a budget in
evaluations cuts the last batch after exactly that many points. The same
space, config, seed and evaluation budget therefore give identical results
however the run is stepped and across any checkpoint/restore (the
checkpoint is JSON holding the generator state; floats round-trip exactly).
A budget in seconds is by nature not reproducible.
"""

from __future__ import annotations

import time
from itertools import groupby
from dataclasses import asdict, dataclass, field
from typing import Any, Callable

import numpy as np

from .algorithms import ALGORITHMS, LocalParams, LocalSearch, local_from_json, make_local, recorded_sigma
from .space import Axis, ParameterSpace, space as space_of
from .toplist import SIMILARITY_EPSILON, TOP_SIZE, TopList

Objective = Callable[[np.ndarray], np.ndarray]

CHECKPOINT_VERSION = 1


@dataclass(frozen=True)
class SearchConfig:
    """Everything that defines a run besides the space and the objective; defaults are thesis Table 3.1."""

    algorithm: str = "combined"
    seed: int = 0
    max_evaluations: int | None = None
    max_seconds: float | None = None
    #: None: one per grid cell of the space (216 or 2500).
    initial_seeds: int | None = None
    keep_seeds: int = 25
    top_size: int = TOP_SIZE
    similarity_epsilon: float = SIMILARITY_EPSILON
    decision_interval: int = 5
    sigma_lower: float = 0.6
    sigma_upper: float = 3.2
    threshold_on: str = "sigma"
    injected_seeds: int = 2
    max_depth: int = 3
    #: Half-step of the central differences, in 8-bit TF entries (space.gradient_step).
    gradient_entries: float = 1.0
    local: LocalParams = field(default_factory=LocalParams)
    #: Most points one step() hands to the objective.
    chunk: int = 64

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"unknown algorithm {self.algorithm!r}; expected one of {ALGORITHMS}")
        if self.threshold_on not in ("sigma", "kappa"):
            raise ValueError("threshold_on must be 'sigma' or 'kappa'")
        if self.injected_seeds != 2:
            # Thirds along one axis hold the kept seed and exactly two injected ones.
            raise ValueError("subdivision into thirds injects exactly 2 seeds")
        if self.max_evaluations is not None and self.max_evaluations < 1:
            raise ValueError("max_evaluations must be >= 1")
        if self.chunk < 1 or self.keep_seeds < 1:
            raise ValueError("chunk and keep_seeds must be >= 1")

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, o: dict[str, Any]) -> SearchConfig:
        o = dict(o)
        o["local"] = LocalParams(**o.get("local", {}))
        return cls(**o)


@dataclass
class Seed:
    """A seed: its cell, its local search (None until its first evaluation), and its decision window."""

    id: int
    lo: np.ndarray
    hi: np.ndarray
    depth: int
    x: np.ndarray
    fx: float | None = None
    search: LocalSearch | None = None
    window: list[float] = field(default_factory=list)
    sigma: float | None = None
    state: str = "new"          # new → active → done | cancelled
    reason: str = ""

    def to_json(self) -> dict[str, Any]:
        return {"id": self.id, "lo": self.lo.tolist(), "hi": self.hi.tolist(), "depth": self.depth,
                "x": self.x.tolist(), "fx": self.fx, "search": None if self.search is None else self.search.to_json(),
                "window": list(self.window), "sigma": self.sigma, "state": self.state, "reason": self.reason}

    @classmethod
    def from_json(cls, o: dict[str, Any]) -> Seed:
        return cls(id=o["id"], lo=np.asarray(o["lo"], float), hi=np.asarray(o["hi"], float), depth=o["depth"],
                   x=np.asarray(o["x"], float), fx=o["fx"],
                   search=None if o["search"] is None else local_from_json(o["search"]),
                   window=list(o["window"]), sigma=o["sigma"], state=o["state"], reason=o["reason"])


@dataclass(frozen=True)
class Progress:
    fraction: float
    evaluations: int
    best_score: float | None
    eta_s: float | None
    budget_exhausted: bool
    active_seeds: int
    phase: str

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


class SearchRun:
    """A resumable TF search over ``space`` driven by :meth:`step` (see the module docstring)."""

    def __init__(self, space: ParameterSpace, objective: Objective, config: SearchConfig = SearchConfig()) -> None:
        self.space = space
        self.objective = objective
        self.config = config
        self.rng = np.random.default_rng(config.seed)
        self.top = TopList(config.top_size, config.similarity_epsilon)
        self.seeds: list[Seed] = []            # live seeds only; finished ones are counted in ``retired``
        self.retired: dict[str, int] = {}
        self.next_id = 0
        self.phase = "init"                      # init → search → finished
        self.round = 0
        self.evaluations = 0
        self.elapsed = 0.0
        self.budget_exhausted = False
        self.pending: np.ndarray | None = None   # the round's batch
        self.owners: list[int] = []              # seed id of each pending point
        self.scores: list[float] = []            # scores of the batch's first points
        self._fraction = 0.0
        self._h = space.gradient_step(config.gradient_entries)
        self._place_initial_seeds()

    # -- driving -------------------------------------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        return self.phase == "finished"

    def step(self, limit: int | None = None) -> Progress:
        """Evaluate at most ``config.chunk`` points (and at most ``limit``); finish a round when its batch is complete.

        ``limit`` lets a caller keep steps short (a job worker checks for cancellation and reports
        progress between steps); like ``chunk`` it changes nothing in the results.
        """
        if self.finished:
            return self.progress()
        cfg = self.config
        if cfg.max_seconds is not None and self.elapsed >= cfg.max_seconds:
            return self._finish(budget=True)
        if self.pending is None:
            self._next_batch()
            if self.finished:
                return self.progress()
        start = len(self.scores)
        n = min(cfg.chunk if limit is None else max(1, min(cfg.chunk, int(limit))), len(self.pending) - start)
        if cfg.max_evaluations is not None:
            n = min(n, cfg.max_evaluations - self.evaluations)
        if n > 0:
            pts = self.pending[start:start + n]
            t = time.perf_counter()
            values = np.asarray(self.objective(pts), dtype=np.float64).reshape(-1)
            self.elapsed += time.perf_counter() - t
            if values.shape != (n,):
                raise ValueError(f"the objective returned {values.shape[0]} scores for {n} points")
            if not np.all(np.isfinite(values)):
                raise ValueError("the objective returned a non-finite score")
            for k, (p, v) in enumerate(zip(pts, values)):
                self.top.offer(p, self.space.params(p), float(v), self.evaluations + k)
            self.evaluations += n
            self.scores.extend(float(v) for v in values)
        if len(self.scores) == len(self.pending):
            self._end_round()
        elif cfg.max_evaluations is not None and self.evaluations >= cfg.max_evaluations:
            return self._finish(budget=True)
        return self.progress()

    def run(self) -> Progress:
        """Step until finished (for tests and embedded use)."""
        while not self.finished:
            self.step()
        return self.progress()

    # -- rounds --------------------------------------------------------------------------------------------------
    def _place_initial_seeds(self) -> None:
        cells = np.array(self.space.cells)
        n = self.config.initial_seeds or int(np.prod(cells))
        if n == int(np.prod(cells)):
            idx = np.array(np.unravel_index(np.arange(n), tuple(cells))).T
            los, his = idx / cells, (idx + 1) / cells
        else:
            # A seed count that is not the grid's: cells along the first axis only (tests, tiny budgets).
            los = np.zeros((n, self.space.dim))
            his = np.ones((n, self.space.dim))
            los[:, 0] = np.arange(n) / n
            his[:, 0] = (np.arange(n) + 1) / n
        for lo, hi in zip(los, his):
            self._add_seed(lo, hi, 0)

    def _add_seed(self, lo: np.ndarray, hi: np.ndarray, depth: int) -> Seed:
        x = lo + self.rng.random(len(lo)) * (hi - lo)
        seed = Seed(self.next_id, lo.astype(float), hi.astype(float), depth, x)
        self.next_id += 1
        self.seeds.append(seed)
        return seed

    def _active(self) -> list[Seed]:
        return [s for s in self.seeds if s.state in ("new", "active")]

    def _next_batch(self) -> None:
        batch, owners = [], []
        for s in self._active():
            pts = s.x[None] if s.state == "new" else s.search.propose(self.rng)
            batch.append(pts)
            owners.extend([s.id] * len(pts))
        if not batch:
            self._finish(budget=False)
            return
        self.pending, self.owners, self.scores = np.vstack(batch), owners, []

    def _end_round(self) -> None:
        values = np.asarray(self.scores)
        by_id = {s.id: s for s in self.seeds}
        cfg = self.config
        start = 0
        order: list[int] = []
        for sid, group in groupby(self.owners):      # a seed's points are contiguous in the batch
            order.append(sid)
            n = len(list(group))
            s, v = by_id[sid], values[start:start + n]
            start += n
            if s.state == "new":
                s.fx = float(v[0])
                s.window.append(s.fx)
                continue
            s.search.observe(v, self.rng)
            s.x, s.fx = s.search.x.copy(), s.search.fx
            s.window.extend(float(a) for a in v)
            if s.search.done:
                s.state, s.reason = "done", s.search.reason
        self.pending, self.owners, self.scores = None, [], []
        if self.phase == "init":
            self._keep_best()
            self.phase = "search"
        else:
            for sid in order:
                s = by_id[sid]
                if s.state == "new":
                    self._start(s)
            self._decide([by_id[sid] for sid in order])
        self._retire()
        self.round += 1
        if cfg.max_evaluations is not None and self.evaluations >= cfg.max_evaluations and self._active():
            self._finish(budget=True)

    def _start(self, s: Seed) -> None:
        radius = self.config.local.radius * (s.hi - s.lo)
        s.search = make_local(self.config.algorithm, s.x, s.fx, self._h, radius, self.config.local)
        s.state = "active"
        s.window = [s.fx]
        if s.search.done:
            s.state, s.reason = "done", s.search.reason

    def _keep_best(self) -> None:
        ranked = sorted(self.seeds, key=lambda s: (-s.fx, s.id))
        for k, s in enumerate(ranked):
            if k < self.config.keep_seeds:
                self._start(s)
            else:
                s.state, s.reason = "cancelled", "not among the best first evaluations"

    def _decide(self, seeds: list[Seed]) -> None:
        """Cancellation and subdivision of the seeds that completed a decision interval this round."""
        cfg = self.config
        due = [s for s in seeds if s.state == "active" and s.search.iteration > 0
               and s.search.iteration % cfg.decision_interval == 0]
        for s in due:
            s.sigma = recorded_sigma(s.window)
            s.window = [s.fx]
        live = [s.sigma for s in self._active() if s.sigma is not None]
        mean_sigma = sum(live) / len(live) if live else 0.0
        for s in due:
            level = s.sigma
            if cfg.threshold_on == "kappa":                        # Eq. 3.28: σ relative to the mean σ
                level = s.sigma / mean_sigma if mean_sigma > 0 else 1.0
            if level < cfg.sigma_lower:
                s.state, s.reason = "cancelled", f"{cfg.threshold_on} {level:.3g} below {cfg.sigma_lower}"
            elif level > cfg.sigma_upper and s.depth < cfg.max_depth:
                self._subdivide(s)

    def _subdivide(self, s: Seed) -> None:
        axis = int(np.argmax(s.hi - s.lo))
        w = (s.hi[axis] - s.lo[axis]) / 3.0
        inside = min(2, max(0, int((np.clip(s.x[axis], s.lo[axis], s.hi[axis]) - s.lo[axis]) // w)))
        thirds = []
        for k in range(3):
            lo, hi = s.lo.copy(), s.hi.copy()
            lo[axis], hi[axis] = s.lo[axis] + k * w, s.lo[axis] + (k + 1) * w
            thirds.append((lo, hi))
        s.lo, s.hi = thirds[inside]
        s.depth += 1
        for k in range(3):
            if k != inside:
                self._add_seed(thirds[k][0], thirds[k][1], s.depth)

    def _retire(self) -> None:
        """Drop finished seeds (they never act again) so checkpoints stay small; count them by outcome."""
        for s in self.seeds:
            if s.state in ("done", "cancelled"):
                key = s.state if s.state == "done" else "cancelled"
                self.retired[key] = self.retired.get(key, 0) + 1
        self.seeds = [s for s in self.seeds if s.state in ("new", "active")]

    def _finish(self, budget: bool) -> Progress:
        self.phase = "finished"
        self.budget_exhausted = budget
        self.pending, self.owners, self.scores = None, [], []
        for s in self._active():
            s.state, s.reason = "cancelled", "budget exhausted"
        self._retire()
        return self.progress()

    # -- reporting -----------------------------------------------------------------------------------------------
    def progress(self) -> Progress:
        cfg = self.config
        if self.finished:
            fraction = 1.0
            remaining = 0
        else:
            # An upper bound: every local search running to its iteration limit.
            fresh = 1 + self._fresh_budget()
            if self.phase == "init":
                remaining = self.config.keep_seeds * (fresh - 1)
            else:
                remaining = sum(fresh if s.search is None else s.search.remaining_evaluations()
                                for s in self._active())
            if self.pending is not None:
                remaining += len(self.pending) - len(self.scores)
            fraction = self.evaluations / max(1, self.evaluations + remaining)
            if cfg.max_evaluations is not None:
                remaining = min(remaining, cfg.max_evaluations - self.evaluations)
                fraction = max(fraction, self.evaluations / cfg.max_evaluations)
            if cfg.max_seconds is not None:
                fraction = max(fraction, min(1.0, self.elapsed / cfg.max_seconds))
        # Subdivisions add work, so the estimate can fall; report it monotone.
        self._fraction = max(self._fraction, fraction)
        eta = None
        if self.evaluations:
            eta = self.elapsed / self.evaluations * remaining
            if cfg.max_seconds is not None:
                eta = min(eta, max(0.0, cfg.max_seconds - self.elapsed))
        return Progress(self._fraction, self.evaluations, self.top.best, eta, self.budget_exhausted,
                        len(self._active()), self.phase)

    def _fresh_budget(self) -> int:
        """Most evaluations one local search can take."""
        p, d = self.config.local, self.space.dim
        ga = 2 * d + p.ga_max_iterations * (2 * d + 1)
        return {"gradient": ga, "annealing": p.sa_max_iterations,
                "combined": max(ga + p.switch_after, p.sa_max_iterations)}[self.config.algorithm]

    def results(self) -> list[dict[str, Any]]:
        """The top list, best first: rank, score, unit-cube point, parameters and the basis JSON."""
        return [{"rank": k + 1, "score": e.score, "unit": e.unit, "params": dict(zip(
                    [a.name for a in self.space.axes], e.params)), "basis": self.space.basis_json(np.array(e.unit)),
                 "evaluation": e.evaluation} for k, e in enumerate(self.top.entries)]

    # -- checkpoints ---------------------------------------------------------------------------------------------
    def checkpoint(self) -> dict[str, Any]:
        """The whole state as JSON-ready data (no objective); :meth:`restore` continues it exactly."""
        return {
            "version": CHECKPOINT_VERSION,
            "space": {"kind": self.space.kind, "axes": [asdict(a) for a in self.space.axes]},
            "config": self.config.to_json(),
            "rng": self.rng.bit_generator.state,
            "phase": self.phase, "round": self.round, "evaluations": self.evaluations, "elapsed": self.elapsed,
            "budget_exhausted": self.budget_exhausted, "fraction": self._fraction, "next_id": self.next_id,
            "retired": dict(self.retired),
            "seeds": [s.to_json() for s in self.seeds],
            "pending": None if self.pending is None else {"points": self.pending.tolist(), "owners": self.owners,
                                                          "scores": self.scores},
            "top": self.top.to_json(),
        }

    @classmethod
    def restore(cls, data: dict[str, Any], objective: Objective, space: ParameterSpace | None = None) -> SearchRun:
        """A run continuing from :meth:`checkpoint` data (``space`` defaults to the named basis's).

        Raises:
            ValueError: unknown checkpoint version, or a space whose axes differ from the checkpoint's.
        """
        if data.get("version") != CHECKPOINT_VERSION:
            raise ValueError(f"unsupported search checkpoint version {data.get('version')!r}")
        sp = space or space_of(data["space"]["kind"])
        if [asdict(a) for a in sp.axes] != data["space"]["axes"]:
            raise ValueError(f"the checkpoint's {data['space']['kind']!r} axes differ from this space's")
        run = cls.__new__(cls)
        run.space, run.objective = sp, objective
        run.config = SearchConfig.from_json(data["config"])
        run.rng = np.random.default_rng()
        run.rng.bit_generator.state = data["rng"]
        run.top = TopList.from_json(data["top"])
        run.seeds = [Seed.from_json(s) for s in data["seeds"]]
        run.next_id, run.phase, run.round = data["next_id"], data["phase"], data["round"]
        run.retired = dict(data["retired"])
        run.evaluations, run.elapsed = data["evaluations"], data["elapsed"]
        run.budget_exhausted, run._fraction = data["budget_exhausted"], data["fraction"]
        pending = data["pending"]
        run.pending = None if pending is None else np.asarray(pending["points"], dtype=np.float64)
        run.owners = [] if pending is None else list(pending["owners"])
        run.scores = [] if pending is None else list(pending["scores"])
        run._h = sp.gradient_step(run.config.gradient_entries)
        return run


def unit_space(dim: int, cells: int | tuple[int, ...] = 6, kind: str = "unit") -> ParameterSpace:
    """A space whose parameters are the unit-cube coordinates themselves (for synthetic objectives)."""
    per_axis = (cells,) * dim if isinstance(cells, int) else tuple(cells)
    axes = tuple(Axis(f"x{k}", 0.0, 1.0, c) for k, c in enumerate(per_axis))
    return ParameterSpace(kind, axes, lambda p: {"kind": kind, "x": [float(v) for v in p]},
                          lambda j: list(j["x"]))
