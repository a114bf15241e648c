"""The render worker: the engine in a supervised child process that owns the GL context.

DESIGN.md: the asyncio gateway never touches GL and never blocks; GL contexts are owned
by one thread of one process. :class:`RenderWorker` is the gateway's handle on that
process, built on the generic :class:`~volserve.proc.Supervisor` (spawn, restart on any
exit within moments, backoff after failed starts, timeouts, cancel).

If the child dies (a driver crash, kill -9, the OOM killer) a new one starts at once and
an in-flight render is retried once. The engine's caches die with the child, which is
fine: every request carries the full scene state (the gateway re-sends it) and the
volume's spec, so a fresh engine renders the same image.

Engine ops (render/engine.py; tests/fake_engine.py for tests): ``render(request) ->
(header, payload)``, ``describe({key, spec}) -> {info, extent, nbytes, default_tf}``,
``drop_scene(id)``, ``drop_volume(key)``, ``stats()``, ``info()``. The engine runs
``describe`` in its own lane, so a slow or stuck file read does not hold up frames.
"""

from __future__ import annotations

import logging
from typing import Any

from ..proc import (Backoff, Cancelled, ChildSpec, EngineFailure, EngineValueError, RequestTimeout, Supervisor,
                    WorkerCrashed, WorkerError, WorkerUnavailable, load_factory)

log = logging.getLogger("volserve.render.worker")

#: The product engine; tests inject a fake with ``engine_factory="module:Class"``.
DEFAULT_ENGINE = "volserve.render.engine:Engine"

__all__ = ["DEFAULT_ENGINE", "Cancelled", "EngineFailure", "EngineValueError", "RenderWorker", "RequestTimeout",
           "WorkerCrashed", "WorkerError", "WorkerUnavailable", "load_factory"]


class RenderWorker:
    """Asyncio handle of the render child process.

    Args:
        engine_factory: ``"module:Class"`` of the engine built in the child.
        engine_kwargs: keyword arguments for the factory (picklable).
        env: environment variables set in the child before the engine is built
            (``VOLSERVE_EGL_DEVICE``, ``LP_NUM_THREADS``...).
        start_timeout: seconds the child may take to build its engine (EGL start-up and
            imports take a few seconds on a cold machine).
        request_timeout: seconds one render may run before the child is considered hung,
            killed and restarted; a 4096² still on llvmpipe takes tens of seconds.
        backoff: waits between failed starts (no GL, a broken install).

    The engine serves frames one at a time (one GL thread); fairness between sessions is
    the gateway's scheduler's job.
    """

    def __init__(self, engine_factory: str = DEFAULT_ENGINE, engine_kwargs: dict | None = None, *,
                 env: dict[str, str] | None = None, start_timeout: float = 120.0,
                 request_timeout: float = 600.0, backoff: Backoff = Backoff()) -> None:
        self.engine_factory = engine_factory
        self.supervisor = Supervisor(ChildSpec(engine_factory, dict(engine_kwargs or {}), dict(env or {}),
                                               name="render"),
                                     start_timeout=start_timeout, request_timeout=request_timeout, backoff=backoff)

    # -- state -------------------------------------------------------------------
    @property
    def info(self) -> dict[str, Any]:
        """GL strings of the running engine ({} until started)."""
        return self.supervisor.info

    @property
    def pid(self) -> int | None:
        """Process id of the current child (None when none runs)."""
        return self.supervisor.pid

    @property
    def alive(self) -> bool:
        """A child is ready to render."""
        return self.supervisor.alive

    @property
    def restarts(self) -> int:
        """How many times a child died and was replaced."""
        return self.supervisor.restarts

    @property
    def last_error(self) -> str | None:
        """Why the last start failed, while the worker is unavailable."""
        return self.supervisor.last_error

    def health(self) -> dict[str, Any]:
        return self.supervisor.health()

    # -- lifecycle ---------------------------------------------------------------
    async def start(self) -> None:
        """Start the child (if not running) and wait until its engine is ready.

        Raises:
            WorkerUnavailable: the engine could not be built; the message says why.
        """
        await self.supervisor.start()

    async def close(self) -> None:
        """Stop the child (politely, then by force)."""
        await self.supervisor.close()

    # -- requests ----------------------------------------------------------------
    async def render(self, request: dict) -> tuple[dict, bytes]:
        """Render one frame: (engine header, payload bytes).

        Raises:
            EngineValueError: the engine refused the scene content (message, path).
            EngineFailure: the engine raised something else (a bug; traceback logged).
            WorkerCrashed: the child died on this request and on its one retry
                (RequestTimeout: it ran past ``request_timeout``).
            WorkerUnavailable: no child could be started.
        """
        return await self.supervisor.call("render", request, retries=1)

    async def describe(self, volume: dict, timeout: float | None = None) -> dict:
        """Load a volume in the worker (it stays loaded for the renders that follow) and describe it.

        Args:
            volume: ``{"key": ..., "spec": ...}``, as in render requests.
            timeout: seconds the load may take before the worker is killed and restarted
                (the gateway passes ``limits.load_timeout_s``); None: ``request_timeout``.

        Returns:
            ``{"info": volume.info JSON, "extent": [x, y, z], "nbytes": int, "default_tf": TF JSON}``.

        Raises:
            EngineValueError: the volume cannot be read (kind ``VolumeError``, message names the file).
            RequestTimeout: the load ran past ``timeout``.
            WorkerCrashed, WorkerUnavailable, EngineFailure: as for :meth:`render`.
        """
        kw = {} if timeout is None else {"timeout": timeout}
        # Not retried: a load that crashed the worker (out of memory, a bad file) would do it again.
        return await self.supervisor.call("describe", volume, **kw)

    async def probe(self, request: dict) -> dict:
        """``{volume: {key, spec}, points, interpolation}`` -> ``{values, voxels, patient}`` (volume/probe.py),
        in the io lane beside ``describe``; not retried (a read that crashed the worker would again)."""
        return await self.supervisor.call("probe", request)

    async def drop_scene(self, scene_id: str) -> None:
        """Let the engine free what it cached for a scene (best effort: a dead child has nothing cached)."""
        await self._best_effort("drop_scene", scene_id)

    async def drop_volume(self, key: str) -> None:
        await self._best_effort("drop_volume", key)

    async def drop_job(self, job_id: str) -> None:
        """Let the engine free a progressive still the scheduler abandoned (render/stills.py)."""
        await self._best_effort("drop_job", job_id)

    async def stats(self) -> dict:
        return await self.supervisor.call("stats")

    async def _best_effort(self, op: str, arg: Any) -> None:
        if not self.alive:
            return  # a restarted engine starts empty: nothing to drop
        try:
            await self.supervisor.call(op, arg)
        except WorkerError as e:
            log.info("%s %r skipped: %s", op, arg, e)
