"""Scene lights in world space, as the shaders and the float64 reference both consume them.

Camera space is x right, y up, −z forward with the origin at the eye (the contract's
convention), so a camera-space light follows the camera. A directional light's
``direction`` is the way its light travels; shading wants the unit vector towards the
light, L = −direction. Point lights have no distance falloff (L = normalize(p_light − p)).
"""

from __future__ import annotations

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
    out = []
    for light in lights:
        radiance = tuple(float(c) * float(light.intensity) for c in light.color)
        if light.type == "point":
            p = np.asarray(light.position, dtype=np.float64)
            if light.space == "camera":
                p = eye + p[0] * right + p[1] * up - p[2] * fwd
            out.append(WorldLight(True, tuple(float(c) for c in p), radiance))  # type: ignore[arg-type]
        else:
            d = np.asarray(light.direction, dtype=np.float64)
            if light.space == "camera":
                d = d[0] * right + d[1] * up - d[2] * fwd
            towards = -d / np.linalg.norm(d)
            out.append(WorldLight(False, tuple(float(c) for c in towards), radiance))  # type: ignore[arg-type]
    return tuple(out)
