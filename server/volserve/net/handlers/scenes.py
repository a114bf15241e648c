"""``scene.*``: create, edit, read and delete scenes; render one still of a scene.

The scene model is :class:`volserve.render.scene.Scene` (the engine's too): it normalises,
fills defaults, expands presets, merges partial updates and moves versions. Here we only
map its errors to the wire (−32602 with the path under ``/params``) and tell the
connection's frame streams what changed.
"""

from __future__ import annotations

import asyncio
import copy
import re
from contextlib import contextmanager
from typing import Any, Iterator

import numpy as np

from ...render.camera import view_camera
from ...render.scene import PARTS, Scene, SceneError, TooManyLights
from ..errors import InvalidParams, LimitExceeded
from ..protocol import current_request
from ..session import HeldScene, Session, new_id, render_error
from . import method

#: Top-level fields of scene.create/scene.update that the scene model reads (``preset`` expands
#: into ``tf`` and ``render``; explicit ``tf``/``render`` win).
SCENE_FIELDS = (*PARTS, "preset")


@contextmanager
def scene_errors(prefix: str = "/params") -> Iterator[None]:
    """Map :class:`SceneError` (paths relative to the scene) to −32602 with the full path.

    Too many lights is a limit (``limits.max_lights``, which the session hands the scene): −32002.
    """
    try:
        yield
    except TooManyLights as e:
        raise LimitExceeded("max_lights", e.count, e.limit, path=f"{prefix}/lights") from None
    except SceneError as e:
        # The scene model's messages may start with their own relative pointer; we give the full one.
        text = re.sub(r"^/[^\s:]*: ", "", str(e))
        raise InvalidParams(f"{prefix}{e.path}: {text}", path=f"{prefix}{e.path}", reason="scene") from None


def _parts(params: dict) -> dict[str, Any]:
    return {k: copy.deepcopy(params[k]) for k in SCENE_FIELDS if k in params}


def _result(held: HeldScene) -> dict:
    return {"id": held.id, "scene": held.to_json(), "version": held.version, "versions": held.versions_json()}


@method("scene.create", params="scene.json#/$defs/create_params", result="scene.json#/$defs/scene_result")
async def scene_create(session: Session, params: dict) -> dict:
    session.limits.check_count("max_scenes_per_connection", len(session.scenes), path="/params")
    vol = session.volume(params["volume"], "/params/volume")
    parts = _parts(params)
    if "tf" not in parts and "preset" not in parts and vol.loaded.default_tf is not None:
        parts["tf"] = copy.deepcopy(vol.loaded.default_tf)  # the volume's first TF (histogram heuristic)
    with scene_errors():
        # The default view: from the front (patient space, LPS), the box filling 80% of the view.
        direction = (vol.loaded.info.get("orientation") or {}).get("direction")
        scene = Scene.from_json(parts, default_camera=view_camera(np.asarray(vol.loaded.extent), direction),
                                max_lights=session.limits.max_lights)
    held = HeldScene(new_id("s"), vol.id, scene)
    session.scenes[held.id] = held
    try:
        _check_samples(session, held)
    except LimitExceeded:
        del session.scenes[held.id]
        raise
    return _result(held)


def _check_samples(session: Session, held: HeldScene, step: float | None = None) -> None:
    """The scene's step must let its frames fit limits.max_samples_per_frame (issue 12, hole 4):
    one pixel's ray at least, and every stream subscribed to it at its size."""
    path = "/params/render/step"
    session.check_samples(held.id, 1, 1, path=path, step=step)
    for stream, sid in session.subscriptions.values():
        if sid == held.id:
            session.check_samples(held.id, stream.width, stream.height, path=path, step=step)


@method("scene.update", params="scene.json#/$defs/update_params", result="scene.json#/$defs/update_result")
async def scene_update(session: Session, params: dict) -> dict:
    held = session.scene(params["id"], "/params/id")
    with scene_errors():
        if "render" in params or "preset" in params:
            # The new step must keep the scene's frames within max_samples_per_frame: check it on a
            # copy, so a refused update changes nothing (not even a version).
            trial = copy.deepcopy(held.scene)
            trial.update(_parts(params))
            _check_samples(session, held, step=trial.render.step)
        changed_set = held.scene.update(_parts(params))  # atomic: a bad update changes nothing
    changed = [p for p in PARTS if p in changed_set]
    now = session.services.scheduler.clock.now()
    if "interacting" in params:
        held.interacting = bool(params["interacting"])
    # Camera edits arriving faster than interactive_interval are a drag even when the
    # client does not say so (scripts, simple viewers).
    interactive = held.interacting or (
        "camera" in changed and now - held.last_camera_change < session.services.interactive_interval)
    if "camera" in changed:
        held.last_camera_change = now
    for stream, sid in session.subscriptions.values():
        if sid != held.id:
            continue
        if changed:
            stream.mark_dirty(interactive)
        elif params.get("interacting") is False:
            stream.request_still()
    normalised = held.scene.to_json()
    return {"id": held.id, "version": held.version, "versions": held.versions_json(), "changed": changed,
            "scene": {p: normalised[p] for p in changed}}


@method("scene.get", params="scene.json#/$defs/id_params", result="scene.json#/$defs/scene_result")
async def scene_get(session: Session, params: dict) -> dict:
    return _result(session.scene(params["id"], "/params/id"))


@method("scene.delete", params="scene.json#/$defs/id_params", result="scene.json#/$defs/delete_result")
async def scene_delete(session: Session, params: dict) -> dict:
    session.scene(params["id"], "/params/id")
    session.delete_scene(params["id"])
    return {}


@method("scene.render", params="render.json#/$defs/params", result="render.json#/$defs/result",
        concurrent=True, checks=("image",))
async def scene_render(session: Session, params: dict) -> dict:
    """One still; its binary frame (header ``request`` = this call's id) goes out before the result."""
    held = session.scene(params["scene"], "/params/scene")
    session.check_samples(held.id, int(params["width"]), int(params["height"]), path="/params/width")
    fmt = params.get("format", "jpeg")
    # Built now, before the first await: the still shows the scene as it was when asked for.
    request = session.engine_request(held.id, int(params["width"]), int(params["height"]), fmt,
                                     int(params.get("quality", 90)), interactive=False)
    version = held.version
    try:
        header, payload = await session.stills.submit(request)
    except asyncio.CancelledError:
        raise
    except BaseException as e:  # noqa: BLE001 - mapped to a wire error
        raise render_error(e, held.id) from None
    seq = next(session.render_seq)
    req = current_request.get(None)
    if req is not None and not req.notification:
        session.send_frame({"type": "frame", "request": req.id, "scene": held.id, "seq": seq,
                            "version": version, "quality": "still", **header}, payload)
    return {"seq": seq, "width": header["width"], "height": header["height"], "format": header["format"],
            "bytes": len(payload), "render_ms": header["render_ms"], "encode_ms": header["encode_ms"],
            **({"readback_ms": header["readback_ms"]} if "readback_ms" in header else {}),
            "version": version}
