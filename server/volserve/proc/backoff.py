"""How long a supervisor waits before trying to start a child again after failed starts."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Backoff:
    """Exponential backoff: no wait before the first try, then ``first_s``, ``first_s·factor``, ... up to ``max_s``.

    Why only after *failed starts*: a child that was ready and then died (kill -9, the OOM
    killer, a driver crash on one frame) is replaced at once; a child that cannot even
    start (no GL, a broken install) would otherwise be re-spawned in a tight loop, each
    try costing an interpreter start and the imports.
    """

    first_s: float = 0.5
    factor: float = 2.0
    max_s: float = 30.0

    def delay(self, failures: int) -> float:
        """Seconds to wait before the next start after ``failures`` failed starts in a row."""
        if failures <= 0:
            return 0.0
        return min(self.max_s, self.first_s * self.factor ** (failures - 1))
