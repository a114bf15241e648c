"""Reconstruction kernels of splatting and their footprints (thesis 2.5.1, 2.5.2, 5.2). Pure numpy.

Everything is in voxel index units (one voxel = 1 along every axis); the planners map index
space to world space with the volume's spacing, so anisotropic grids keep partition of unity.

* **Gaussian, radius 2** (Eq. 5.1): ``s(r) = c e^(-2 r^2)`` for ``r < 2``. The sheet splatters
  use it separably in the sheets' frame: an in-plane disk footprint ``e^(-2(u^2+v^2))`` (u^2+v^2
  < 4) times the slab integral ``∫ e^(-2 z^2) dz`` over the part of ``|z| < 2`` a sheet's slab
  holds. That is Eq. 5.1 truncated on a cylinder instead of a sphere; the two differ where
  the kernel is below ``e^-8 = 3.4e-4`` of its peak (:func:`gaussian_truncation_difference`).
  The shifted Gaussians are *not* a partition of unity (ripple ±1.4 % per axis, Poisson
  summation), so the splatters normalise: a sheet holds (sum w v, sum w) and classification
  reads their ratio.
* **Cubic, radius 1** (Eq. 5.2): ``s(x) = 1 - 3x^2 + 2|x|^3`` for ``|x| < 1``, separable. It is
  interpolating, non-negative, integrates to 1 and its integer shifts sum to exactly 1
  (``s(x) + s(1 - x) = 1``). :func:`kappa` derives the layered-splatting correction factors
  from its antiderivative.
* **Oriented footprints** (thesis 5.2): the cubic is not rotation invariant, so its footprint
  depends on the view. For axis-aligned layers along axis A and a ray direction d (index
  space), the footprint in the layer plane is the kernel integrated along the ray,
  ``FP_ab(u, v) = ∫_{-1}^{1} s(u + a z) s(v + b z) s(z) dz`` with the shears
  ``a = d_U / d_A``, ``b = d_V / d_A`` in [-1, 1] (A is the major axis). It integrates to 1 and
  its in-plane integer shifts sum to 1 for every (a, b). :func:`oriented_footprints` tabulates
  it on a grid of :data:`SHEAR_STEPS`^2 shears (29^2 = 841 images of 64^2, against the
  thesis's 856 of 64^2), exactly: the integrand is a degree-9 polynomial between its
  breakpoints, so 5-point Gauss-Legendre per piece is exact.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

#: Eq. 5.1: support radius and exponent of the Gaussian.
GAUSS_RADIUS = 2.0
GAUSS_SHARPNESS = 2.0
#: Eq. 5.2: support radius of the cubic.
CUBIC_RADIUS = 1.0
#: Shear values per axis of the oriented footprint table (odd, so a = 0 is on the grid).
SHEAR_STEPS = 29
#: Texels per side of a footprint image (the thesis's 64^2).
FOOTPRINT_SIZE = 64

_SQRT2 = math.sqrt(2.0)
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(5)


# -- the Gaussian (Eq. 5.1) ----------------------------------------------------------------------

def gaussian(r: np.ndarray | float) -> np.ndarray:
    """``e^(-2 r^2)`` inside ``r < 2``, else 0 (unnormalised: the splatters normalise per pixel)."""
    r = np.asarray(r, dtype=np.float64)
    return np.where(r < GAUSS_RADIUS, np.exp(-GAUSS_SHARPNESS * r * r), 0.0)


def gaussian_integral_1d(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    """``∫_a^b e^(-2 z^2) dz`` over the part of [a, b] inside ``|z| < 2`` (closed form by erf)."""
    a = np.clip(np.asarray(a, dtype=np.float64), -GAUSS_RADIUS, GAUSS_RADIUS)
    b = np.clip(np.asarray(b, dtype=np.float64), -GAUSS_RADIUS, GAUSS_RADIUS)
    erf = np.vectorize(math.erf, otypes=[np.float64])
    return math.sqrt(math.pi / 8.0) * (erf(_SQRT2 * b) - erf(_SQRT2 * a))


def gaussian_slab_cdf(t: np.ndarray | float) -> np.ndarray:
    """Fraction of the 1D Gaussian's integral below ``t``: a slab [t0, t1] holds cdf(t1) - cdf(t0)."""
    return gaussian_integral_1d(-GAUSS_RADIUS, t) / gaussian_integral_1d(-GAUSS_RADIUS, GAUSS_RADIUS)


def gaussian_disk_integral() -> float:
    """``∫∫_{u^2+v^2<4} e^(-2(u^2+v^2))`` = (pi/2)(1 - e^-8), the in-plane footprint's integral."""
    return 0.5 * math.pi * (1.0 - math.exp(-GAUSS_SHARPNESS * GAUSS_RADIUS ** 2))


def gaussian_kernel_integral() -> float:
    """Integral of the splatters' kernel (disk x segment): 1/c of Eq. 5.1 for that truncation."""
    return gaussian_disk_integral() * float(gaussian_integral_1d(-GAUSS_RADIUS, GAUSS_RADIUS))


def gaussian_truncation_difference() -> float:
    """Relative integral of the cylinder truncation against Eq. 5.1's sphere, |cyl - sph| / sph."""
    r = GAUSS_RADIUS
    # 4 pi ∫_0^r x^2 e^(-2x^2) dx in closed form
    sph = 4 * math.pi * (math.sqrt(math.pi) * math.erf(_SQRT2 * r) / (8 * _SQRT2)
                         - r * math.exp(-2 * r * r) / 4)
    return abs(gaussian_kernel_integral() - sph) / sph


def gaussian_ripple() -> float:
    """Max relative deviation of ``sum_k g(x - k)`` from its mean (Poisson: ~2 e^(-pi^2/2) per axis)."""
    x = np.linspace(0.0, 1.0, 201)
    k = np.arange(-4, 5)
    s = gaussian(np.abs(x[:, None] - k[None, :])).sum(axis=1)
    return float((s.max() - s.min()) / s.mean())


def gaussian_footprint_image(size: int = FOOTPRINT_SIZE) -> np.ndarray:
    """(size, size) float32: the in-plane footprint ``e^(-2(u^2+v^2))`` at texel centres over [-2, 2]^2."""
    c = GAUSS_RADIUS * (-1.0 + (2.0 * np.arange(size) + 1.0) / size)
    r = np.hypot(c[None, :], c[:, None])
    return gaussian(r).astype(np.float32)


# -- the cubic (Eq. 5.2) --------------------------------------------------------------------------

def cubic(x: np.ndarray | float) -> np.ndarray:
    """Eq. 5.2: ``1 - 3x^2 + 2|x|^3`` for ``|x| < 1``, else 0."""
    # s(1) = 0, so clamping |x| to the support gives the zero outside without a branch.
    ax = np.minimum(np.abs(np.asarray(x, dtype=np.float64)), CUBIC_RADIUS)
    return 1.0 - ax * ax * (3.0 - 2.0 * ax)


def cubic_antiderivative(x: np.ndarray | float) -> np.ndarray:
    """``S(x) = ∫_0^x s``: ``sign(x)(|x| - |x|^3 + |x|^4 / 2)``, constant ±1/2 beyond the support."""
    x = np.asarray(x, dtype=np.float64)
    ax = np.minimum(np.abs(x), CUBIC_RADIUS)
    return np.sign(x) * (ax - ax ** 3 + 0.5 * ax ** 4)


def cubic_integral(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    return cubic_antiderivative(b) - cubic_antiderivative(a)


def kappa() -> tuple[float, float, float]:
    """The correction factors of thesis 5.2 (kappa of L_{i-1}, L_i, L_{i+1}), from the kernel.

    A layer is one voxel thick: the part of a voxel's kernel in its own layer is
    ``∫_{-1/2}^{1/2} s``, in each neighbour ``∫_{1/2}^{1} s``, over the whole ``∫_{-1}^{1} s``.
    """
    whole = float(cubic_integral(-1.0, 1.0))
    return (float(cubic_integral(-1.0, -0.5)) / whole, float(cubic_integral(-0.5, 0.5)) / whole,
            float(cubic_integral(0.5, 1.0)) / whole)


# -- oriented footprints of the cubic (thesis 5.2) -------------------------------------------------

def shear_grid(steps: int = SHEAR_STEPS) -> np.ndarray:
    """The shears a (and b) of the footprint table, evenly spaced over [-1, 1]."""
    return np.linspace(-1.0, 1.0, steps)


def footprint_extent(a: np.ndarray | float) -> np.ndarray:
    """Half width of FP_ab's support along u: ``1 + |a|``."""
    return 1.0 + np.abs(np.asarray(a, dtype=np.float64))


def oriented_footprint(a, b, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``FP_ab(u, v) = ∫_{-1}^{1} s(u + a z) s(v + b z) s(z) dz``, exact (piecewise Gauss–Legendre).

    ``a``, ``b`` (shears) broadcast with ``u``, ``v``."""
    a, b, u, v = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in (a, b, u, v)))
    shape = u.shape
    a, b, u, v = (x.ravel() for x in (a, b, u, v))
    # Breakpoints in z: the kinks of s(z) and of s(u + a z), s(v + b z) (at arguments -1, 0, 1).
    cuts = [np.full(u.shape, c) for c in (-1.0, 0.0, 1.0)]
    for w, s in ((u, a), (v, b)):
        nz = s != 0.0
        safe = np.where(nz, s, 1.0)
        cuts += [np.where(nz, (k - w) / safe, -1.0) for k in (-1.0, 0.0, 1.0)]
    z = np.sort(np.clip(np.stack(cuts, axis=1), -1.0, 1.0), axis=1)
    z0, z1 = z[:, :-1], z[:, 1:]
    half, mid = 0.5 * (z1 - z0), 0.5 * (z1 + z0)
    zz = mid[..., None] + half[..., None] * _GL_NODES            # (P, pieces, 5)
    f = (cubic(u[:, None, None] + a[:, None, None] * zz) * cubic(v[:, None, None] + b[:, None, None] * zz)
         * cubic(zz))
    return ((f * _GL_WEIGHTS).sum(axis=2) * half).sum(axis=1).reshape(shape)


def footprint_texel_centres(a: float, size: int = FOOTPRINT_SIZE) -> np.ndarray:
    """u (or v) of the texel centres of an image with shear a: ``(1 + |a|)(-1 + (2i + 1)/size)``."""
    return float(footprint_extent(a)) * (-1.0 + (2.0 * np.arange(size) + 1.0) / size)


@lru_cache(maxsize=4)
def oriented_footprints(steps: int = SHEAR_STEPS, size: int = FOOTPRINT_SIZE) -> np.ndarray:
    """(steps^2, size, size) float32: image ``ia * steps + ib`` is FP_ab for a = grid[ia], b = grid[ib],
    row = v, column = u, over ``[-(1+|a|), 1+|a|] x [-(1+|b|), 1+|b|]``.

    Computed for a >= b >= 0 and mirrored: FP_{-a,b}(u, v) = FP_{a,b}(-u, v) (s is even),
    likewise in v, and FP_{b,a}(v, u) = FP_{a,b}(u, v). Cached per process; read-only.
    """
    grid = shear_grid(steps)
    out = np.empty((steps, steps, size, size), dtype=np.float32)
    half = steps // 2
    for ia in range(half, steps):
        for ib in range(half, ia + 1):
            a, b = float(grid[ia]), float(grid[ib])
            uu = footprint_texel_centres(a, size)
            vv = footprint_texel_centres(b, size)
            img = oriented_footprint(a, b, uu[None, :], vv[:, None]).astype(np.float32)
            for ja, jb, im in ((ia, ib, img), (ib, ia, img.T)):
                ma, mb = steps - 1 - ja, steps - 1 - jb
                out[ja, jb] = im
                out[ma, jb] = im[:, ::-1]
                out[ja, mb] = im[::-1, :]
                out[ma, mb] = im[::-1, ::-1]
    out = out.reshape(steps * steps, size, size)
    out.setflags(write=False)
    return out


def footprint_index(a: np.ndarray | float, b: np.ndarray | float, steps: int = SHEAR_STEPS) -> np.ndarray:
    """Index of the tabulated footprint nearest to shears (a, b), clamped to [-1, 1] (as splat.vert picks it)."""
    ia = np.rint((np.clip(a, -1.0, 1.0) + 1.0) * 0.5 * (steps - 1)).astype(np.int64)
    ib = np.rint((np.clip(b, -1.0, 1.0) + 1.0) * 0.5 * (steps - 1)).astype(np.int64)
    return ia * steps + ib
