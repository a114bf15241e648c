"""Scene lights in world space, as the shaders and the float64 reference both consume them.

Camera space is x right, y up, −z forward with the origin at the eye (the contract's
convention), so a camera-space light follows the camera. A directional light's
``direction`` is the way its light travels; shading wants the unit vector towards the
light, L = −direction. Point lights have no distance falloff (L = normalize(p_light − p)).
Spot and area lights are point-like (``point`` is true, ``vector`` their position) with a
factor: the spot's beam (smoothstep from its edge inwards) and the area light's emitter
cosine |n_area · L| (light/plan.py sends them to include/light.glsl).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Iterable

import numpy as np

if TYPE_CHECKING:
    from .camera import Camera
    from .scene import Light


@dataclass(frozen=True)
class WorldLight:
    """``vector``: unit direction towards the light (directional) or world position (point)."""

    point: bool
    vector: tuple[float, float, float]
    radiance: tuple[float, float, float]   # colour × intensity
    kind: str = ""                          # the scene light's type ("" for lights made by hand)
    beam: tuple[float, float, float] | None = None       # spot: unit direction the light travels
    cos_outer: float = -1.0                 # spot: cos(spot_angle)
    cos_inner: float = -1.0                 # spot: cos(spot_angle · (1 − spot_falloff))
    edge_u: tuple[float, float, float] | None = None     # area: the rectangle's edges
    edge_v: tuple[float, float, float] | None = None
    shadows: bool = False
    cone_angle: float = 0.0                 # degrees, half aperture

    @property
    def vec4(self) -> tuple[float, float, float, float]:
        """The shader's encoding: w = 1 for a point light's position, 0 for a direction."""
        return (*self.vector, 1.0 if self.point else 0.0)


def camera_frame(camera: "Camera") -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(eye, right, up, forward), unit vectors, as :meth:`Camera.basis` orients them."""
    eye = np.asarray(camera.position, dtype=np.float64)
    fwd = np.asarray(camera.target, dtype=np.float64) - eye
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, np.asarray(camera.up, dtype=np.float64))
    right /= np.linalg.norm(right)
    return eye, right, np.cross(right, fwd), fwd


def world_lights(lights: Iterable["Light"], camera: "Camera") -> tuple[WorldLight, ...]:
    eye, right, up, fwd = camera_frame(camera)

    def vec(v, camera_space: bool) -> np.ndarray:
        v = np.asarray(v, dtype=np.float64)
        return v[0] * right + v[1] * up - v[2] * fwd if camera_space else v

    def t(v) -> tuple[float, float, float]:
        return tuple(float(c) for c in v)  # type: ignore[return-value]

    out = []
    for light in lights:
        radiance = tuple(float(c) * float(light.intensity) for c in light.color)
        cam = light.space == "camera"
        common = {"kind": light.type, "shadows": bool(getattr(light, "shadows", False)),
                  "cone_angle": float(getattr(light, "cone_angle", 0.0))}
        if light.type == "directional":
            d = vec(light.direction, cam)
            out.append(WorldLight(False, t(-d / np.linalg.norm(d)), radiance, **common))  # type: ignore[arg-type]
            continue
        p = np.asarray(light.position, dtype=np.float64)
        if cam:
            p = eye + vec(p, True)
        extra: dict = {}
        if light.type == "spot":
            d = vec(light.direction, cam)
            outer = math.radians(float(light.spot_angle))
            extra = {"beam": t(d / np.linalg.norm(d)), "cos_outer": math.cos(outer),
                     "cos_inner": math.cos(outer * (1.0 - float(light.spot_falloff)))}
        elif light.type == "area":
            extra = {"edge_u": t(vec(light.edge_u, cam)), "edge_v": t(vec(light.edge_v, cam))}
        out.append(WorldLight(True, t(p), radiance, **common, **extra))  # type: ignore[arg-type]
    return tuple(out)
