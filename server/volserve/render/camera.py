"""Camera model and primary-ray generation shared by the GL renderers and the float64 reference."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

Projection = Literal["perspective", "orthographic"]


class CameraError(ValueError):
    """A camera that cannot produce rays (degenerate vectors, bad angles)."""

    def __init__(self, message: str, path: str = "") -> None:
        super().__init__(message)
        self.path = path


@dataclass(frozen=True)
class Camera:
    """A look-at camera in world space (the volume's physical space, centred on the volume).

    ``fov`` is the vertical field of view in degrees (perspective); ``height`` is the
    visible world height (orthographic).
    """

    position: tuple[float, float, float] = (0.0, 0.0, 3.0)
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    projection: Projection = "perspective"
    fov: float = 30.0
    height: float = 2.0

    def __post_init__(self) -> None:
        for name in ("position", "target", "up"):
            v = getattr(self, name)
            if len(v) != 3 or not all(math.isfinite(float(c)) for c in v):
                raise CameraError(f"camera.{name} must be three finite numbers", f"/{name}")
            object.__setattr__(self, name, tuple(float(c) for c in v))
        if self.projection not in ("perspective", "orthographic"):
            raise CameraError(f"camera.projection must be perspective or orthographic, got {self.projection!r}",
                              "/projection")
        if not (0.0 < float(self.fov) < 180.0):
            raise CameraError("camera.fov must be in (0, 180) degrees", "/fov")
        if not (float(self.height) > 0.0 and math.isfinite(float(self.height))):
            raise CameraError("camera.height must be a positive number", "/height")
        fwd = np.subtract(self.target, self.position)
        if np.linalg.norm(fwd) < 1e-12:
            raise CameraError("camera.position and camera.target coincide", "/target")
        if np.linalg.norm(np.cross(fwd, self.up)) < 1e-12 * np.linalg.norm(fwd) * max(np.linalg.norm(self.up), 1e-300):
            raise CameraError("camera.up is parallel to the view direction (or zero)", "/up")

    # -- JSON -------------------------------------------------------------------------
    @classmethod
    def from_json(cls, obj: dict) -> "Camera":
        known = {"position", "target", "up", "projection", "fov", "height"}
        extra = set(obj) - known
        if extra:
            raise CameraError(f"unknown camera field {sorted(extra)[0]!r}", f"/{sorted(extra)[0]}")
        return cls(**obj)

    def to_json(self) -> dict:
        return {"position": list(self.position), "target": list(self.target), "up": list(self.up),
                "projection": self.projection, "fov": self.fov, "height": self.height}

    def merged(self, obj: dict) -> "Camera":
        """A copy with the given JSON fields replaced (partial scene.update)."""
        return Camera.from_json({**self.to_json(), **obj})

    # -- geometry ---------------------------------------------------------------------
    def basis(self, aspect: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(eye, forward, right_scaled, up_scaled) such that the ray through NDC (x, y) is

        perspective: origin = eye, dir = forward + x·right_scaled + y·up_scaled;
        orthographic: origin = eye + x·right_scaled + y·up_scaled, dir = forward.
        """
        eye = np.asarray(self.position, dtype=np.float64)
        fwd = np.asarray(self.target, dtype=np.float64) - eye
        fwd /= np.linalg.norm(fwd)
        right = np.cross(fwd, np.asarray(self.up, dtype=np.float64))
        right /= np.linalg.norm(right)
        up = np.cross(right, fwd)
        if self.projection == "perspective":
            half_h = math.tan(math.radians(self.fov) * 0.5)
        else:
            half_h = self.height * 0.5
        return eye, fwd, right * half_h * aspect, up * half_h

    def rays(self, width: int, height: int, pixels: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Primary rays (origins, unit directions), float64, for pixel centres.

        ``pixels`` is an (N, 2) int array of (column, row) with row 0 at the top; default all
        pixels in row-major order. Matches ``raycast.frag`` exactly.
        """
        if pixels is None:
            rows, cols = np.mgrid[0:height, 0:width]
            pixels = np.stack([cols.ravel(), rows.ravel()], axis=1)
        px = pixels[:, 0].astype(np.float64)
        py = pixels[:, 1].astype(np.float64)
        ndc_x = 2.0 * (px + 0.5) / width - 1.0
        ndc_y = 1.0 - 2.0 * (py + 0.5) / height
        eye, fwd, rs, us = self.basis(width / height)
        offs = ndc_x[:, None] * rs[None, :] + ndc_y[:, None] * us[None, :]
        if self.projection == "perspective":
            d = fwd[None, :] + offs
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            o = np.broadcast_to(eye, d.shape).copy()
        else:
            o = eye[None, :] + offs
            d = np.broadcast_to(fwd, o.shape).copy()
        return o, d

    def orbit(self, azimuth_deg: float, elevation_deg: float = 0.0) -> "Camera":
        """The camera turned about its target (turntable around ``up``, then tilted)."""
        eye = np.asarray(self.position) - np.asarray(self.target)
        up = np.asarray(self.up, dtype=np.float64)
        up /= np.linalg.norm(up)
        eye = _rotate(eye, up, math.radians(azimuth_deg))
        right = np.cross(eye, up)
        if np.linalg.norm(right) > 1e-12:
            eye = _rotate(eye, right / np.linalg.norm(right), math.radians(elevation_deg))
        return replace(self, position=tuple(np.asarray(self.target) + eye))


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation of v about a unit axis."""
    c, s = math.cos(angle), math.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * np.dot(axis, v) * (1 - c)


def framing_camera(extent: np.ndarray, projection: Projection = "perspective", fov: float = 30.0,
                   direction: tuple[float, float, float] = (0.4, 0.3, 1.0)) -> Camera:
    """A camera that fits a centred box of the given physical extent in view."""
    radius = 0.5 * float(np.linalg.norm(extent))
    d = np.asarray(direction, dtype=np.float64)
    d /= np.linalg.norm(d)
    dist = radius / math.sin(math.radians(fov) * 0.5) * 1.05
    return Camera(position=tuple(d * dist), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0),
                  projection=projection, fov=fov, height=2.1 * radius)


# -- patient-space views (issue 11 item 4) ----------------------------------------------------------

#: World space is LPS (volume/model.py) centred on the volume. Each standard view: where the camera
#: sits as seen from the target, and the camera's up. Axial views have anterior up; the inferior
#: view is the radiological one (the patient's left on the right of the image).
STANDARD_VIEWS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "anterior": ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    "posterior": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "left": ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "right": ((-1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "superior": ((0.0, 0.0, 1.0), (0.0, -1.0, 0.0)),
    "inferior": ((0.0, 0.0, -1.0), (0.0, -1.0, 0.0)),
}
#: A new scene's view: from the front, 30° towards the patient's left and 20° from above.
DEFAULT_VIEW = (math.sin(math.radians(30)) * math.cos(math.radians(20)),
                -math.cos(math.radians(30)) * math.cos(math.radians(20)), math.sin(math.radians(20)))
#: The volume's box fills this part of the smaller view dimension.
FILL = 0.8


def box_world_corners(extent, direction=None) -> np.ndarray:
    """The eight corners (8, 3) of the box spanned by the voxel centres, in world space."""
    half = 0.5 * np.asarray(extent, dtype=np.float64)
    bits = (np.arange(8)[:, None] >> np.arange(3)[None, :]) & 1
    corners = np.where(bits == 1, half[None, :], -half[None, :])
    rot = np.eye(3) if direction is None else np.asarray(direction, dtype=np.float64)
    return corners @ rot.T


def view_camera(extent, direction=None, view: str | tuple = "default", projection: Projection = "perspective",
                fov: float = 30.0, fill: float = FILL, up=None) -> Camera:
    """A camera on the volume's centre from a standard view (or a world direction), placed so the
    box's projection spans ``fill`` of the view's height and width (for a square view; wider
    or taller views show it at ``fill`` of their smaller side).

    Args:
        extent: the box size along the voxel axes; direction: the volume's LPS direction rows.
        view: a key of :data:`STANDARD_VIEWS`, "default" (:data:`DEFAULT_VIEW`) or a direction
            from the target to the camera; up: the camera's up for a direction (default superior,
            or anterior when the direction is nearly vertical).
    """
    if isinstance(view, str):
        if view == "default":
            where, up0 = DEFAULT_VIEW, (0.0, 0.0, 1.0)
        elif view in STANDARD_VIEWS:
            where, up0 = STANDARD_VIEWS[view]
        else:
            raise CameraError(f"unknown view {view!r}; expected default or one of {sorted(STANDARD_VIEWS)}", "/view")
    else:
        where, up0 = view, (0.0, 0.0, 1.0)
    w = np.asarray(where, dtype=np.float64)
    w /= np.linalg.norm(w)
    u = np.asarray(up if up is not None else up0, dtype=np.float64)
    if up is None and abs(float(w @ u)) > 0.99:
        u = np.array([0.0, -1.0, 0.0])
    right = np.cross(-w, u)
    right /= np.linalg.norm(right)
    u = np.cross(right, -w)
    c = box_world_corners(extent, direction)
    x, y, z = c @ right, c @ u, c @ w          # z: towards the camera
    half = np.maximum(np.abs(x), np.abs(y))
    if projection == "orthographic":
        height = 2.0 * max(float(half.max()), 1e-9) / fill
        dist = float(z.max()) + max(float(np.linalg.norm(extent)), 1e-9)
        return Camera(position=tuple(w * dist), target=(0.0, 0.0, 0.0), up=tuple(u), projection=projection,
                      fov=fov, height=height)
    # Perspective: the span (max - min) of the projected corners, per screen axis, shrinks as the
    # camera backs off; bisect for the distance where the larger span is 2 tan(fov/2) fill.
    t = math.tan(math.radians(fov) * 0.5)

    def span(d: float) -> float:
        return max(float(np.ptp(x / (d - z))), float(np.ptp(y / (d - z))))

    near = float(z.max()) + 1e-9 * max(float(np.linalg.norm(extent)), 1.0)
    lo, hi = near, near + float((half / (t * fill)).max()) + 1.0
    while span(hi) > 2 * t * fill:
        hi = near + 2 * (hi - near)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if span(mid) > 2 * t * fill else (lo, mid)
    dist = hi
    return Camera(position=tuple(w * dist), target=(0.0, 0.0, 0.0), up=tuple(u), projection=projection, fov=fov,
                  height=2.0 * dist * math.tan(math.radians(fov) * 0.5))


def orientation_capabilities() -> dict:
    """``server.hello`` capabilities.orientation: the world convention and the standard views, so
    clients label axes and place cameras without a copy of these tables."""
    return {"space": "LPS", "centered": True,
            "labels": {"x": ["R", "L"], "y": ["A", "P"], "z": ["I", "S"]},   # [negative, positive] end
            "views": {name: {"direction": list(w), "up": list(u)} for name, (w, u) in STANDARD_VIEWS.items()},
            "default_view": list(DEFAULT_VIEW), "fill": FILL,
            # volume.open's orientation: every way to name the voxel axes (one letter per patient axis).
            "axes_codes": axes_codes()}


def axes_codes() -> list[str]:
    """The 48 axis-code triples (e.g. ``RPI``) ``volume.open {orientation}`` accepts, LPS first."""
    from itertools import permutations, product
    out = []
    for perm in permutations(range(3)):
        for signs in product((0, 1), repeat=3):
            out.append("".join(("LR", "PA", "SI")[axis][sign] for axis, sign in zip(perm, signs)))
    return out
