"""``server.*``: the first call, with everything a client may adapt to."""

from __future__ import annotations

import logging

from ... import PROTOCOL_VERSION, __version__
from ..protocol import NOTIFICATIONS
from ..session import Services, Session
from . import method

log = logging.getLogger("volserve.net.session")

FORMATS = ("jpeg", "png", "exr", "raw")


def capabilities(services: Services) -> dict:
    """``server.hello``'s capabilities: the clients' only source of enumerations, limits and defaults."""
    from ...render.options import COMPOSITING, RENDERERS
    from ...tf import PRESETS
    from ...volume.synthetic import SYNTHETIC
    return {
        "renderers": list(RENDERERS),
        "compositing": list(COMPOSITING),
        "formats": list(FORMATS),
        "presets": list(PRESETS),
        "synthetic": list(SYNTHETIC),
        "limits": services.limits.to_json(),
        "gl": dict(getattr(services.backend, "info", {}) or {}),
        "notifications": list(NOTIFICATIONS),
        "batches": False,
    }


@method("server.hello", params="server.json#/$defs/hello_params", result="server.json#/$defs/hello_result")
async def hello(session: Session, params: dict) -> dict:
    if params.get("client"):
        log.info("session %s (%s): client %s", session.id, session.peer, params["client"])
    return {"protocol": PROTOCOL_VERSION, "server": f"volserve {__version__}",
            "capabilities": capabilities(session.services)}
