"""Local searches of one seed (thesis Section 3.4): gradient ascent, simulated annealing, and the combination.

Each is a small state machine over the unit cube that the search run drives in
rounds so that every seed's evaluations of a round go to the objective as one
batch: :meth:`propose` returns the points this iteration needs, :meth:`observe`
takes their scores. Both may draw from the run's random generator, always in
the same order for the same inputs, which makes runs reproducible. State is
plain data with ``to_json``/``from_json`` (checkpoints are JSON, never pickle).

Choices the thesis leaves open (each is a :class:`LocalParams` field):

* **Gradient ascent** (Eq. 3.24, γ = 0.5, ε = 0.01, ≤ 50 iterations). The
  gradient is central differences with the LUT-aware half-step of
  :meth:`.space.ParameterSpace.gradient_step`. An iteration evaluates the
  new point and its 2d probes in one batch (2d + 1 evaluations). The thesis
  wants γ "small enough that f(x_{n+1}) > f(x_n)"; with a constant γ = 0.5 a
  metric in bits over the unit cube has gradients of 1–100, so the move is
  capped at ``max_step`` and a move that lowers f is rejected and the step
  halved (stop once it has been halved six times). It stops when an accepted move changes f
  by less than ε, when the gradient is zero (a flat region: central
  differences see no gray level change), or after 50 iterations.
* **Simulated annealing** (Eqs. 3.25–3.26, ≤ 100 iterations, abort threshold 7).
  A neighbour is drawn uniformly from a box of half-width ``radius`` × the
  seed's cell width per axis ("direct neighbours": the box shrinks as cells
  are subdivided). One uniform number is drawn per iteration whether or not
  it is needed, so the random stream does not depend on the scores' branch.
* **Combined** (Eq. 3.27): annealing for ``switch_after`` iterations, then the σ
  of all values recorded so far decides: above ``switch_sigma`` (high
  frequencies) annealing continues, otherwise gradient ascent continues from
  the current point. Table 3.1 gives no number for that threshold.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

ALGORITHMS = ("gradient", "annealing", "combined")


@dataclass(frozen=True)
class LocalParams:
    """Parameters of the local searches; defaults from thesis Table 3.1 where it has them."""

    gamma: float = 0.5
    epsilon: float = 0.01
    ga_max_iterations: int = 50
    max_step: float = 0.1
    min_gamma_fraction: float = 1.0 / 64.0
    sa_max_iterations: int = 100
    abort_threshold: float = 7.0
    radius: float = 0.25
    switch_after: int = 5
    switch_sigma: float = 0.3


def _vec(v: Any) -> np.ndarray:
    return np.asarray(v, dtype=np.float64)


def probes(x: np.ndarray, h: np.ndarray) -> np.ndarray:
    """The 2d central-difference points x ± h_k e_k, clipped into the unit cube, as (2d, d): +, − per axis."""
    d = len(x)
    pts = np.repeat(x[None], 2 * d, axis=0)
    for k in range(d):
        pts[2 * k, k] = min(1.0, x[k] + h[k])
        pts[2 * k + 1, k] = max(0.0, x[k] - h[k])
    return pts


def central_gradient(pts: np.ndarray, values: np.ndarray) -> np.ndarray:
    """∇f from the probes of :func:`probes` and their values (one-sided where the cube clipped them)."""
    d = pts.shape[1]
    g = np.zeros(d)
    for k in range(d):
        span = pts[2 * k, k] - pts[2 * k + 1, k]
        if span > 0:
            g[k] = (values[2 * k] - values[2 * k + 1]) / span
    return g


@dataclass
class GradientAscent:
    """Eq. 3.24 with central differences; see the module docstring for the step control."""

    x: np.ndarray
    fx: float
    h: np.ndarray
    p: LocalParams = field(default_factory=LocalParams)
    #: Halved on every rejected move; multiplies the (capped) step γ∇f.
    shrink: float = 1.0
    grad: np.ndarray | None = None
    iteration: int = 0
    done: bool = False
    reason: str = ""
    pending: np.ndarray | None = None
    name: str = "gradient"

    def _move(self) -> np.ndarray:
        step = self.p.gamma * self.grad
        norm = float(np.linalg.norm(step))
        if norm > self.p.max_step:
            step *= self.p.max_step / norm
        return np.clip(self.x + self.shrink * step, 0.0, 1.0)

    def propose(self, rng: np.random.Generator) -> np.ndarray:
        if self.grad is None:            # the gradient at the start point first
            self.pending = probes(self.x, self.h)
        else:
            x_new = self._move()
            self.pending = np.vstack([x_new[None], probes(x_new, self.h)])
        return self.pending

    def observe(self, values: np.ndarray, rng: np.random.Generator) -> None:
        pts, self.pending = self.pending, None
        if self.grad is None:
            self._set_gradient(pts, values)
            return
        x_new, f_new = pts[0], float(values[0])
        self.iteration += 1
        if f_new >= self.fx:
            change = f_new - self.fx
            self.x, self.fx = x_new, f_new
            self._set_gradient(pts[1:], values[1:])
            if not self.done and change < self.p.epsilon:
                self.done, self.reason = True, "converged"
        else:
            self.shrink *= 0.5
            if self.shrink < self.p.min_gamma_fraction:
                self.done, self.reason = True, "step exhausted"
        if not self.done and self.iteration >= self.p.ga_max_iterations:
            self.done, self.reason = True, "max iterations"

    def _set_gradient(self, pts: np.ndarray, values: np.ndarray) -> None:
        self.grad = central_gradient(pts, values)
        if not np.any(self.grad):
            self.done, self.reason = True, "flat"

    def remaining_evaluations(self) -> int:
        return 0 if self.done else (self.p.ga_max_iterations - self.iteration) * (2 * len(self.x) + 1)

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "x": self.x.tolist(), "fx": self.fx, "h": self.h.tolist(), "p": asdict(self.p),
                "shrink": self.shrink, "grad": None if self.grad is None else self.grad.tolist(),
                "iteration": self.iteration, "done": self.done, "reason": self.reason,
                "pending": None if self.pending is None else self.pending.tolist()}

    @classmethod
    def from_json(cls, o: dict[str, Any]) -> GradientAscent:
        return cls(x=_vec(o["x"]), fx=o["fx"], h=_vec(o["h"]), p=LocalParams(**o["p"]), shrink=o["shrink"],
                   grad=None if o["grad"] is None else _vec(o["grad"]), iteration=o["iteration"], done=o["done"],
                   reason=o["reason"], pending=None if o["pending"] is None else _vec(o["pending"]))


@dataclass
class SimulatedAnnealing:
    """Eqs. 3.25–3.26 adapted to maximisation; ``radius`` is the neighbourhood half-width per axis."""

    x: np.ndarray
    fx: float
    radius: np.ndarray
    p: LocalParams = field(default_factory=LocalParams)
    iteration: int = 0
    done: bool = False
    reason: str = ""
    recorded: list[float] = field(default_factory=list)
    pending: np.ndarray | None = None
    name: str = "annealing"

    def __post_init__(self) -> None:
        if not self.recorded:
            self.recorded = [float(self.fx)]
        if self.fx >= self.p.abort_threshold:
            self.done, self.reason = True, "abort threshold"

    def propose(self, rng: np.random.Generator) -> np.ndarray:
        step = rng.uniform(-1.0, 1.0, len(self.x)) * self.radius
        self.pending = np.clip(self.x + step, 0.0, 1.0)[None]
        return self.pending

    def observe(self, values: np.ndarray, rng: np.random.Generator) -> None:
        x_new, f_new = self.pending[0], float(values[0])
        self.pending = None
        self.recorded.append(f_new)
        t = 1.0 - self.iteration / self.p.sa_max_iterations        # Eq. 3.26
        u = rng.random()
        if f_new > self.fx:
            accept = True
        else:
            accept = t > 0 and u < math.exp((f_new - self.fx) / t)  # Eq. 3.25
        if accept:
            self.x, self.fx = x_new, f_new
        self.iteration += 1
        if self.fx >= self.p.abort_threshold:
            self.done, self.reason = True, "abort threshold"
        elif self.iteration >= self.p.sa_max_iterations:
            self.done, self.reason = True, "max iterations"

    def remaining_evaluations(self) -> int:
        return 0 if self.done else self.p.sa_max_iterations - self.iteration

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "x": self.x.tolist(), "fx": self.fx, "radius": self.radius.tolist(),
                "p": asdict(self.p), "iteration": self.iteration, "done": self.done, "reason": self.reason,
                "recorded": list(self.recorded), "pending": None if self.pending is None else self.pending.tolist()}

    @classmethod
    def from_json(cls, o: dict[str, Any]) -> SimulatedAnnealing:
        return cls(x=_vec(o["x"]), fx=o["fx"], radius=_vec(o["radius"]), p=LocalParams(**o["p"]),
                   iteration=o["iteration"], done=o["done"], reason=o["reason"], recorded=list(o["recorded"]),
                   pending=None if o["pending"] is None else _vec(o["pending"]))


def recorded_sigma(values: list[float]) -> float:
    """Eq. 3.27: the standard deviation of recorded values (0 for fewer than two)."""
    if len(values) < 2:
        return 0.0
    v = np.asarray(values, dtype=np.float64)
    return float(np.sqrt(np.mean((v.mean() - v) ** 2)))


@dataclass
class Combined:
    """Annealing, then Eq. 3.27 decides between more annealing and gradient ascent."""

    inner: SimulatedAnnealing | GradientAscent
    h: np.ndarray
    decided: bool = False
    name: str = "combined"

    @property
    def x(self) -> np.ndarray:
        return self.inner.x

    @property
    def fx(self) -> float:
        return self.inner.fx

    @property
    def done(self) -> bool:
        return self.inner.done

    @property
    def reason(self) -> str:
        return self.inner.reason

    @property
    def iteration(self) -> int:
        return self.inner.iteration

    def propose(self, rng: np.random.Generator) -> np.ndarray:
        return self.inner.propose(rng)

    def observe(self, values: np.ndarray, rng: np.random.Generator) -> None:
        self.inner.observe(values, rng)
        sa = self.inner
        if not self.decided and isinstance(sa, SimulatedAnnealing) and sa.iteration >= sa.p.switch_after:
            self.decided = True
            if not sa.done and recorded_sigma(sa.recorded) <= sa.p.switch_sigma:
                self.inner = GradientAscent(x=sa.x.copy(), fx=sa.fx, h=self.h, p=sa.p)

    def remaining_evaluations(self) -> int:
        return self.inner.remaining_evaluations()

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "inner": self.inner.to_json(), "h": self.h.tolist(), "decided": self.decided}

    @classmethod
    def from_json(cls, o: dict[str, Any]) -> Combined:
        return cls(inner=local_from_json(o["inner"]), h=_vec(o["h"]), decided=o["decided"])  # type: ignore[arg-type]


LocalSearch = GradientAscent | SimulatedAnnealing | Combined


def make_local(algorithm: str, x: np.ndarray, fx: float, h: np.ndarray, radius: np.ndarray,
               p: LocalParams) -> LocalSearch:
    """A fresh local search of ``algorithm`` ∈ :data:`ALGORITHMS` starting at an evaluated point."""
    if algorithm == "gradient":
        return GradientAscent(x=x.copy(), fx=fx, h=h, p=p)
    if algorithm == "annealing":
        return SimulatedAnnealing(x=x.copy(), fx=fx, radius=radius, p=p)
    if algorithm == "combined":
        return Combined(inner=SimulatedAnnealing(x=x.copy(), fx=fx, radius=radius, p=p), h=h)
    raise ValueError(f"unknown algorithm {algorithm!r}; expected one of {ALGORITHMS}")


def local_from_json(o: dict[str, Any]) -> LocalSearch:
    kinds = {"gradient": GradientAscent, "annealing": SimulatedAnnealing, "combined": Combined}
    return kinds[o["name"]].from_json(o)
