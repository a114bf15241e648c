"""Renderer options of a scene: compositing form, step, shading, clipping, adaptive quality."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Literal

from ..light.options import OUTPUTS, Illumination, IlluminationError
from .slice_options import SliceOptions, SliceOptionsError, Window, parse_window, window_json
from .renderers import RENDERERS as _TABLE

Compositing = Literal["extinction", "alpha_corrected", "alpha_first_order", "mip", "minip", "average"]
#: Every compositing form some renderer supports; each renderer's own list is in its table entry.
#: ``extinction`` is thesis Eq. 2.28; ``alpha_corrected`` blends alpha = 1 - (1 - alpha_0)^(dt/D0),
#: the same integral by the over operator (VTK's form); ``alpha_first_order`` is Eq. 2.25-2.26,
#: alpha = tau dt without correction (the thesis's baseline: over-estimates opacity at steps > D0).
COMPOSITING: tuple[str, ...] = ("extinction", "alpha_corrected", "alpha_first_order", "mip", "minip", "average")
#: The forms that integrate the volume rendering integral exactly per segment of constant tau:
#: pre-integration and adaptive steps apply to them.
INTEGRAL_FORMS: tuple[str, ...] = ("extinction", "alpha_corrected")
#: Former names, refused with a message naming the new one.
_RENAMED = {"alpha": "alpha_first_order"}
#: Renderer names, from the table (render/renderers/__init__.py), the one place they live.
RENDERERS: tuple[str, ...] = tuple(_TABLE)
GRADIENTS: tuple[str, ...] = ("auto", "on_the_fly", "precomputed")
MAX_CLIP_PLANES = 6  # the shader unrolls a fixed-size array; peers (VTK, ParaView) also stop at 6


class OptionsError(ValueError):
    """An invalid renderer option; ``path`` is the JSON pointer relative to ``render``."""

    def __init__(self, message: str, path: str = "") -> None:
        super().__init__(message)
        self.path = path


@dataclass(frozen=True)
class Interactive:
    """Quality while the camera moves: image scale, step (voxels) and adaptive budget, like ParaView's LOD.

    The defaults are the speed-against-error frontier's pick (docs/BENCHMARKS.md, "Pareto
    frontier"): step 1 with adaptive steps (budget 0.004) was both faster (0.55x the time)
    and 3x more accurate than the former step 2 at fixed steps on aneurism at 512^2, so a
    256^2 interactive frame stays well inside the 100 ms budget with shading on.
    """

    scale: float = 0.5
    step: float = 1.0
    adaptive_error: float = 0.004


@dataclass(frozen=True)
class Material:
    """Blinn–Phong coefficients used when ``shading`` is on."""

    ambient: float = 0.25
    diffuse: float = 0.7
    specular: float = 0.3
    shininess: float = 32.0


@dataclass(frozen=True)
class RenderOptions:
    renderer: str = "raycast"
    compositing: str = "extinction"
    step: float = 0.5
    shading: bool = False
    jitter: bool = True
    seed: int = 0
    ert: float = 0.002           # stop a ray once its transmittance falls below this
    skip_empty: bool = True
    gradients: str = "auto"       # plan.py resolves auto from the volume size
    clip_planes: tuple[tuple[float, float, float, float], ...] = ()
    crop: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    interactive: Interactive = field(default_factory=Interactive)
    background: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    material: Material = field(default_factory=Material)
    #: Pre-integrated classification (render/preintegration.py): segment integrals of the TF
    #: between front and back values instead of one sample; extinction and alpha_corrected.
    preintegrated: bool = False
    #: Error budget of adaptive per-brick steps (render/adaptive.py); 0 keeps the fixed step.
    adaptive_error: float = 0.0
    #: The lighting model and its light cache (light/options.py); applies while ``shading`` is on.
    illumination: Illumination = field(default_factory=Illumination)
    #: "color", or one lighting term alone ("shadow": the first light's, "ao") with colour's weights.
    output: str = "color"
    #: The plane of the ``slice`` renderer (render/slice_options.py).
    slice: SliceOptions = field(default_factory=SliceOptions)
    #: Data value -> grey for slices and the MIP/MinIP/average projections: "auto", "tf" or {center, width}.
    window: str | Window = "auto"

    @property
    def lighting(self) -> str:
        """The lighting model in effect: ``illumination.model`` while shading is on, else ``none``."""
        return self.illumination.model if self.shading else "none"

    def __post_init__(self) -> None:
        _check(self.renderer in RENDERERS, f"render.renderer must be one of {RENDERERS}", "/renderer")
        if self.compositing in _RENAMED:
            raise OptionsError(f"render.compositing {self.compositing!r} is now {_RENAMED[self.compositing]!r} "
                               f"(first-order alpha = tau dt; 'alpha_corrected' is opacity-corrected)", "/compositing")
        _check(self.compositing in COMPOSITING, f"render.compositing must be one of {COMPOSITING}", "/compositing")
        supported = _TABLE[self.renderer].compositing
        _check(self.compositing in supported,
               f"renderer {self.renderer!r} supports compositing {supported}, not {self.compositing!r}", "/compositing")
        _check(self.gradients in GRADIENTS, f"render.gradients must be one of {GRADIENTS}", "/gradients")
        _check(_finite(self.step) and 0.0 < self.step <= 64.0, "render.step must be in (0, 64] voxels", "/step")
        _check(_finite(self.ert) and 0.0 <= self.ert < 1.0, "render.ert must be in [0, 1)", "/ert")
        _check(len(self.clip_planes) <= MAX_CLIP_PLANES, f"at most {MAX_CLIP_PLANES} clip planes", "/clip_planes")
        for i, p in enumerate(self.clip_planes):
            _check(len(p) == 4 and all(_finite(c) for c in p) and any(c != 0 for c in p[:3]),
                   "a clip plane is [nx, ny, nz, d] with a non-zero normal", f"/clip_planes/{i}")
        if self.crop is not None:
            lo, hi = self.crop
            _check(len(lo) == 3 and len(hi) == 3 and all(0.0 <= a < b <= 1.0 for a, b in zip(lo, hi)),
                   "render.crop needs 0 <= min < max <= 1 per axis", "/crop")
        _check(_finite(self.interactive.scale) and 0.05 <= self.interactive.scale <= 1.0,
               "render.interactive.scale must be in [0.05, 1]", "/interactive/scale")
        _check(_finite(self.interactive.step) and 0.0 < self.interactive.step <= 64.0,
               "render.interactive.step must be in (0, 64]", "/interactive/step")
        _check(_finite(self.interactive.adaptive_error) and 0.0 <= self.interactive.adaptive_error <= 1.0,
               "render.interactive.adaptive_error must be in [0, 1]", "/interactive/adaptive_error")
        _check(len(self.background) == 4 and all(_finite(c) and 0 <= c <= 1 for c in self.background),
               "render.background is RGBA in [0, 1]", "/background")
        features = getattr(_TABLE[self.renderer], "features", ())
        _check(_finite(self.adaptive_error) and 0.0 <= self.adaptive_error <= 1.0,
               "render.adaptive_error must be in [0, 1] (0: fixed step)", "/adaptive_error")
        for name, on in (("preintegrated", self.preintegrated), ("adaptive", self.adaptive_error > 0)):
            path = "/preintegrated" if name == "preintegrated" else "/adaptive_error"
            _check(not on or name in features, f"renderer {self.renderer!r} has no {name} sampling", path)
            _check(not on or self.compositing in INTEGRAL_FORMS,
                   f"{name} sampling needs compositing {INTEGRAL_FORMS}, not {self.compositing!r}", path)
        _check(self.output in OUTPUTS, f"render.output must be one of {OUTPUTS}", "/output")
        _slice_errors(parse_window, self.window, "/window")
        _check(self.output == "color" or self.compositing not in ("mip", "minip", "average"),
               f"render.output {self.output!r} needs a compositing form that lights samples "
               f"(not {self.compositing!r})", "/output")

    @classmethod
    def from_json(cls, obj: dict) -> "RenderOptions":
        known = {f.name for f in fields(cls)}
        for k in obj:
            _check(k in known, f"unknown render option {k!r}", f"/{k}")
        kw = dict(obj)
        if "interactive" in kw:
            kw["interactive"] = _sub(Interactive, kw["interactive"], "/interactive")
        if "material" in kw:
            kw["material"] = _sub(Material, kw["material"], "/material")
        if "illumination" in kw:
            kw["illumination"] = _illumination(kw["illumination"], Illumination.from_json)
            _lit_model_turns_shading_on(obj, kw)
        if "clip_planes" in kw:
            kw["clip_planes"] = tuple(tuple(float(c) for c in p) for p in kw["clip_planes"])
        if "slice" in kw:
            kw["slice"] = _slice_errors(SliceOptions.from_json, kw["slice"], "/slice")
        if "window" in kw:
            kw["window"] = _slice_errors(parse_window, kw["window"], "/window")
        if kw.get("crop") is not None:
            c = kw["crop"]
            _check(isinstance(c, dict) and set(c) == {"min", "max"}, "render.crop is {min, max}", "/crop")
            kw["crop"] = (tuple(map(float, c["min"])), tuple(map(float, c["max"])))
        if "background" in kw:
            kw["background"] = tuple(float(c) for c in kw["background"])
        for name, typ in (("step", float), ("ert", float), ("seed", int), ("adaptive_error", float)):
            if name in kw:
                try:
                    kw[name] = typ(kw[name])
                except (TypeError, ValueError):
                    raise OptionsError(f"render.{name} must be a number", f"/{name}") from None
        for name in ("shading", "jitter", "skip_empty", "preintegrated"):
            if name in kw:
                _check(isinstance(kw[name], bool), f"render.{name} must be true or false", f"/{name}")
        return cls(**kw)

    def to_json(self) -> dict:
        d = asdict(self)
        d["clip_planes"] = [list(p) for p in self.clip_planes]
        d["crop"] = None if self.crop is None else {"min": list(self.crop[0]), "max": list(self.crop[1])}
        d["background"] = list(self.background)
        d["slice"] = self.slice.to_json()
        d["window"] = window_json(self.window)
        return d

    def merged(self, obj: dict) -> "RenderOptions":
        """A copy with the given JSON fields replaced; nested objects merge one level deep."""
        base = self.to_json()
        for k, v in obj.items():
            if k in ("interactive", "material", "slice") and isinstance(v, dict) and isinstance(base.get(k), dict):
                base[k] = {**base[k], **v}
            elif k == "illumination":
                base[k] = _illumination(v, self.illumination.merged).to_json()
            else:
                base[k] = v
        _lit_model_turns_shading_on(obj, base)
        return RenderOptions.from_json(base)

    def for_quality(self, interactive: bool) -> "RenderOptions":
        """The options actually used for one frame: interactive frames take the coarser step."""
        if not interactive:
            return self
        adaptive = self.adaptive_error
        if self.compositing in INTEGRAL_FORMS and "adaptive" in getattr(_TABLE[self.renderer], "features", ()):
            adaptive = max(adaptive, self.interactive.adaptive_error)
        return replace(self, step=max(self.step, self.interactive.step), adaptive_error=adaptive)


def _slice_errors(parse, obj, path: str):
    try:
        return obj if isinstance(obj, SliceOptions) else parse(obj)
    except SliceOptionsError as e:
        raise OptionsError(str(e), f"{path}{e.path}") from None


def _illumination(obj, parse) -> Illumination:
    try:
        return obj if isinstance(obj, Illumination) else parse(obj)
    except IlluminationError as e:
        raise OptionsError(str(e), f"/illumination{e.path}") from None


def _lit_model_turns_shading_on(given: dict, kw: dict) -> None:
    """Choosing a lit model without saying ``shading`` turns shading on: a model that shows nothing
    until a second switch is flipped would look broken. An explicit ``shading`` wins."""
    ill = given.get("illumination")
    if "shading" not in given and isinstance(ill, dict) and ill.get("model", "none") != "none":
        kw["shading"] = True


def _sub(cls, obj, path):
    if not isinstance(obj, dict):
        raise OptionsError(f"render{path.replace('/', '.')} must be an object", path)
    known = {f.name for f in fields(cls)}
    for k in obj:
        _check(k in known, f"unknown option {k!r}", f"{path}/{k}")
    try:
        return cls(**{k: float(v) for k, v in obj.items()})
    except (TypeError, ValueError):
        raise OptionsError(f"render{path.replace('/', '.')} values must be numbers", path) from None


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _check(cond: bool, message: str, path: str) -> None:
    if not cond:
        raise OptionsError(message, path)
