"""The server's method table: every protocol method, registered once, next to its handler.

Handlers are grouped by the noun of their method (``volume.*`` in :mod:`.volumes`,
``scene.*`` in :mod:`.scenes`, ...). Each module registers its handlers with::

    @method("scene.update", params="scene.json#/$defs/update_params",
            result="scene.json#/$defs/update_result")
    async def scene_update(session: Session, params: dict) -> dict: ...

``concurrent=True`` marks slow methods (disk, the render worker) that run as tasks while the
connection goes on reading; ``checks`` names stateless limit checks of the core
(:data:`volserve.net.protocol.CHECKS`). ``proto/README.md``'s method table and
``proto/asyncapi.yaml`` list the same methods (``tests/test_protocol.py`` checks it).
"""

from __future__ import annotations

from ..protocol import MethodTable

#: The one method table of the server.
METHODS = MethodTable()
method = METHODS.method

# Importing the modules registers their handlers (each exactly once: a second import is a no-op).
from . import server, volumes, scenes, frames, tf, jobs  # noqa: E402,F401,I001 - table order = proto/README.md order

__all__ = ["METHODS", "method"]
