"""``render.illumination``: which lighting model, and the knobs of the light cache (thesis ch. 4).

Pure data, no GL. ``render/options.py`` holds one :class:`Illumination` as a render option;
the planner (``light/plan.py``) turns it into resource nodes and shader defines.

Models (``MODELS``):

* ``none`` — unlit: no τ volume, no SAT, no cache and no lighting code in the shader.
* ``phong`` — the local Blinn–Phong model over the scene's lights (``shading.glsl``).
* ``phong_shadows`` — Phong plus classic hard shadow rays (``shadow_rays.samples_per_unit``
  samples per unit length, unit = the volume's longest edge) from every light-cache point
  to each light with ``shadows: true``: the baseline of thesis Table 4.3.
* ``extinction`` — thesis Eq. 4.8: ambient light attenuated by ambient occlusion (Eq. 4.4)
  and optionally colour bleeding (Eq. 4.5) from cuboid shells of the extinction SAT, and
  each light with ``shadows: true`` attenuated by its soft-shadow cone of cuboids (Eq. 4.7).

The model applies while ``render.shading`` is true (``shading: false`` is ``none``); choosing a
lit model without saying ``shading`` turns shading on (render/options.py).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

MODELS: tuple[str, ...] = ("none", "phong", "phong_shadows", "extinction")
#: Per model: a line for people, and the ``render.illumination`` fields it reads (server.hello
#: capabilities.illumination, so clients show exactly the knobs that act).
MODEL_INFO: dict[str, tuple[str, tuple[str, ...]]] = {
    "none": ("Unlit: the TF colours as they are.", ()),
    "phong": ("Blinn-Phong over the lights.", ()),
    "phong_shadows": ("Phong, and hard shadow rays for every light with shadows on.", ("shadow_rays", "cache_scale")),
    "extinction": ("Ambient occlusion (and colour bleeding) for the ambient light, a soft-shadow cone for every "
                   "light with shadows on (thesis Eq. 4.8).", ("ao", "bleeding", "soft_shadows", "cache_scale")),
}
assert tuple(MODEL_INFO) == MODELS
#: ``render.output``: colour, or one lighting term alone composited with the colour's weights.
OUTPUTS: tuple[str, ...] = ("color", "shadow", "ao")

#: Most light-cache cells per axis: a 256^3 SAT is 136 MiB of 64-bit sums (the fixed-point bound
#: of light/sat.py allows 678^3), a 257^3 shadow cache 68 MiB per light.
MAX_CACHE_CELLS = 256
MAX_SHELLS = 16


class IlluminationError(ValueError):
    """An invalid illumination option; ``path`` is relative to ``render.illumination``."""

    def __init__(self, message: str, path: str = "") -> None:
        super().__init__(message)
        self.path = path


@dataclass(frozen=True)
class AmbientOcclusion:
    """Cuboid shells of the SAT around each cache point (thesis Fig. 4.4): ``shells`` shells
    out to ``radius`` voxels (of the smallest spacing)."""

    enabled: bool = True
    shells: int = 3
    radius: float = 8.0


@dataclass(frozen=True)
class SoftShadows:
    """The cone of cuboids towards a light (thesis Fig. 4.6): the first cuboid is 1/``samples_per_unit``
    of the volume's longest edge long, each next one ``1 + growth`` times longer."""

    samples_per_unit: float = 50.0
    growth: float = 0.1


@dataclass(frozen=True)
class ShadowRays:
    """Classic shadow rays (model ``phong_shadows``): midpoint samples per unit length."""

    samples_per_unit: float = 250.0


@dataclass(frozen=True)
class Illumination:
    model: str = "phong"
    ao: AmbientOcclusion = field(default_factory=AmbientOcclusion)
    bleeding: bool = False
    soft_shadows: SoftShadows = field(default_factory=SoftShadows)
    shadow_rays: ShadowRays = field(default_factory=ShadowRays)
    #: Light-cache cells per voxel interval along each axis (thesis Fig. 4.11: the SAT and the caches
    #: need not match the volume), at most MAX_CACHE_CELLS per axis.
    cache_scale: float = 0.5

    def __post_init__(self) -> None:
        _check(self.model in MODELS, f"render.illumination.model must be one of {MODELS}", "/model")
        _check(isinstance(self.bleeding, bool), "render.illumination.bleeding must be true or false", "/bleeding")
        _check(_finite(self.cache_scale) and 0.05 <= self.cache_scale <= 1.0,
               "render.illumination.cache_scale must be in [0.05, 1]", "/cache_scale")
        ao = self.ao
        _check(isinstance(ao.enabled, bool), "ao.enabled must be true or false", "/ao/enabled")
        _check(isinstance(ao.shells, int) and not isinstance(ao.shells, bool) and 1 <= ao.shells <= MAX_SHELLS,
               f"ao.shells must be an integer in [1, {MAX_SHELLS}]", "/ao/shells")
        _check(_finite(ao.radius) and 0.5 <= ao.radius <= 128.0, "ao.radius must be in [0.5, 128] voxels", "/ao/radius")
        s = self.soft_shadows
        _check(_finite(s.samples_per_unit) and 1.0 <= s.samples_per_unit <= 1000.0,
               "soft_shadows.samples_per_unit must be in [1, 1000]", "/soft_shadows/samples_per_unit")
        _check(_finite(s.growth) and 0.0 <= s.growth <= 1.0, "soft_shadows.growth must be in [0, 1]",
               "/soft_shadows/growth")
        r = self.shadow_rays
        _check(_finite(r.samples_per_unit) and 1.0 <= r.samples_per_unit <= 4000.0,
               "shadow_rays.samples_per_unit must be in [1, 4000]", "/shadow_rays/samples_per_unit")

    @classmethod
    def from_json(cls, obj: Any) -> "Illumination":
        _check(isinstance(obj, dict), "render.illumination must be an object", "")
        kw: dict[str, Any] = {}
        for k, v in obj.items():
            if k == "ao":
                kw[k] = _sub(AmbientOcclusion, v, "/ao", ints=("shells",), bools=("enabled",))
            elif k == "soft_shadows":
                kw[k] = _sub(SoftShadows, v, "/soft_shadows")
            elif k == "shadow_rays":
                kw[k] = _sub(ShadowRays, v, "/shadow_rays")
            elif k == "model":
                _check(isinstance(v, str), f"render.illumination.model must be one of {MODELS}", "/model")
                kw[k] = v
            elif k == "bleeding":
                _check(isinstance(v, bool), "render.illumination.bleeding must be true or false", "/bleeding")
                kw[k] = v
            elif k == "cache_scale":
                _check(_finite(v), "render.illumination.cache_scale must be a number", "/cache_scale")
                kw[k] = float(v)
            else:
                raise IlluminationError(f"unknown illumination option {k!r}", f"/{k}")
        return cls(**kw)

    def to_json(self) -> dict:
        return asdict(self)

    def merged(self, obj: Any) -> "Illumination":
        """A copy with the given JSON fields replaced; ao, soft_shadows and shadow_rays merge field by field."""
        _check(isinstance(obj, dict), "render.illumination must be an object", "")
        base = self.to_json()
        for k, v in obj.items():
            base[k] = {**base[k], **v} if isinstance(v, dict) and isinstance(base.get(k), dict) else v
        return Illumination.from_json(base)

    def with_model(self, model: str) -> "Illumination":
        return replace(self, model=model)


def _sub(cls, obj: Any, path: str, ints: tuple[str, ...] = (), bools: tuple[str, ...] = ()):
    _check(isinstance(obj, dict), f"render.illumination{path.replace('/', '.')} must be an object", path)
    known = {f.name for f in fields(cls)}
    kw = {}
    for k, v in obj.items():
        _check(k in known, f"unknown option {k!r}", f"{path}/{k}")
        if k in bools:
            _check(isinstance(v, bool), f"{k} must be true or false", f"{path}/{k}")
            kw[k] = v
        elif k in ints:
            _check(isinstance(v, int) and not isinstance(v, bool) or (_finite(v) and float(v).is_integer()),
                   f"{k} must be an integer", f"{path}/{k}")
            kw[k] = int(v)
        else:
            _check(_finite(v), f"{k} must be a number", f"{path}/{k}")
            kw[k] = float(v)
    return cls(**kw)


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _check(cond: bool, message: str, path: str) -> None:
    if not cond:
        raise IlluminationError(message, path)
