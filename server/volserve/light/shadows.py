"""Shadow caches: per light, the optical depth from each cache point towards the light (thesis 4.2.2, 4.3.3).

**Optical depth, not mean extinction.** The soft-shadow factor is exp(−Σ_j mean_j(τ)·Δt_j/D0)
over the cone's cuboids: each cuboid contributes its mean τ (its SAT sum over its cell count,
the thesis's w_L = 1/W_q normalising the cross-section away) times its length Δt_j along the
cone's axis. A cuboid's mean alone (what published implementations of the paper return) has
no length in it and is not an attenuation. The closed form decides: in a homogeneous medium
every cuboid inside it has mean τ, the lengths add up to the distance d to the lit face, and
the factor is exp(−τd) for every cone angle whose cone stays inside the medium — the same as
a hard shadow ray's. ``cone_angle`` is the cone's *half* aperture.

Cone (model ``extinction``, light_shadow.comp, twin :func:`cone_oracle`): pieces of the axis
grow geometrically (first ``unit / samples_per_unit``, then ×(1 + growth)); see the shader's
contract for how a piece becomes a cuboid. Shadow rays (model ``phong_shadows``,
light_shadow_ray.comp): midpoint samples of the classified volume every ``unit /
samples_per_unit`` at most. Both stop at the light or where the path leaves the box.
"""

from __future__ import annotations

import math

import numpy as np

from .geometry import CacheGrid, Cut, LightGeometry
from .sat import box_sums

#: Cuboids per cone at most (growth 0 at 1000 samples per unit across the diagonal: 1732).
MAX_CUBOIDS = 4096
#: Samples per shadow ray at most (4000 samples per unit across the diagonal: 6928).
MAX_RAY_SAMPLES = 8192


def cone_uniforms(grid: CacheGrid, light: LightGeometry, samples_per_unit: float, growth: float,
                  d0: float) -> dict:
    return {"u_cells": tuple(int(n) for n in grid.cells), "u_lo": tuple(map(float, grid.lo)),
            "u_cell": tuple(map(float, grid.cell)),
            "u_light": (*light.vector, 0.0 if light.kind == "directional" else 1.0),
            "u_tan_cone": float(light.tan_cone), "u_area_radius": float(light.area_radius),
            "u_dt0": grid.unit / float(samples_per_unit), "u_growth": float(growth), "u_inv_d0": 1.0 / d0,
            "u_max_cuboids": MAX_CUBOIDS}


def _exit_distance(grid: CacheGrid, x: np.ndarray, l: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        inv = 1.0 / np.where(np.abs(l) < 1e-30, 1e-30, l)
    lo = grid.lo
    hi = lo + grid.cell * np.asarray(grid.cells)
    t = np.maximum((lo - x) * inv, (hi - x) * inv)
    return np.maximum(0.0, t.min(axis=-1))


def cone_oracle(sat: np.ndarray, grid: CacheGrid, light: LightGeometry, samples_per_unit: float, growth: float,
                d0: float, points: np.ndarray, cut: Cut | None = None) -> np.ndarray:
    """float64 twin of light_shadow.comp: optical depth at cache points ``points`` (N, (x, y, z))."""
    c = np.asarray(points, dtype=np.int64)
    uc = c.astype(np.float64)
    x = grid.point_positions(c)
    tan_cone = np.full(len(c), float(light.tan_cone))
    if light.kind == "directional":
        l = np.broadcast_to(np.asarray(light.vector, dtype=np.float64), x.shape)
        D = _exit_distance(grid, x, l)
    else:
        v = np.asarray(light.vector, dtype=np.float64) - x
        dist = np.linalg.norm(v, axis=1)
        at_light = dist <= 1e-6 * np.linalg.norm(grid.cell)
        l = v / np.where(at_light, 1.0, dist)[:, None]
        D = np.where(at_light, 0.0, np.minimum(dist, _exit_distance(grid, x, l)))
        tan_cone = np.maximum(tan_cone, light.area_radius / np.where(at_light, 1.0, dist))
    lc = l / grid.cell
    al = np.abs(l)
    a = np.where((al[:, 0] >= al[:, 1]) & (al[:, 0] >= al[:, 2]), 0, np.where(al[:, 1] >= al[:, 2], 1, 2))
    b = np.where(a == 0, 1, 0)
    e = np.where(a == 2, 1, 2)
    rows = np.arange(len(c))
    t0 = np.zeros(len(c))
    if cut is not None:      # only the axis's part in the kept region (light_cut.glsl)
        t0, D = cut.interval(x, l, D)
        D = np.maximum(t0, D)
    dt = grid.unit / float(samples_per_unit)
    depth = np.zeros(len(c))
    for _ in range(MAX_CUBOIDS):
        active = t0 < D
        if not active.any():
            break
        t1 = np.minimum(t0 + dt, D)
        tm = 0.5 * (t0 + t1)
        lo = np.zeros((len(c), 3), dtype=np.int64)
        hi = np.zeros((len(c), 3), dtype=np.int64)
        s0 = uc[rows, a] + t0 * lc[rows, a]
        s1 = uc[rows, a] + t1 * lc[rows, a]
        la = np.floor(np.minimum(s0, s1) + 0.5).astype(np.int64)
        ha = np.floor(np.maximum(s0, s1) + 0.5).astype(np.int64)
        thin = ha <= la
        la = np.where(thin, np.floor(0.5 * (s0 + s1)).astype(np.int64), la)
        ha = np.where(thin, la + 1, ha)
        lo[rows, a], hi[rows, a] = la, ha
        for j in (b, e):
            centre = uc[rows, j] + tm * lc[rows, j]
            hw = np.maximum(np.maximum(tm * tan_cone / grid.cell[j], 0.5 * np.abs((t1 - t0) * lc[rows, j])), 1.0)
            lo[rows, j] = np.floor(centre - hw + 0.5).astype(np.int64)
            hi[rows, j] = np.floor(centre + hw + 0.5).astype(np.int64)
        count = np.prod((hi - lo).astype(np.float64), axis=1)
        mean = box_sums(sat, lo, hi) / count
        depth += np.where(active, mean * (t1 - t0), 0.0)
        t0 = np.where(active, t1, t0)
        dt *= 1.0 + growth
    return depth / d0


def cut_defines(cut: Cut | None) -> tuple[tuple[str, object], ...]:
    """The defines of include/light_cut.glsl for a scene's cut (none when nothing is cut)."""
    return () if cut is None else (("CUT", True), ("N_CLIP_PLANES", len(cut.planes)))


def set_cut_uniforms(program, cut: Cut | None) -> None:
    if cut is None:
        return
    program["u_cut_lo"].value = cut.lo
    program["u_cut_hi"].value = cut.hi
    if cut.planes:   # written as bytes: moderngl takes a one-element array as a plain vec4
        program["u_planes"].write(np.asarray(cut.planes, dtype="f4").tobytes())


def run_cone(gl, program, sat_texture, grid: CacheGrid, light: LightGeometry, samples_per_unit: float,
             growth: float, d0: float, cut: Cut | None = None):
    from .gpu import cache_texture, dispatch, set_uniforms
    out = cache_texture(gl, grid.points, 1)
    sat_texture.use(location=0)
    program["u_sat"].value = 0
    set_uniforms(program, cone_uniforms(grid, light, samples_per_unit, growth, d0))
    set_cut_uniforms(program, cut)
    dispatch(gl, program, out, grid.points)
    return out


def ray_uniforms(grid: CacheGrid, light: LightGeometry, samples_per_unit: float) -> dict:
    targets = [tuple(map(float, light.vector))] if light.kind == "directional" else \
        [tuple(map(float, p)) for p in light.ray_targets()]
    return {"u_cells": tuple(int(n) for n in grid.cells), "u_lo": tuple(map(float, grid.lo)),
            "u_cell": tuple(map(float, grid.cell)), "u_directional": int(light.kind == "directional"),
            "u_targets": targets if len(targets) > 1 else targets[0],
            "u_ds": grid.unit / float(samples_per_unit), "u_max_samples": MAX_RAY_SAMPLES}


def ray_targets(light: LightGeometry) -> int:
    return 4 if light.kind == "area" else 1


def run_rays(gl, program, volume_texture, lut_texture, lut_uniforms: dict, grid: CacheGrid, light: LightGeometry,
             samples_per_unit: float, cut: "Cut | None" = None):
    from .gpu import cache_texture, dispatch, set_uniforms
    out = cache_texture(gl, grid.points, 1)
    volume_texture.use(location=0)
    lut_texture.use(location=1)
    program["u_volume"].value = 0
    program["u_lut"].value = 1
    set_uniforms(program, {**lut_uniforms, **ray_uniforms(grid, light, samples_per_unit)})
    set_cut_uniforms(program, cut)
    dispatch(gl, program, out, grid.points)
    return out
