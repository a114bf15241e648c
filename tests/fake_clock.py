"""A clock for the scheduler that moves only when a test says so, and a render the test finishes.

``FakeClock`` implements :class:`volserve.net.scheduler.Clock`: ``advance(dt)`` runs the
timers that fall due, in order. ``ManualRender`` is a render function whose calls wait
until the test finishes them, so "the worker is slower than still_delay" is a statement
about order, not about a loaded CI machine's speed.
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
from collections import deque
from typing import Callable


class FakeTimer:
    def __init__(self, when: float, callback: Callable[[], None]) -> None:
        self.when = when
        self.callback = callback
        self.cancelled = False

    def cancel(self) -> None:
        self.cancelled = True


class FakeClock:
    def __init__(self, start: float = 1000.0) -> None:
        self.t = start
        self._timers: list[tuple[float, int, FakeTimer]] = []
        self._order = itertools.count()

    def now(self) -> float:
        return self.t

    def call_later(self, delay: float, callback: Callable[[], None]) -> FakeTimer:
        timer = FakeTimer(self.t + delay, callback)
        heapq.heappush(self._timers, (timer.when, next(self._order), timer))
        return timer

    @property
    def pending(self) -> int:
        return sum(1 for _, _, t in self._timers if not t.cancelled)

    def advance(self, dt: float) -> None:
        """Move time forward by ``dt``, firing every timer due on the way (at its own time)."""
        end = self.t + dt
        while self._timers and self._timers[0][0] <= end:
            when, _, timer = heapq.heappop(self._timers)
            if timer.cancelled:
                continue
            self.t = when
            timer.callback()
        self.t = end


class ManualRender:
    """``await render(request)`` parks until :meth:`finish` (or :meth:`fail`) releases it."""

    def __init__(self) -> None:
        self.waiting: deque[tuple[dict, asyncio.Future]] = deque()
        self.requests: list[dict] = []

    async def __call__(self, request: dict) -> tuple[dict, bytes]:
        fut = asyncio.get_running_loop().create_future()
        self.waiting.append((request, fut))
        self.requests.append(request)
        return await fut

    def finish(self, header: dict | None = None, payload: bytes = b"") -> dict:
        request, fut = self.waiting.popleft()
        fut.set_result((header or {"width": 1, "height": 1}, payload))
        return request

    def fail(self, exc: BaseException) -> dict:
        request, fut = self.waiting.popleft()
        fut.set_exception(exc)
        return request


async def settle(rounds: int = 20) -> None:
    """Let every ready callback and task run (no time passes: the clock is fake)."""
    for _ in range(rounds):
        await asyncio.sleep(0)
