"""Seeded multi-material phantoms with ground truth, for the quality study of the TF search (issue 7).

A phantom is K materials, each a randomly sized, placed and rotated ellipsoid
(solid or a shell) with its own value, painted in order over an empty
background so later materials overlap earlier ones. The hard label map gives
the per-material **masks** (what a material occupies). Partial-volume blur
turns the labels into **fractions** (a Gaussian-blurred indicator per label,
a partition of unity: they sum to 1 in every voxel), the noise-free value is
Σ_k fraction_k · value_k, then Gaussian noise is added and the result is
quantised. A result TF "isolates" material k when it shows k's footprint and
little else; the masks and fractions are what such a count needs.

Values are on [0, 1] before quantisation (u1: × 255; f4: as they are). Material
values are drawn at least ``min_gap`` apart (and from the background's 0) so
that every material is separable by a 1D TF in principle.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .model import Volume


@dataclass(frozen=True)
class Material:
    value: float
    centre: tuple[float, float, float]      # (x, y, z) in [0, 1] of the box
    radii: tuple[float, float, float]       # semi-axes as fractions of the box
    rotation: tuple[tuple[float, ...], ...]  # 3×3 orthonormal, rows map box axes to ellipsoid axes
    shell: float                            # 0: solid; else the shell's thickness as a fraction of the radii


@dataclass
class Phantom:
    volume: Volume
    materials: list[Material]
    #: (K, Z, Y, X) bool: voxels whose label is material k (disjoint; background is where none is set).
    masks: np.ndarray
    #: (K + 1, Z, Y, X) float32 partial-volume fractions, index 0 the background; they sum to 1.
    fractions: np.ndarray
    #: (Z, Y, X) float32 noise-free values on [0, 1].
    clean: np.ndarray
    noise: float
    blur: float

    def describe(self) -> dict:
        return {"name": self.volume.name, "dims": list(self.volume.dims), "noise": self.noise, "blur": self.blur,
                "materials": [{**asdict(m), "voxels": int(self.masks[k].sum())}
                              for k, m in enumerate(self.materials)]}


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.diag(r))          # a uniformly random orthonormal matrix


def _values(rng: np.random.Generator, k: int, lo: float, gap: float) -> list[float]:
    for _ in range(1000):
        v = np.sort(rng.uniform(lo, 1.0, k))
        if k < 2 or np.min(np.diff(v)) >= gap:
            return [float(x) for x in rng.permutation(v)]
    raise ValueError(f"cannot draw {k} material values {gap} apart in [{lo}, 1]")


def gaussian_blur(x: np.ndarray, sigma: float) -> np.ndarray:
    """Separable Gaussian blur with reflected borders (so a partition of unity stays one)."""
    if sigma <= 0:
        return x.astype(np.float32)
    r = max(1, int(np.ceil(3 * sigma)))
    t = np.arange(-r, r + 1)
    kernel = np.exp(-0.5 * (t / sigma) ** 2)
    kernel /= kernel.sum()
    out = x.astype(np.float64)
    for axis in range(x.ndim):
        pad = [(0, 0)] * x.ndim
        pad[axis] = (r, r)
        p = np.pad(out, pad, mode="reflect" if out.shape[axis] > r else "edge")
        acc = np.zeros_like(out)
        for k, w in enumerate(kernel):
            acc += w * np.take(p, np.arange(k, k + out.shape[axis]), axis=axis)
        out = acc
    return out.astype(np.float32)


def make_phantom(seed: int, size: int | tuple[int, int, int] = 64, materials: int = 4, blur: float = 1.0,
                 noise: float = 0.02, min_gap: float = 0.1, shells: float = 0.3, dtype: str = "u1",
                 min_voxels: int = 50) -> Phantom:
    """A K-material phantom; the same arguments give the same phantom.

    Args:
        seed: random seed.
        size: voxels per axis, or (X, Y, Z).
        materials: K ≥ 1.
        blur: partial-volume blur, the Gaussian's σ in voxels (0: none).
        noise: standard deviation of the additive Gaussian noise, as a fraction of the value range.
        min_gap: least difference between two material values (and between a value and the background 0).
        shells: probability that a material is a shell instead of a solid ellipsoid.
        dtype: "u1" (values × 255, rounded) or "f4".
        min_voxels: redraw a material that later ones would cover to fewer voxels than this.

    Raises:
        ValueError: bad arguments, or no placement keeps every material visible.
    """
    if materials < 1:
        raise ValueError("a phantom needs at least one material")
    if dtype not in ("u1", "f4"):
        raise ValueError("dtype must be 'u1' or 'f4'")
    nx, ny, nz = (size, size, size) if isinstance(size, int) else size
    rng = np.random.default_rng(seed)
    zz, yy, xx = np.meshgrid(*(np.linspace(0, 1, n) for n in (nz, ny, nx)), indexing="ij")
    coords = np.stack([xx, yy, zz], axis=-1)
    values = _values(rng, materials, min_gap, min_gap)
    for _attempt in range(100):
        labels = np.zeros((nz, ny, nx), np.int16)
        mats = []
        for k in range(materials):
            centre = rng.uniform(0.25, 0.75, 3)
            radii = rng.uniform(0.08, 0.3, 3)
            rot = _rotation(rng)
            shell = float(rng.uniform(0.25, 0.5)) if rng.random() < shells else 0.0
            local = (coords - centre) @ rot.T / radii
            r2 = (local ** 2).sum(axis=-1)
            inside = r2 <= 1.0
            if shell:
                inside &= r2 >= (1.0 - shell) ** 2
            labels[inside] = k + 1
            mats.append(Material(values[k], tuple(map(float, centre)), tuple(map(float, radii)),
                                 tuple(tuple(map(float, row)) for row in rot), shell))
        counts = np.bincount(labels.ravel(), minlength=materials + 1)[1:]
        if counts.min() >= min_voxels:
            break
    else:
        raise ValueError(f"no placement of {materials} materials keeps each at >= {min_voxels} voxels")
    masks = np.stack([labels == k + 1 for k in range(materials)])
    fractions = np.stack([gaussian_blur((labels == k).astype(np.float32), blur) for k in range(materials + 1)])
    fractions /= fractions.sum(axis=0, keepdims=True)   # exact partition of unity despite float rounding
    level = np.array([0.0, *values], dtype=np.float32)
    clean = np.tensordot(level, fractions, axes=1).astype(np.float32)
    noisy = np.clip(clean + rng.normal(0.0, noise, clean.shape).astype(np.float32), 0.0, 1.0)
    data = np.rint(noisy * 255).astype(np.uint8) if dtype == "u1" else noisy.astype(np.float32)
    vol = Volume(data, name=f"phantom-{seed}", source=f"phantom(seed={seed}, K={materials})")
    return Phantom(vol, mats, masks, fractions.astype(np.float32), clean, noise, blur)
