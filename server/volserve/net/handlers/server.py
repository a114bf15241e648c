"""``server.*``: the first call, with everything a client may adapt to."""

from __future__ import annotations

import logging

from ... import PROTOCOL_VERSION, __version__
from ...render.camera import orientation_capabilities
from ...render.options import COMPOSITING, RenderOptions
from ...light.options import MODEL_INFO, MODELS as ILLUMINATION_MODELS, OUTPUTS
from ...render.renderers import RENDERERS
from ...render.window import window_presets_json
from ...render.renderers.slice import capabilities as slice_capabilities
from ...render.scene import LIGHT_SPACES, LIGHT_TYPES, default_lights, default_tf_json
from ...tf import BASIS_KINDS, COLORMAPS, PRESETS, TransferFunction
from ...tf.basis import BASIS_PARAMS
from ...volume.synthetic import SYNTHETIC
from ..protocol import NOTIFICATIONS
from ..session import Services, Session
from ..uploads import upload_capabilities
from . import METHODS, method

log = logging.getLogger("volserve.net.session")

FORMATS = ("jpeg", "png", "exr", "raw")


def capabilities(services: Services) -> dict:
    """``server.hello``'s capabilities: the clients' only source of enumerations, limits and defaults.

    Every list comes from the table that the server itself checks against (renderer table,
    scene model, TF model, synthetic generators), so what is offered is what is accepted.
    """
    return {
        "renderers": [entry.to_json() for entry in RENDERERS.values()],
        "compositing": list(COMPOSITING),
        "colormaps": list(COLORMAPS),
        "basis": {kind: {"description": _first_line(cls.__doc__), "params": [p.to_json() for p in BASIS_PARAMS[kind]]}
                  for kind, cls in BASIS_KINDS.items()},
        "presets": list(PRESETS),
        "synthetic": list(SYNTHETIC),
        "light_types": list(LIGHT_TYPES),
        "light_spaces": list(LIGHT_SPACES),
        "illumination_models": list(ILLUMINATION_MODELS),
        "illumination": {m: {"description": d, "uses": list(u)} for m, (d, u) in MODEL_INFO.items()},
        "outputs": list(OUTPUTS),
        "formats": list(FORMATS),
        "upload": upload_capabilities(),
        "orientation": orientation_capabilities(),
        "windows": window_presets_json(),
        "slices": slice_capabilities(),
        "limits": services.limits.to_json(),
        "gl": dict(getattr(services.backend, "info", {}) or {}),
        "notifications": list(NOTIFICATIONS),
        # The method table itself: clients validate against the schemas it names and need no
        # copy of it (the thin client has none).
        "methods": {name: {"params": spec.params, "result": spec.result, "concurrent": spec.concurrent}
                    for name, spec in METHODS.items()},
        "batches": False,
        "defaults": defaults(),
        "jobs": jobs_capabilities(services),
    }


def jobs_capabilities(services: Services) -> dict:
    """What ``jobs.submit`` accepts (the search's own tables) and fills in, and how many jobs run at once."""
    from ...jobs import spec
    from ...search.algorithms import ALGORITHMS
    from ...search.space import SPACES
    svc = getattr(services, "jobs", None)
    workers = 0 if svc is None or getattr(svc, "executor", None) is None else svc.config.workers
    return {"kinds": list(spec.KINDS), "basis": list(SPACES), "algorithms": list(ALGORITHMS),
            "defaults": {k: v for k, v in spec.SearchJob(synthetic={"kind": "sphere"}).to_json().items()
                         if k not in ("kind", "synthetic", "budget")},
            "views": [spec.MIN_VIEWS, spec.MAX_VIEWS], "resolution": [spec.MIN_RESOLUTION, spec.MAX_RESOLUTION],
            "workers": workers}


def defaults() -> dict:
    """What the server fills in when a client leaves a field out (``capabilities.defaults``)."""
    lights = [light.to_json() for light in default_lights()]
    new_light = {k: v for k, v in lights[0].items() if k != "id"} if lights else {}
    return {"render": RenderOptions().to_json(), "light": new_light, "lights": lights,
            "tf": TransferFunction.from_json(default_tf_json()).to_json()}


def _first_line(doc: str | None) -> str:
    return (doc or "").strip().splitlines()[0] if doc else ""


@method("server.hello", params="server.json#/$defs/hello_params", result="server.json#/$defs/hello_result")
async def hello(session: Session, params: dict) -> dict:
    if params.get("client"):
        # %r: the name is the client's text; its repr cannot start a new log line under any formatter.
        log.info("session %s (%s): client %r", session.id, session.peer, params["client"])
    return {"protocol": PROTOCOL_VERSION, "server": f"volserve {__version__}",
            "capabilities": capabilities(session.services)}
