"""Ambient occlusion and colour bleeding from cube shells of the extinction SAT (thesis 4.2.1, 4.3.2).

**The model.** Eq. 4.4 with its solid-angle measure normalised: the ambient light reaching s is
``exp(−(1/4π) ∫_{|t−s|<R} τ(t)/|s−t|² dt)`` = exp(−mean over directions of the optical depth out
to R). In a homogeneous medium of extinction τ that is exp(−τR); in empty space exactly 1.
(Without the 1/4π a homogeneous neighbourhood would be 4π times darker than a ray through it.)

**The approximation.** ``shells`` cube shells ``[c − a_i, c + a_i)`` of cells around the cache
point c (a cell corner, so the cubes are symmetric about it). The cube standing for the ball of
radius r_i = R·i/K has the ball's volume, half size a_i = (π/6)^⅓·r_i ≈ 0.81·r_i, rounded to
cells (at least one; a shell the rounding leaves empty adds nothing, so a radius of fewer cells
than shells has fewer shells): cubes of half size r_i reach r_i·√3 in their corners and, on
neghip with R = 7 cells, had 1.4x the factor error of the equal-volume ones (0.052 against 0.037
RMSE for 3 shells) against the dense reference. Shell i adds its mean τ times its radial thickness: weight =
thickness / (D0 · cells in the shell), the thesis's inverse-square weighting (a shell of radius
r has ∝ r² cells) normalised so homogeneous media are exact. Cells outside the volume are
empty: the shell's sum is clipped, its cell count is not.

**Colour bleeding (Eq. 4.5).** As printed, Eq. 4.5 puts τ·C_RGB in the exponent: a red wall
would then absorb red and tint its surroundings cyan, the opposite of thesis Fig. 4.5. We give
the medium its TF colour as albedo: it absorbs τ·(1 − C) and scatters τ·C back, so the ambient
light of channel k is exp(−∫ τ(1 − C_k)/|s−t|²) — a red wall reddens what is near it, a
black one occludes like plain AO. Both sums come from SATs (τ and τ·C; τ(1−C) = τ − τC exactly
in the integers).
"""

from __future__ import annotations

import math

import numpy as np

from .geometry import CacheGrid
from .sat import box_sums

#: Half size of the cube with the volume of the unit ball: (4π/3)^⅓ / 2 = (π/6)^⅓.
CUBE_OF_BALL = (math.pi / 6.0) ** (1.0 / 3.0)


def shell_table(grid: CacheGrid, radius: float, shells: int, d0: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(half sizes (K, 3) int cells per axis, weights (K,), the radius the cells give), ``radius`` in world units."""
    h = grid.cell
    half = np.zeros((shells, 3), dtype=np.int64)
    prev = np.zeros(3, dtype=np.int64)
    weight = np.zeros(shells)
    prev_count = 0
    for i in range(shells):
        want = np.maximum(np.rint(CUBE_OF_BALL * radius * (i + 1) / shells / h).astype(np.int64), 1)
        half[i] = np.maximum(prev, want)
        count = int(np.prod(2 * half[i]))
        # The radial thickness of the ball shell these cubes stand for.
        thickness = float(np.mean((half[i] - prev) * h)) / CUBE_OF_BALL
        weight[i] = thickness / (d0 * (count - prev_count)) if count > prev_count else 0.0
        prev, prev_count = half[i], count
    return half, weight, float(np.mean(half[-1] * h)) / CUBE_OF_BALL


def ambient_oracle(sat: np.ndarray, grid: CacheGrid, half: np.ndarray, weight: np.ndarray,
                   sat_rgb: tuple[np.ndarray, ...] | None = None, points: np.ndarray | None = None) -> np.ndarray:
    """float64 twin of light_ao.comp at cache points ``points`` (N, (x, y, z)), default all (z, y, x order out).

    Returns depth (N,) or (N, 4) with bleeding (τ depth, then per channel the depth of τ(1 − C)).
    """
    whole = points is None
    if whole:
        px, py, pz = grid.points
        z, y, x = np.meshgrid(np.arange(pz), np.arange(py), np.arange(px), indexing="ij")
        points = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    points = np.asarray(points, dtype=np.int64)
    depth = np.zeros(len(points))
    absorbed = np.zeros((len(points), 3))
    prev = np.zeros(len(points))
    prev_c = np.zeros((len(points), 3))
    for i in range(len(half)):
        s = box_sums(sat, points - half[i], points + half[i])
        depth += (s - prev) * weight[i]
        if sat_rgb is not None:
            c = np.stack([box_sums(t, points - half[i], points + half[i]) for t in sat_rgb], axis=1)
            absorbed += ((s - prev)[:, None] - (c - prev_c)) * weight[i]
            prev_c = c
        prev = s
    out = depth if sat_rgb is None else np.column_stack([depth, absorbed])
    if whole:
        px, py, pz = grid.points
        out = out.reshape((pz, py, px) + out.shape[1:])
    return out


def run_ambient(gl, program, sat_textures, grid: CacheGrid, half: np.ndarray, weight: np.ndarray,
                bleeding: bool):
    """The AO (+ bleeding) cache texture: R32F depth, or RGBA32F (depth, absorbed r, g, b)."""
    from .gpu import cache_texture, dispatch
    out = cache_texture(gl, grid.points, 4 if bleeding else 1)
    names = ("u_sat", "u_sat_r", "u_sat_g", "u_sat_b")
    for unit, (name, tex) in enumerate(zip(names, sat_textures)):
        tex.use(location=unit)
        if name in program:
            program[name].value = unit
    program["u_cells"].value = tuple(int(n) for n in grid.cells)
    program["u_half"].value = [tuple(int(c) for c in h) for h in half] if len(half) > 1 else tuple(int(c) for c in half[0])
    program["u_weight"].value = [float(w) for w in weight] if len(weight) > 1 else float(weight[0])
    dispatch(gl, program, out, grid.points)
    return out


def sampled_ambient(gl, program, tau: np.ndarray, grid: CacheGrid, radius: float, d0: float):
    """Explicitly sampled AO (light_ao_sampled.comp): every cell within ``radius`` (world), for Table 4.2's baseline."""
    import moderngl

    from .gpu import cache_texture, dispatch
    cz, cy, cx = tau.shape
    src = gl.texture3d((cx, cy, cz), 1, np.ascontiguousarray(tau, dtype=np.float32).tobytes(), dtype="f4")
    src.filter = (moderngl.NEAREST, moderngl.NEAREST)
    try:
        out = cache_texture(gl, grid.points, 1)
        src.use(location=0)
        program["u_tau"].value = 0
        h = grid.cell
        program["u_cells"].value = tuple(int(n) for n in grid.cells)
        program["u_cell"].value = tuple(float(c) for c in h)
        program["u_reach"].value = tuple(int(math.ceil(radius / c)) for c in h)
        program["u_radius"].value = float(radius)
        program["u_weight"].value = float(np.prod(h) / (4.0 * math.pi * d0))
        dispatch(gl, program, out, grid.points)
        return out
    finally:
        src.release()
