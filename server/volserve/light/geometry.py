"""Where the light cache lives: its grid over the volume's box, and lights as the cache builds see them.

The cache has ``cells`` per axis tiling the volume's box (the box spans the voxel centres,
``extent = (dims − 1) · spacing``, centred on the origin of the volume frame the shaders work
in). The extinction volume and its SAT hold one value per cell; the AO and shadow caches
hold one value per cell *corner*, ``cells + 1`` points per axis: corner ``i`` is SAT index
``i``, so a cube shell ``[i − r, i + r)`` of cells is symmetric about its point, and the
caches reach the box faces exactly (a lit face has optical depth 0 there, not half a cell's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .options import MAX_CACHE_CELLS


@dataclass(frozen=True)
class CacheGrid:
    cells: tuple[int, int, int]             # (x, y, z)
    extent: tuple[float, float, float]      # the box's size, world units (volume frame)

    @property
    def points(self) -> tuple[int, int, int]:
        """Cache points per axis: the cell corners."""
        return tuple(n + 1 for n in self.cells)  # type: ignore[return-value]

    @property
    def lo(self) -> np.ndarray:
        return -0.5 * np.asarray(self.extent, dtype=np.float64)

    @property
    def cell(self) -> np.ndarray:
        """Cell size per axis, world units."""
        return np.asarray(self.extent, dtype=np.float64) / np.asarray(self.cells, dtype=np.float64)

    @property
    def unit(self) -> float:
        """The length that ``samples_per_unit`` counts in: the box's longest edge (thesis Table 4.3)."""
        return float(max(self.extent))

    def point_positions(self, index: np.ndarray) -> np.ndarray:
        """World positions of cache points ``index[..., (x, y, z)]``."""
        return self.lo + np.asarray(index, dtype=np.float64) * self.cell

    def texture_mapping(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(scale, offset) with cache texture coordinate = p · scale + offset: point i at texel centre i."""
        pts = np.asarray(self.points, dtype=np.float64)
        scale = 1.0 / (self.cell * pts)
        offset = (-self.lo / self.cell + 0.5) / pts
        return tuple(map(float, scale)), tuple(map(float, offset))


def cache_grid(dims: tuple[int, int, int], spacing: tuple[float, float, float], cache_scale: float) -> CacheGrid:
    """``round((N − 1) · cache_scale)`` cells per axis (at least 1, at most MAX_CACHE_CELLS)."""
    cells = tuple(int(min(MAX_CACHE_CELLS, max(1, round((n - 1) * cache_scale)))) for n in dims)
    extent = tuple(float((n - 1) * s) for n, s in zip(dims, spacing))
    return CacheGrid(cells, extent)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Cut:
    """What the scene cuts away — ``render.crop`` and ``render.clip_planes`` — in the volume frame.

    Cut-away material is not there for the light either: it casts no shadow and occludes no
    ambient light (a key of the extinction volume and the shadow rays, so a crop or clip edit
    rebuilds the light cache and nothing else). ``lo``/``hi``: the kept box (world units);
    ``planes``: (n, d) with n·p + d ≥ 0 kept, as the ray caster clips (include/rays.glsl).
    """

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    planes: tuple[tuple[float, float, float, float], ...] = ()

    def inside(self, p: np.ndarray) -> np.ndarray:
        """Kept or not, at points p (..., 3) of the volume frame (the dense reference's exact cut)."""
        p = np.asarray(p, dtype=np.float64)
        keep = np.all((p >= np.asarray(self.lo) - 1e-9) & (p <= np.asarray(self.hi) + 1e-9), axis=-1)
        for *n, d in self.planes:
            keep &= p @ np.asarray(n, dtype=np.float64) + d >= 0.0
        return keep

    def interval(self, x: np.ndarray, l: np.ndarray, D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(t0, t1): the part of each path x + t l, 0 <= t <= D, in the kept region (convex: one
        interval; empty where t1 <= t0). Twin of include/light_cut.glsl."""
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / np.where(np.abs(l) < 1e-30, 1e-30, l)
            a, b = (np.asarray(self.lo) - x) * inv, (np.asarray(self.hi) - x) * inv
        t0 = np.maximum(0.0, np.minimum(a, b).max(axis=-1))
        t1 = np.minimum(D, np.maximum(a, b).min(axis=-1))
        for *n, d in self.planes:
            n = np.asarray(n, dtype=np.float64)
            nd, no = l @ n, x @ n + d
            par = np.abs(nd) < 1e-30
            with np.errstate(divide="ignore", invalid="ignore"):
                hit = -no / np.where(par, 1.0, nd)
            t1 = np.where(par & (no < 0), -1.0, t1)
            t0 = np.where(~par & (nd > 0), np.maximum(t0, hit), t0)
            t1 = np.where(~par & (nd < 0), np.minimum(t1, hit), t1)
        return t0, t1

    def coverage(self, grid: CacheGrid) -> np.ndarray:
        """The kept fraction of each cache cell, (cz, cy, cx) float32.

        Exact for the box (the product of per-axis overlaps); for a plane, the fraction of the
        cell's width along the normal that lies on the kept side (exact for a plane parallel
        to a face, a smooth approximation otherwise, good to the cache's own resolution).
        """
        cells = np.asarray(grid.cells)
        lo_c, cell = grid.lo, grid.cell
        axes = []
        for a in range(3):
            e0 = lo_c[a] + np.arange(cells[a]) * cell[a]
            overlap = np.clip(np.minimum(e0 + cell[a], self.hi[a]) - np.maximum(e0, self.lo[a]), 0.0, None)
            axes.append(overlap / cell[a])
        frac = axes[2][:, None, None] * axes[1][None, :, None] * axes[0][None, None, :]
        if self.planes:
            cz, cy, cx = (lo_c[a] + (np.arange(cells[a]) + 0.5) * cell[a] for a in (2, 1, 0))
            for *n, d in self.planes:
                n = np.asarray(n, dtype=np.float64)
                signed = (cz[:, None, None] * n[2] + cy[None, :, None] * n[1] + cx[None, None, :] * n[0] + d)
                width = float(np.abs(n) @ cell)        # the cell's extent along n
                frac = frac * np.clip(signed / width + 0.5, 0.0, 1.0)
        return frac.astype(np.float32)


def scene_cut(opts, volume, rotation: np.ndarray) -> Cut | None:
    """The scene's :class:`Cut` (``rotation`` = Rᵀ into the volume frame), None when nothing is cut."""
    from ..render.geometry import box_bounds, unit_plane
    if opts.crop is None and not opts.clip_planes:
        return None
    lo, hi = box_bounds(volume.extent, opts.crop)
    r = np.asarray(rotation, dtype=np.float64)
    # Unit normals (render/geometry.py unit_plane): a cell's width along n is then never 0.
    planes = [unit_plane(r @ np.asarray(p[:3], dtype=np.float64), p[3]) for p in opts.clip_planes]
    return Cut(tuple(map(float, lo)), tuple(map(float, hi)), tuple(planes))  # type: ignore[arg-type]


@dataclass(frozen=True)
class LightGeometry:
    """A light as a shadow cache sees it, in the volume frame: the key of its cache (light/nodes.py).

    The key is the geometry itself, not the light's version: a volume-fixed light keeps it while
    the camera orbits (nothing to rebuild), a camera-fixed one gets a new one whenever it moves
    relative to the volume (thesis Algorithm 4, line 16), and editing one light changes only its own.

    ``kind``: "directional" (``vector`` = unit vector towards the light), "point" (``vector`` =
    position; spots are point-like here, their beam is a shading factor) or "area" (``vector`` =
    centre, ``edge_u``/``edge_v`` the rectangle's edges). ``tan_cone``: tangent of the soft-shadow
    cone's half aperture (0 for shadow rays).
    """

    kind: str
    vector: tuple[float, float, float]
    tan_cone: float = 0.0
    edge_u: tuple[float, float, float] = (0.0, 0.0, 0.0)
    edge_v: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def area_radius(self) -> float:
        """Radius of the circle around an area light's rectangle (0 for other kinds)."""
        if self.kind != "area":
            return 0.0
        u, v = np.asarray(self.edge_u), np.asarray(self.edge_v)
        return 0.5 * float(max(np.linalg.norm(u + v), np.linalg.norm(u - v)))

    def ray_targets(self) -> np.ndarray:
        """Points shadow rays aim at: the position, or an area light's 2 x 2 stratum centres."""
        c = np.asarray(self.vector, dtype=np.float64)
        if self.kind != "area":
            return c[None, :]
        u, v = np.asarray(self.edge_u), np.asarray(self.edge_v)
        return np.array([c + a * u + b * v for a in (-0.25, 0.25) for b in (-0.25, 0.25)])


def light_geometry(light, rotation: np.ndarray, *, cone: bool) -> LightGeometry:
    """A :class:`~volserve.render.lighting.WorldLight` in the volume frame (``rotation`` = Rᵀ)."""
    r = np.asarray(rotation, dtype=np.float64)

    def frame(v) -> tuple[float, float, float]:
        return tuple(float(c) for c in r @ np.asarray(v, dtype=np.float64))  # type: ignore[return-value]

    tan_cone = math.tan(math.radians(light.cone_angle)) if cone else 0.0
    if not light.point:
        return LightGeometry("directional", frame(light.vector), tan_cone)
    if light.kind == "area":
        return LightGeometry("area", frame(light.vector), tan_cone, frame(light.edge_u), frame(light.edge_v))
    return LightGeometry("point", frame(light.vector), tan_cone)
