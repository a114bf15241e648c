"""A scene — volume, TF, lights, camera, renderer options — with one version per part.

Pure data: no GL. Versions come from one process-wide counter, so a version names one
state of one part of one scene and resource caches can key on it directly. They are
bumped in exactly one place, :meth:`Scene.update`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ..tf import TransferFunction
from ..versions import next_version
from .camera import Camera, CameraError
from .options import OptionsError, RenderOptions

PARTS = ("camera", "tf", "lights", "render")


class SceneError(ValueError):
    """Invalid scene content; ``path`` is a JSON pointer relative to the scene object."""

    def __init__(self, message: str, path: str = "") -> None:
        super().__init__(message)
        self.path = path


def default_tf_json() -> dict:
    """A TF that shows most volumes: transparent low values, a grey ramp above 20% of the range."""
    return {"preset": "ramp-grayscale"}


@dataclass
class Scene:
    camera: Camera
    tf: TransferFunction
    lights: list[dict] = field(default_factory=list)
    render: RenderOptions = field(default_factory=RenderOptions)
    versions: dict[str, int] = field(default_factory=lambda: {p: next_version() for p in PARTS})

    @classmethod
    def from_json(cls, obj: dict, default_camera: Camera | None = None) -> "Scene":
        """Build a scene from its JSON parts (``volume`` is ignored: the caller resolves it)."""
        camera = _parse("camera", obj.get("camera"), lambda j: (default_camera or Camera()).merged(j),
                        default_camera or Camera())
        tf = _parse("tf", obj.get("tf"), TransferFunction.from_json, None)
        if tf is None:
            tf = TransferFunction.from_json(default_tf_json())
        render = _parse("render", obj.get("render"), RenderOptions.from_json, RenderOptions())
        lights = _parse("lights", obj.get("lights"), _lights, [])
        return cls(camera=camera, tf=tf, lights=lights, render=render)

    def to_json(self) -> dict:
        return {"camera": self.camera.to_json(), "tf": self.tf.to_json(), "lights": list(self.lights),
                "render": self.render.to_json()}

    def update(self, parts: dict[str, Any]) -> set[str]:
        """Apply a partial update (JSON parts); returns the names of the parts that changed.

        Validation happens before anything is assigned, so a bad update leaves the scene as
        it was. camera and render merge field by field; tf and lights are replaced whole.
        """
        new: dict[str, Any] = {}
        if "camera" in parts:
            new["camera"] = _parse("camera", parts["camera"], self.camera.merged, self.camera)
        if "tf" in parts:
            new["tf"] = _parse("tf", parts["tf"], TransferFunction.from_json, self.tf)
        if "render" in parts:
            new["render"] = _parse("render", parts["render"], self.render.merged, self.render)
        if "lights" in parts:
            new["lights"] = _parse("lights", parts["lights"], _lights, self.lights)
        changed = set()
        for name, value in new.items():
            if value != getattr(self, name):
                setattr(self, name, value)
                self.versions[name] = next_version()   # the one place versions move
                changed.add(name)
        return changed


def _lights(obj) -> list[dict]:
    if not isinstance(obj, list):
        raise SceneError("lights must be a list", "")
    return [dict(x) for x in obj]


def _parse(part: str, obj, fn, default):
    if obj is None:
        return default
    if part != "lights" and not isinstance(obj, dict):
        raise SceneError(f"{part} must be an object", f"/{part}")
    try:
        return fn(obj)
    except (CameraError, OptionsError, SceneError) as e:
        raise SceneError(str(e), f"/{part}{e.path}") from None
    except ValueError as e:  # TFError and friends carry .path too
        raise SceneError(str(e), f"/{part}{getattr(e, 'path', '')}") from None
    except TypeError as e:
        raise SceneError(f"{part}: {e}", f"/{part}") from None
