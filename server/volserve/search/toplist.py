"""The list of best results with the parameter-space similarity filter (thesis Section 3.6, Eq. 3.29, Algorithm 3).

A result enters when it beats the worst entry (or the list is not full). If it
lies within ε of entries already listed (Euclidean distance of the basis
parameters, Eq. 3.29), it replaces them only when it is better than all of
them, so many evaluations around one maximum keep one entry and leave room
for distinct results. Order: score descending, then evaluation order.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Thesis Table 3.1.
TOP_SIZE = 20
SIMILARITY_EPSILON = 0.05


@dataclass
class Entry:
    unit: list[float]
    params: list[float]
    score: float
    evaluation: int

    def to_json(self) -> dict[str, Any]:
        return {"unit": self.unit, "params": self.params, "score": self.score, "evaluation": self.evaluation}


@dataclass
class TopList:
    size: int = TOP_SIZE
    epsilon: float = SIMILARITY_EPSILON
    entries: list[Entry] = field(default_factory=list)

    def offer(self, unit: np.ndarray, params: np.ndarray, score: float, evaluation: int) -> bool:
        """Consider one evaluated point; returns whether the list changed."""
        if len(self.entries) >= self.size and score <= self.entries[-1].score:
            return False
        p = np.asarray(params, dtype=np.float64)
        similar = [e for e in self.entries if float(np.linalg.norm(p - np.asarray(e.params))) < self.epsilon]
        if similar and score <= max(e.score for e in similar):
            return False
        self.entries = [e for e in self.entries if e not in similar]
        self.entries.append(Entry([float(v) for v in unit], [float(v) for v in p], float(score), int(evaluation)))
        self.entries.sort(key=lambda e: (-e.score, e.evaluation))
        del self.entries[self.size:]
        return True

    @property
    def best(self) -> float | None:
        return self.entries[0].score if self.entries else None

    def to_json(self) -> dict[str, Any]:
        return {"size": self.size, "epsilon": self.epsilon, "entries": [e.to_json() for e in self.entries]}

    @classmethod
    def from_json(cls, o: dict[str, Any]) -> TopList:
        return cls(size=o["size"], epsilon=o["epsilon"], entries=[Entry(**e) for e in o["entries"]])
