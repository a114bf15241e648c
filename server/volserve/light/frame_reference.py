"""The lit models' shading in the float64 frame reference: thesis Eq. 4.8 with every term dense.

``render/reference.py`` shades each ray sample by Blinn–Phong over the lights (``_shade``);
for a scene whose model needs more than that it asks :func:`frame_terms` for a
:class:`LitTerms` and multiplies in, at every sample that can still be seen, the factors the
product's shader (``include/shading.glsl`` + ``include/light.glsl``) applies — each evaluated
densely by :class:`~volserve.light.reference.DenseLight` (TF exact at the trilinear field, no
τ volume, no SAT, no cache grid, no filtering of cache points):

* the ambient term k_a·C is scaled by the AO factor exp(−AO depth) (Eq. 4.4 normalised,
  sampled-sphere AO out to ``ao.radius`` voxels; model ``extinction`` with ``ao.enabled``),
  or with ``bleeding`` per channel by exp(−depth of τ(1 − C)) (Eq. 4.5 with the TF colour as
  albedo, light/ambient.py: the product's documented deviation from the printed Eq. 4.5);
* light i's radiance is scaled by its factor f_i = spot · area · shadow, in diffuse and
  specular alike: spot = smoothstep(cos outer, cos inner, −L·beam), area = |n_area·L|,
  shadow = exp(−depth) of a dense shadow ray (``phong_shadows``; an area light's four
  stratum rays averaged in transmittance) or of the dense cone (``extinction``, Eq. 4.7 with
  w = 1/W_q), for lights with ``shadows`` (the first MAX_SHADOWED_LIGHTS of them);
* where the field has no gradient (|∇| < 1e-8) model ``extinction`` lights the medium
  isotropically: C·(k_a·A + k_d Σ c_i f_i), no normal, no highlight (LIGHT_MEDIUM); the other
  models leave such samples unlit, as the shader does.

So C_i = C·(k_a·A + k_d Σ_l c_l f_l |n·L_l|) + k_s Σ_l c_l f_l |n·H_l|^shininess (Eq. 4.8's
I_{A,L}·e^{−w Σ Δt τ}·k·C_RGB, with k the Blinn–Phong factor; the specular term is the product's
addition, attenuated by the same shadow). Where the thesis and the shader differ, this follows
the shader's documented model: the AO exponent is normalised by 4π (light/ambient.py), the cone
is integrated as optical depth (light/shadows.py), bleeding absorbs τ(1 − C).

The terms are only evaluated at samples whose transmittance bound exp(−depth before) exceeds
:data:`LIVE_TRANSMITTANCE` (an upper bound for every compositing form): hidden samples change a
pixel by less than that times its brightest colour.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..render.scene import MAX_SHADOWED_LIGHTS
from .geometry import LightGeometry, light_geometry, scene_cut
from .reference import DenseLight

#: Samples behind less than this transmittance are not lit (their weight is below it).
LIVE_TRANSMITTANCE = 1e-5


@dataclass
class _LightTerm:
    shadow: LightGeometry | None          # None: no shadow
    beam: np.ndarray | None = None        # spot: unit direction the light travels (volume frame)
    cos_outer: float = -1.0
    cos_inner: float = -1.0
    area_normal: np.ndarray | None = None


class LitTerms:
    """A scene's lighting factors at ray samples, evaluated densely (volume frame positions).

    ``lights`` are the scene's :class:`~volserve.render.lighting.WorldLight`; ``rot_t`` = Rᵀ maps
    them into the volume frame (as light/plan.py does; the identity for lights already there).
    ``directions`` (AO), ``disk`` (cone cross-section points) and ``step`` (path step, voxels
    of D0) set the dense integrals' resolution.
    """

    def __init__(self, scene, volume, lights, rot_t: np.ndarray | None = None, *, directions: int = 256, disk: int = 64,
                 step: float = 0.25, medium: bool | None = None) -> None:
        opts = scene.render
        model, ill = opts.lighting, opts.illumination
        self.model = model
        #: Isotropic light in gradient-free media (model extinction; ``medium`` overrides, for error studies).
        self.medium = model == "extinction" if medium is None else bool(medium)
        rt = np.eye(3) if rot_t is None else np.asarray(rot_t, dtype=np.float64)
        self.dense = DenseLight(volume, scene.tf, scene_cut(opts, volume, rt))
        self.step = step * self.dense.d0
        self.directions, self.disk = int(directions), int(disk)
        self.ambient = None
        if model == "extinction" and ill.ao.enabled:
            self.ambient = "bleeding" if ill.bleeding else "ao"
        self.ao_radius = float(ill.ao.radius) * self.dense.d0
        rt = np.eye(3) if rot_t is None else np.asarray(rot_t, dtype=np.float64)
        shadowing = model in ("phong_shadows", "extinction")
        self.lights: list[_LightTerm] = []
        shadowed = 0
        for lt in lights:
            geom = None
            if shadowing and lt.shadows and shadowed < MAX_SHADOWED_LIGHTS:
                geom = light_geometry(lt, rt, cone=model == "extinction")
                shadowed += 1
            term = _LightTerm(geom)
            if lt.kind == "spot":
                term.beam = rt @ np.asarray(lt.beam, dtype=np.float64)
                term.cos_outer = float(lt.cos_outer)
                term.cos_inner = float(max(lt.cos_inner, lt.cos_outer + 1e-6))
            elif lt.kind == "area":
                nrm = np.cross(rt @ np.asarray(lt.edge_u), rt @ np.asarray(lt.edge_v))
                term.area_normal = nrm / np.linalg.norm(nrm)
            self.lights.append(term)

    # -- the terms at points (N, 3) ---------------------------------------------------------
    def ambient_factor(self, x: np.ndarray) -> np.ndarray:
        """(N, 3): the factor of k_a·C per channel."""
        if self.ambient is None:
            return np.ones((len(x), 3))
        channel = "absorbed" if self.ambient == "bleeding" else "tau"
        d = self.dense.ao_depth(x, self.ao_radius, directions=self.directions, step=self.step, channel=channel)
        return np.exp(-d) if d.ndim == 2 else np.repeat(np.exp(-d)[:, None], 3, axis=1)

    def shadow_factor(self, i: int, x: np.ndarray) -> np.ndarray:
        geom = self.lights[i].shadow
        if geom is None:
            return np.ones(len(x))
        if self.model == "extinction":
            return np.exp(-self.dense.cone_depth(x, geom, step=self.step, disk=self.disk))
        return np.exp(-self.dense.shadow_ray_depth(x, geom, step=self.step))

    def light_factor(self, i: int, x: np.ndarray, L: np.ndarray) -> np.ndarray:
        """f_i = spot · area · shadow at points x with L the unit vectors towards light i."""
        t = self.lights[i]
        f = self.shadow_factor(i, x)
        if t.beam is not None:
            f = f * _smoothstep(t.cos_outer, t.cos_inner, -(L @ t.beam))
        if t.area_normal is not None:
            f = f * np.abs(L @ t.area_normal)
        return f

    @property
    def trivial(self) -> bool:
        """No factor differs from 1 (plain Phong over point-like and directional lights)."""
        return self.ambient is None and not self.medium and all(t.shadow is None and t.beam is None and t.area_normal is None
                                            for t in self.lights)


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def frame_terms(scene, volume, lights, rot_t: np.ndarray | None = None, **resolution) -> LitTerms | None:
    """The :class:`LitTerms` of a scene, or None where plain Phong is the whole model."""
    if not scene.render.shading or scene.render.lighting == "none":
        return None
    terms = LitTerms(scene, volume, lights, rot_t, **resolution)
    return None if terms.trivial else terms


def light_vectors(lights, p: np.ndarray) -> list[np.ndarray]:
    """Unit vectors from points p (..., 3) towards each light (lights and points in one frame)."""
    out = []
    for lt in lights:
        if lt.point:
            to = np.asarray(lt.vector)[None, :] - p
            out.append(to / np.maximum(np.linalg.norm(to, axis=-1, keepdims=True), 1e-300))
        else:
            out.append(np.broadcast_to(np.asarray(lt.vector, dtype=np.float64), p.shape))
    return out


def lit_factors(terms: LitTerms, lights, p: np.ndarray, live: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ambient factor (..., 3), light factors (..., n_lights)) at ray samples p (..., 3); 1 where not ``live``."""
    shape = p.shape[:-1]
    amb = np.ones(shape + (3,))
    fac = np.ones(shape + (len(lights),))
    x = p[live]
    if len(x):
        amb[live] = terms.ambient_factor(x)
        for i, L in enumerate(light_vectors(lights, x)):
            fac[live, i] = terms.light_factor(i, x, L)
    return amb, fac
