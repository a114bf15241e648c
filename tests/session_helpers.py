"""A Session without a socket: in-process fake engine, a scheduler, and the messages it emitted.

Handler tests call methods through :meth:`Session.request` (the same validation and
dispatch as a message, results checked against their schemas) and read what the session
sent (binary frames, notifications) from :class:`Opened.out`.
"""

from __future__ import annotations

import asyncio
import json
import sys
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, AsyncIterator

ROOT = Path(__file__).resolve().parents[1]
for sub in ("server", "client", "tests"):
    if str(ROOT / sub) not in sys.path:
        sys.path.insert(0, str(ROOT / sub))

from fake_engine import InlineBackend  # noqa: E402

from volserve.net.bus import Bus  # noqa: E402
from volserve.net.framing import unpack_binary  # noqa: E402
from volserve.net.limits import Limits  # noqa: E402
from volserve.net.scheduler import Clock, FrameScheduler  # noqa: E402
from volserve.net.session import Services, Session  # noqa: E402


@dataclass
class Opened:
    session: Session
    services: Services
    backend: InlineBackend
    out: list = field(default_factory=list)

    async def call(self, method: str, params: dict | None = None) -> Any:
        return await self.session.request(method, params)

    def frames(self) -> list[tuple[dict, bytes]]:
        return [unpack_binary(m) for m in self.out if isinstance(m, bytes)]

    def notifications(self, method: str | None = None) -> list[dict]:
        texts = [json.loads(m) for m in self.out if isinstance(m, str)]
        return [t for t in texts if "id" not in t and (method is None or t["method"] == method)]

    async def sphere(self, size: int = 16, **scene: Any) -> tuple[str, str]:
        """Open a synthetic sphere and create a scene on it: (volume id, scene id)."""
        vol = await self.call("volume.open", {"synthetic": {"kind": "sphere", "size": size}})
        sc = await self.call("scene.create", {"volume": vol["id"], **scene})
        return vol["id"], sc["id"]


@asynccontextmanager
async def open_session(data_dir: Path, state_dir: Path, *, limits: Limits | None = None,
                       clock: Clock | None = None, bus: Bus | None = None,
                       services: Services | None = None) -> AsyncIterator[Opened]:
    """A Session on fresh Services (or on ``services``, to put several sessions on one server)."""
    own = services is None
    if services is None:
        backend = InlineBackend()
        scheduler = FrameScheduler(backend.render, clock=clock)
        scheduler.start()
        services = Services(limits=limits or Limits(), data_dir=data_dir, state_dir=state_dir, backend=backend,
                            scheduler=scheduler, check_results=True, bus=bus or Bus())
    out: list = []
    session = Session(services, out.append)
    try:
        yield Opened(session, services, services.backend, out)  # type: ignore[arg-type]
    finally:
        await session.close()
        if own:
            await services.scheduler.stop()


async def settle(rounds: int = 30) -> None:
    for _ in range(rounds):
        await asyncio.sleep(0)
