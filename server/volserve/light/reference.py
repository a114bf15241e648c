"""Float64 reference of the illumination models, evaluated densely: no SAT, no cuboids, no cache.

Every approximation of the light cache gets its error figure against these (bench light, tests):

* AO (Eq. 4.4 normalised, light/ambient.py): the mean over ``directions`` Fibonacci-sphere
  directions of the optical depth out to the radius — the sampled-sphere AO of Ruiz/Hernell with
  the exponent of Eq. 4.4; bleeding likewise with τ(1 − C) per channel.
* Hard shadows: dense shadow rays (midpoint rule, fine step) to the light (an area light: the
  mean transmittance of its 2 x 2 stratum rays, as the shadow-ray cache).
* Soft shadows (Eq. 4.7 with w = 1/W_q): the dense cone — ∫₀^D mean_{disk(t)} τ dt with the disk
  of radius t·tan(cone) across the axis sampled by a sunflower pattern; for an area light the
  cone widens to cover its rectangle, as in the cache.

τ is the TF evaluated exactly (render/transfer.py ``exact_classification``) at the trilinear
field; outside the volume's box τ = 0. Positions are in the volume frame (box centred at 0).
"""

from __future__ import annotations

import math

import numpy as np

from ..render.transfer import exact_classification, reference_step
from .extinction import trilinear
from .geometry import Cut, LightGeometry

#: Points x samples per batch (bounds memory at ~ 10 float64 arrays of this size).
_BATCH = 1_500_000


def fibonacci_sphere(n: int) -> np.ndarray:
    """``n`` near-uniform unit vectors (the golden-angle spiral)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def sunflower_disk(n: int) -> np.ndarray:
    """``n`` points of uniform area density in the unit disk, (n, 2)."""
    i = np.arange(n) + 0.5
    r = np.sqrt(i / n)
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1)


class DenseLight:
    """The exact extinction field of a volume and a TF, and the lighting terms integrated densely."""

    def __init__(self, volume, tf, cut: "Cut | None" = None) -> None:
        self.data = np.asarray(volume.data, dtype=np.float64)
        self.spacing = np.asarray(volume.spacing, dtype=np.float64)
        dims = np.asarray(volume.dims, dtype=np.float64)
        self.half_n = (dims - 1.0) / 2.0
        self.hi = self.half_n * self.spacing
        self.lo = -self.hi
        self.d0 = reference_step(volume)
        self.tf = tf
        self.value_range = volume.value_range
        #: the scene's crop and clip planes (light/geometry.py): cut-away material has τ = 0
        self.cut = cut

    def classify(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(straight rgb, τ per D0) at points p (..., 3); τ = 0 outside the box."""
        v = trilinear(self.data, p / self.spacing + self.half_n)
        rgb, tau = exact_classification(self.tf, self.value_range, v)
        inside = np.all((p >= self.lo - 1e-9) & (p <= self.hi + 1e-9), axis=-1)
        if self.cut is not None:
            inside &= self.cut.inside(p)
        return rgb, np.where(inside, tau, 0.0)

    def _exit(self, x: np.ndarray, l: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore"):
            inv = 1.0 / np.where(np.abs(l) < 1e-30, 1e-30, l)
        t = np.maximum((self.lo - x) * inv, (self.hi - x) * inv)
        return np.maximum(0.0, t.min(axis=-1))

    def path_depth(self, x: np.ndarray, l: np.ndarray, length: np.ndarray, step: float,
                   channel: str = "tau") -> np.ndarray:
        """∫₀^length τ(x + t l) dt / D0 by the midpoint rule with segments ≤ ``step`` (world); (N,) or (N, 3)
        for ``channel`` "absorbed" (τ(1 − C) per channel)."""
        n = np.maximum(np.ceil(length / step).astype(np.int64), 1)
        out = np.zeros((len(x), 3) if channel == "absorbed" else len(x))
        order = np.argsort(n)
        start = 0
        while start < len(order):
            end = start + 1
            while end < len(order) and (end - start + 1) * n[order[end]] <= _BATCH:
                end += 1
            sel = order[start:end]
            k = int(n[sel].max())
            seg = length[sel] / n[sel]
            j = np.arange(k)[None, :]
            valid = j < n[sel][:, None]
            t = (j + 0.5) * seg[:, None]
            p = x[sel][:, None, :] + t[..., None] * l[sel][:, None, :]
            rgb, tau = self.classify(p)
            tau = np.where(valid, tau, 0.0)
            if channel == "absorbed":
                out[sel] = (tau[..., None] * (1.0 - rgb)).sum(axis=1) * seg[:, None]
            else:
                out[sel] = tau.sum(axis=1) * seg
            start = end
        return out / self.d0

    # -- the terms ------------------------------------------------------------------------
    def ao_depth(self, points: np.ndarray, radius: float, directions: int = 256, step: float | None = None,
                 channel: str = "tau") -> np.ndarray:
        """Eq. 4.4 normalised: mean over directions of the optical depth out to ``radius`` (world)."""
        step = step or 0.25 * self.d0
        dirs = fibonacci_sphere(directions)
        x = np.repeat(points, len(dirs), axis=0)
        l = np.tile(dirs, (len(points), 1))
        d = self.path_depth(x, l, np.full(len(x), float(radius)), step, channel)
        return d.reshape(len(points), len(dirs), *d.shape[1:]).mean(axis=1)

    def _towards(self, points: np.ndarray, light: LightGeometry, target: np.ndarray | None = None):
        if light.kind == "directional":
            l = np.broadcast_to(np.asarray(light.vector, dtype=np.float64), points.shape).copy()
            return l, self._exit(points, l), np.full(len(points), np.inf)
        tgt = np.asarray(light.vector if target is None else target, dtype=np.float64)
        v = tgt - points
        dist = np.linalg.norm(v, axis=1)
        safe = np.where(dist > 0, dist, 1.0)
        l = v / safe[:, None]
        return l, np.where(dist > 0, np.minimum(dist, self._exit(points, l)), 0.0), dist

    def shadow_ray_depth(self, points: np.ndarray, light: LightGeometry, step: float | None = None) -> np.ndarray:
        step = step or 0.25 * self.d0
        if light.kind != "area":
            l, D, _ = self._towards(points, light)
            return self.path_depth(points, l, D, step)
        trans = np.zeros(len(points))
        for target in light.ray_targets():
            l, D, _ = self._towards(points, light, target)
            trans += np.exp(-self.path_depth(points, l, D, step))
        return -np.log(np.maximum(trans / 4.0, 1e-300))

    def cone_depth(self, points: np.ndarray, light: LightGeometry, step: float | None = None,
                   disk: int = 64) -> np.ndarray:
        """∫₀^D mean over the cone's cross-section of τ, dt / D0 (dense cone)."""
        step = step or 0.25 * self.d0
        l, D, dist = self._towards(points, light)
        tan = np.full(len(points), float(light.tan_cone))
        if light.kind == "area":
            tan = np.maximum(tan, light.area_radius / np.where(dist > 0, dist, 1.0))
        # An orthonormal frame across each axis.
        helper = np.where(np.abs(l[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
        e1 = np.cross(l, helper)
        e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
        e2 = np.cross(l, e1)
        pattern = sunflower_disk(disk)
        total = np.zeros(len(points))
        for (a, b) in pattern:
            # One line per disk point: x + t l + t tan (a e1 + b e2); its τ at axis distance t.
            direction = l + tan[:, None] * (a * e1 + b * e2)
            # path_depth integrates over the line's own length; rescale dt to the axis: the line
            # parameter is t (the axis distance), so use |direction| to convert.
            speed = np.linalg.norm(direction, axis=1)
            total += self.path_depth(points, direction / speed[:, None], D * speed, step * 1.0) / speed
        return total / len(pattern)
