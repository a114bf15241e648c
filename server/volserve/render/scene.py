"""A scene — TF, lights, camera, renderer options — with one version per part and per light.

The one scene model: the gateway session holds one, and the engine rebuilds one per
request from the wire with the gateway's versions (so those versions are the cache keys).
Pure data, no GL. Versions come from the process-wide counter (``versions.py``) and move
only at construction and in :meth:`Scene.update`; the volume is resolved by the caller.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any, Mapping

from ..tf import TransferFunction
from ..tf.presets import PRESETS
from ..versions import next_version
from .camera import Camera, CameraError
from .options import OptionsError, RenderOptions

PARTS = ("camera", "tf", "lights", "render")
#: Lights a scene may hold unless the caller passes another bound; the session passes its
#: configured ``limits.max_lights``, the engine (behind the session's check) none.
MAX_LIGHTS = 8
LIGHT_TYPES = ("directional", "point", "spot", "area")
LIGHT_SPACES = ("world", "camera")
_LIGHT_ID = re.compile(r"^[A-Za-z0-9_-]{1,32}$")
_LIGHT_KEYS = ("id", "type", "direction", "position", "space", "color", "intensity", "shadows", "cone_angle",
               "spot_angle", "spot_falloff", "edge_u", "edge_v")
#: Fields only some types have (a field of another type is refused, not ignored).
_TYPE_KEYS = {"directional": {"direction"}, "point": {"position"},
              "spot": {"position", "direction", "spot_angle", "spot_falloff"},
              "area": {"position", "edge_u", "edge_v"}}
#: Widest soft-shadow cone (half aperture, degrees): wider cones blur shadows into ambient occlusion.
MAX_CONE_ANGLE = 45.0
#: Lights that may cast shadows at once: each has its own shadow cache, packed four to a texture (light/plan.py).
MAX_SHADOWED_LIGHTS = 8


class SceneError(ValueError):
    """Invalid scene content; ``path`` is a JSON pointer relative to the scene object."""

    def __init__(self, message: str, path: str = "") -> None:
        super().__init__(message)
        self.path = path


class TooManyLights(SceneError):
    """More lights than the bound; the session reports it as a limit (−32002) at ``/lights``."""

    def __init__(self, count: int, limit: int) -> None:
        super().__init__(f"at most {limit} lights, got {count}", "/lights")
        self.count = count
        self.limit = limit


def default_tf_json() -> dict:
    """A TF that shows most volumes: transparent low values, a grey ramp above 20% of the range."""
    return {"preset": "ramp-grayscale"}


@dataclass(frozen=True)
class Light:
    """A light source. ``direction`` is where a directional light's light travels (and where a
    spot points); camera space is x right, y up, −z forward with the origin at the eye
    (render/lighting.py). A light may sit anywhere, inside the volume too.

    ``shadows``: the light is attenuated by the volume (models phong_shadows and extinction);
    ``cone_angle``: the half aperture in degrees of its soft-shadow cone (model extinction;
    0 is a ray one light-cache cell wide). A spot lights the cone of half aperture
    ``spot_angle`` around its direction, fading to 0 over the outer ``spot_falloff`` fraction of
    that angle. An area light is the rectangle ``position ± edge_u/2 ± edge_v/2``, emitting
    from both faces.
    """

    id: str
    type: str = "directional"
    space: str = "camera"
    direction: tuple[float, float, float] | None = (0.0, 0.0, -1.0)
    position: tuple[float, float, float] | None = None
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    shadows: bool = False
    cone_angle: float = 3.0
    spot_angle: float | None = None
    spot_falloff: float | None = None
    edge_u: tuple[float, float, float] | None = None
    edge_v: tuple[float, float, float] | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"id": self.id, "type": self.type, "space": self.space}
        if self.type != "directional":
            out["position"] = list(self.position or ())
        if self.type in ("directional", "spot"):
            out["direction"] = list(self.direction or ())
        if self.type == "spot":
            out["spot_angle"], out["spot_falloff"] = self.spot_angle, self.spot_falloff
        if self.type == "area":
            out["edge_u"], out["edge_v"] = list(self.edge_u or ()), list(self.edge_v or ())
        out["color"] = list(self.color)
        out["intensity"] = self.intensity
        out["shadows"] = self.shadows
        out["cone_angle"] = self.cone_angle
        return out

    @classmethod
    def from_json(cls, obj: Any, light_id: str, where: str = "") -> "Light":
        """Parse one light (its id already resolved); errors carry ``where`` + the field."""
        if not isinstance(obj, Mapping):
            raise SceneError("a light is an object", where)
        for k in obj:
            if k not in _LIGHT_KEYS:
                raise SceneError(f"unknown light field {k!r}", f"{where}/{k}")
        typ = obj.get("type")
        if typ not in LIGHT_TYPES:
            raise SceneError(f"light type must be one of {LIGHT_TYPES}", f"{where}/type")
        space = obj.get("space", "camera")
        if space not in LIGHT_SPACES:
            raise SceneError(f"light space must be one of {LIGHT_SPACES}", f"{where}/space")
        kw: dict[str, Any] = {"id": light_id, "type": typ, "space": space}
        for k in obj:
            if k in set().union(*_TYPE_KEYS.values()) and k not in _TYPE_KEYS[typ]:
                has = " and ".join(sorted(_TYPE_KEYS[typ]))
                raise SceneError(f"a {typ} light has {has}, not {k}", f"{where}/{k}")
        kw["position"] = kw["direction"] = None
        if typ != "directional":
            if "position" not in obj:
                raise SceneError(f"a {typ} light needs a position", f"{where}/position")
            kw["position"] = _vec3(obj["position"], f"{where}/position")
        if typ in ("directional", "spot"):
            d = _vec3(obj.get("direction", (0.0, 0.0, -1.0)), f"{where}/direction")
            if not any(d):
                raise SceneError("light direction must not be zero", f"{where}/direction")
            kw["direction"] = d
        if typ == "spot":
            angle, falloff = obj.get("spot_angle", 30.0), obj.get("spot_falloff", 0.25)
            if not _number(angle) or not 0.0 < angle <= 90.0:
                raise SceneError("spot_angle (half aperture, degrees) must be in (0, 90]", f"{where}/spot_angle")
            if not _number(falloff) or not 0.0 <= falloff <= 1.0:
                raise SceneError("spot_falloff must be in [0, 1]", f"{where}/spot_falloff")
            kw["spot_angle"], kw["spot_falloff"] = float(angle), float(falloff)
        if typ == "area":
            u = _vec3(obj.get("edge_u", (1.0, 0.0, 0.0)), f"{where}/edge_u")
            v = _vec3(obj.get("edge_v", (0.0, 1.0, 0.0)), f"{where}/edge_v")
            nu, nv = math.hypot(*u), math.hypot(*v)
            cross = math.hypot(u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
            if nu == 0.0:
                raise SceneError("edge_u must not be zero", f"{where}/edge_u")
            if nv == 0.0 or cross <= 1e-6 * nu * nv:
                raise SceneError("edge_v must be non-zero and not parallel to edge_u", f"{where}/edge_v")
            kw["edge_u"], kw["edge_v"] = u, v
        shadows = obj.get("shadows", False)
        if not isinstance(shadows, bool):
            raise SceneError("light shadows must be true or false", f"{where}/shadows")
        cone = obj.get("cone_angle", 3.0)
        if not _number(cone) or not 0.0 <= cone <= MAX_CONE_ANGLE:
            raise SceneError(f"cone_angle (soft-shadow half aperture, degrees) must be in [0, {MAX_CONE_ANGLE:g}]",
                             f"{where}/cone_angle")
        kw["shadows"], kw["cone_angle"] = shadows, float(cone)
        color = _vec3(obj.get("color", (1.0, 1.0, 1.0)), f"{where}/color")
        if not all(0.0 <= c <= 1.0 for c in color):
            raise SceneError("light color components must be in [0, 1]", f"{where}/color")
        kw["color"] = color
        intensity = obj.get("intensity", 1.0)
        if not _number(intensity) or not 0.0 <= intensity <= 1000.0:
            raise SceneError("light intensity must be a number in [0, 1000]", f"{where}/intensity")
        kw["intensity"] = float(intensity)
        return cls(**kw)


def default_lights() -> tuple[Light, ...]:
    """A scene created without ``lights``: the camera-space headlight."""
    return (Light("l1"),)


def parse_lights(obj: Any, max_lights: int | None = MAX_LIGHTS) -> tuple[Light, ...]:
    """A lights list; missing ids become ``l1``, ``l2``, … (lowest unused). Paths are relative to it."""
    if not isinstance(obj, list):
        raise SceneError("lights must be a list", "")
    if max_lights is not None and len(obj) > max_lights:
        raise TooManyLights(len(obj), max_lights)
    taken: dict[str, int] = {}
    for i, item in enumerate(obj):
        if isinstance(item, Mapping) and "id" in item:
            lid = item["id"]
            if not isinstance(lid, str) or not _LIGHT_ID.match(lid):
                raise SceneError("light id must match ^[A-Za-z0-9_-]{1,32}$", f"/{i}/id")
            if lid in taken:
                raise SceneError(f"duplicate light id {lid!r} (also at /lights/{taken[lid]})", f"/{i}/id")
            taken[lid] = i
    out, n = [], 1
    for i, item in enumerate(obj):
        lid = item.get("id") if isinstance(item, Mapping) else None
        if lid is None:
            while f"l{n}" in taken:
                n += 1
            lid = f"l{n}"
            taken[lid] = i
        out.append(Light.from_json(item, lid, f"/{i}"))
        if out[-1].shadows and sum(lt.shadows for lt in out) > MAX_SHADOWED_LIGHTS:
            raise SceneError(f"at most {MAX_SHADOWED_LIGHTS} lights cast shadows (each has its own cache)",
                             f"/{i}/shadows")
    return tuple(out)


@dataclass
class Scene:
    camera: Camera
    tf: TransferFunction
    lights: tuple[Light, ...] = field(default_factory=default_lights)
    render: RenderOptions = field(default_factory=RenderOptions)
    versions: dict[str, Any] = field(default_factory=dict)
    max_lights: int | None = MAX_LIGHTS

    def __post_init__(self) -> None:
        self.lights = tuple(self.lights)
        v = dict(self.versions)
        for p in PARTS:
            if not isinstance(v.get(p), int):
                v[p] = next_version()
        given = v.get("light") if isinstance(v.get("light"), Mapping) else {}
        # A wire without per-light versions (an older gateway) gives each light the list's version:
        # stable across requests, which is all a cache key needs.
        v["light"] = {lt.id: int(given.get(lt.id, v["lights"])) for lt in self.lights}
        self.versions = v

    @property
    def version(self) -> int:
        """The scene's version: the newest of its parts' and lights' (one counter)."""
        return max([self.versions[p] for p in PARTS] + list(self.versions["light"].values()))

    def versions_json(self) -> dict:
        """``{camera, tf, lights, render, light: {id: version}}`` (a copy)."""
        return {**{p: self.versions[p] for p in PARTS}, "light": dict(self.versions["light"])}

    @classmethod
    def from_json(cls, obj: Mapping[str, Any], default_camera: Camera | None = None,
                  versions: Mapping[str, Any] | None = None, *, max_lights: int | None = MAX_LIGHTS) -> "Scene":
        """Build a scene from its JSON parts (``volume`` is ignored: the caller resolves it).

        A top-level ``preset`` gives its TF and merges its render options under the given
        ``render``; an explicit ``tf`` wins over the preset's. ``versions`` (the gateway's)
        become this scene's; parts they do not name get fresh ones.
        """
        preset = _preset(obj.get("preset"))
        base_cam = default_camera or Camera()
        camera = _parse("camera", obj.get("camera"), base_cam.merged, base_cam)
        tf = _parse("tf", obj.get("tf"), TransferFunction.from_json, None)
        if tf is None:
            tf = TransferFunction.from_json(preset.tf if preset else default_tf_json())
        render = RenderOptions()
        if preset is not None:
            render = _parse("render", preset.render, render.merged, render)
        render = _parse("render", obj.get("render"), render.merged, render)
        lights = _parse("lights", obj.get("lights"), lambda j: parse_lights(j, max_lights), None)
        _refuse_gradient_opacity(tf, render, default_lights() if lights is None else lights, "tf" in obj)
        return cls(camera=camera, tf=tf, lights=default_lights() if lights is None else lights, render=render,
                   versions=dict(versions or {}), max_lights=max_lights)

    def to_json(self) -> dict:
        """Normalised: every default filled in, presets expanded, every light with its id."""
        return {"camera": self.camera.to_json(), "tf": self.tf.to_json(),
                "lights": [lt.to_json() for lt in self.lights], "render": self.render.to_json()}

    def update(self, parts: Mapping[str, Any]) -> set[str]:
        """Apply a partial update (JSON parts); returns the names of the parts that changed.

        Validation happens before anything is assigned, so a bad update leaves the scene as
        it was. camera and render merge field by field; tf and lights are replaced whole;
        ``preset`` replaces the TF (unless ``tf`` is given) and merges its render options
        under the given ``render``.
        """
        preset = _preset(parts.get("preset"))
        new: dict[str, Any] = {}
        if "camera" in parts:
            new["camera"] = _parse("camera", parts["camera"], self.camera.merged, self.camera)
        if "tf" in parts:
            new["tf"] = _parse("tf", parts["tf"], TransferFunction.from_json, self.tf)
        elif preset is not None:
            new["tf"] = TransferFunction.from_json(preset.tf)
        render = self.render
        if preset is not None:
            render = _parse("render", preset.render, render.merged, render)
        if "render" in parts:
            render = _parse("render", parts["render"], render.merged, render)
        if render is not self.render:
            new["render"] = render
        if "lights" in parts:
            new["lights"] = _parse("lights", parts["lights"], lambda j: parse_lights(j, self.max_lights), self.lights)
        _refuse_gradient_opacity(new.get("tf", self.tf), new.get("render", self.render),
                                 new.get("lights", self.lights), "tf" in parts)
        old_lights = {lt.id: lt for lt in self.lights}
        changed = set()
        versions = {**self.versions, "light": dict(self.versions["light"])}
        for name, value in new.items():
            if value == getattr(self, name):
                continue
            setattr(self, name, value)
            versions[name] = next_version()   # the one place versions move
            changed.add(name)
        if "lights" in changed:
            # A light keeps its version while it is unchanged (reordering or editing another
            # light moves only ``lights``): later a shadow cache per light keys on it.
            versions["light"] = {lt.id: self.versions["light"][lt.id] if old_lights.get(lt.id) == lt
                                 else next_version() for lt in self.lights}
        self.versions = versions
        return changed


def gradient_opacity_conflict(tf: TransferFunction, render: RenderOptions,
                              lights: tuple[Light, ...]) -> tuple[str, str] | None:
    """Why this scene cannot apply its TF's gradient opacity: (message, path of the conflicting field
    relative to the scene), or None. Renderers implementing it list ``gradient_opacity`` in their
    table entry's features; the light caches are built from the TF's extinction without the factor,
    so the models and outputs that read them are refused rather than shadowed by the wrong medium."""
    if not tf.gradient_active:
        return None
    from .renderers import RENDERERS
    entry = RENDERERS[render.renderer]
    if "gradient_opacity" not in entry.features:
        having = [e.name for e in RENDERERS.values() if "gradient_opacity" in e.features]
        return (f"renderer {render.renderer!r} does not implement gradient opacity ({' and '.join(having)} do); "
                "switch renderer or disable tf.gradient_opacity", "/render/renderer")
    if render.compositing not in ("extinction", "alpha_corrected", "alpha_first_order"):
        return (f"gradient opacity scales the extinction of the integrating compositing forms; the projection "
                f"{render.compositing!r} has none", "/render/compositing")
    if render.output != "color":
        return (f"render.output {render.output!r} reads the light cache, which is built without the gradient "
                "opacity factor", "/render/output")
    if render.lighting == "extinction":
        return ("illumination model 'extinction' builds its light caches (ambient occlusion, soft shadows) from the "
                "TF's extinction without the gradient opacity factor; use 'phong' or disable tf.gradient_opacity",
                "/render/illumination/model")
    if render.lighting == "phong_shadows":
        for i, lt in enumerate(lights):
            if lt.shadows:
                return ("shadow rays (illumination model 'phong_shadows') are cast through the TF's extinction "
                        "without the gradient opacity factor", f"/lights/{i}/shadows")
    return None


def _refuse_gradient_opacity(tf: TransferFunction, render: RenderOptions, lights: tuple[Light, ...],
                             tf_given: bool) -> None:
    """SceneError for :func:`gradient_opacity_conflict`, at ``/tf/gradient_opacity`` when the TF is being set."""
    conflict = gradient_opacity_conflict(tf, render, lights)
    if conflict is not None:
        message, path = conflict
        raise SceneError(message, "/tf/gradient_opacity" if tf_given else path)


def _preset(name: Any):
    if name is None:
        return None
    if not isinstance(name, str) or name not in PRESETS:
        raise SceneError(f"unknown preset {name!r}; expected one of {sorted(PRESETS)}", "/preset")
    return PRESETS[name]


def _vec3(v: Any, where: str) -> tuple[float, float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 3 or not all(_number(c) for c in v):
        raise SceneError("expected three finite numbers", where)
    return (float(v[0]), float(v[1]), float(v[2]))


def _number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _parse(part: str, obj, fn, default):
    if obj is None:
        return default
    if part != "lights" and not isinstance(obj, dict):
        raise SceneError(f"{part} must be an object", f"/{part}")
    try:
        return fn(obj)
    except (CameraError, OptionsError, SceneError) as e:
        if isinstance(e, TooManyLights):
            raise
        raise SceneError(str(e), f"/{part}{e.path}") from None
    except ValueError as e:  # TFError and friends carry .path too
        raise SceneError(str(e), f"/{part}{getattr(e, 'path', '')}") from None
    except TypeError as e:
        raise SceneError(f"{part}: {e}", f"/{part}") from None
