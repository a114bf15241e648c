"""``frames.*``: flow-controlled frame streams that follow a scene (see :mod:`volserve.net.scheduler`)."""

from __future__ import annotations

from ...render.workload import rung_of
from ..scheduler import FrameStream, Lod
from ..session import Session, new_id, render_error
from . import method


@method("frames.subscribe", params="frames.json#/$defs/subscribe_params",
        result="frames.json#/$defs/subscribe_result", checks=("image",))
async def frames_subscribe(session: Session, params: dict) -> dict:
    session.limits.check_count("max_subscriptions_per_connection", len(session.subscriptions), path="/params")
    held = session.scene(params["scene"], "/params/scene")
    width, height = int(params["width"]), int(params["height"])
    # The still of this stream must fit limits.max_samples_per_frame (issue 12, hole 4).
    session.check_samples(held.id, width, height, path="/params/width")
    sub = new_id("f")
    fmt, quality = params.get("format", "jpeg"), int(params.get("quality", 90))
    scene_id = held.id

    def build(interactive: bool, lod: Lod | None) -> tuple[dict, dict]:
        # Called when the scheduler takes the frame: the request shows the scene as it is then.
        request = session.engine_request(scene_id, width, height, fmt, quality, interactive)
        fields: dict = {"scene": scene_id, "version": session.scenes[scene_id].version}
        if lod is not None:
            # The stream's adaptive quality (render/workload.py) may go coarser than the scene's own.
            render = request["scene"]["render"]
            own = render["interactive"]
            q = lod.choose(rung_of(float(own["scale"]), max(float(own["step"]), float(render["step"])),
                                   float(render["step"])))
            if q is not None:
                render["interactive"] = {**own, "scale": q.scale,
                                         "step": min(64.0, float(render["step"]) * q.step_ratio)}
            fields["lod"] = {"rung": lod.rung, "target_ms": round(lod.target_s * 1e3, 1)}
        return request, fields

    def on_error(exc: BaseException, fields: dict) -> None:
        err = render_error(exc, scene_id)
        session.notify("frames.error", {
            "subscription": sub, "scene": scene_id, **({"version": fields["version"]} if "version" in fields else {}),
            "error": err.to_wire()})

    stream = FrameStream(session.id, sub, session.services.scheduler, build=build, send=session.send_frame,
                         on_error=on_error, window=session.limits.frames_in_flight,
                         still_delay=session.services.still_delay, preview=True,
                         size=(width, height))
    session.subscriptions[sub] = (stream, scene_id)
    session.services.scheduler.add_lane(stream)
    return {"subscription": sub}


@method("frames.ack", params="frames.json#/$defs/ack_params", result="frames.json#/$defs/empty_result")
async def frames_ack(session: Session, params: dict) -> dict:
    session.stream(params["subscription"]).ack(int(params["seq"]))
    return {}


@method("frames.unsubscribe", params="frames.json#/$defs/unsubscribe_params",
        result="frames.json#/$defs/empty_result")
async def frames_unsubscribe(session: Session, params: dict) -> dict:
    session.stream(params["subscription"])
    session.subscriptions.pop(params["subscription"])[0].close()
    return {}
