"""The visibility-difference entropy (VDE) metric of thesis Section 3.2: M = M_H · M_N · M_C (Eq. 3.19).

A candidate TF is rated from N images of the volume seen from different
viewpoints. Every statistic works on 8-bit gray values
``round(255 · clip(0.3 R + 0.59 G + 0.11 B, 0, 1))`` (Section 3.6).

Definitions fixed here (the thesis leaves them open):

* **Empty pixels.** The renderer returns premultiplied RGBA composited over a
  transparent background. A pixel is *empty* when its alpha rounds to 0 at 8
  bits (alpha < 0.5/255), and an empty pixel's gray is taken as 0. Alpha, not
  gray 0, decides because a visible dark material (or a shaded surface facing
  away from the light) has gray 0 but is not empty space; with gray 0 as the
  test it would count as background in the coverage term and in the patch
  selection.
* **M_H** (Eqs. 3.4–3.7): for each pair i < j the histogram of |r_i − r_j|;
  the difference 0 is excluded from the alphabet (it is what empty space,
  and everything that looks the same from both views, produces), the
  probabilities are divided by the number of non-zero differences (Eq. 3.5),
  and the entropy is in **bits** (log2), not normalised by H_max — Table 3.1's
  simulated-annealing abort threshold of 7 only makes sense on that scale.
  M_H ∈ [0, log2 255 ≈ 7.994]. A pair with no non-zero difference has H = 0.
* **M_N** (Eqs. 3.8–3.14): σ is the mean standard deviation of 20×20
  patches, o the mean pixel deviation (Eq. 3.11) of 10×10 patches, both over
  the *non-empty* patches (at least one non-empty pixel) of all views, in gray
  levels. The text skips empty patches; Eq. 3.10 as printed divides by all
  patches, which would make the noise term shrink with coverage — the coverage
  term already handles that. Images whose size is not a multiple of the patch
  size get smaller patches along the right and bottom edges. By default a
  patch's statistics use all its pixels (empty ones as 0), as Eq. 3.8 does;
  with ``VdeParams.nonempty_only`` they use its non-empty pixels only, and φ
  only the neighbour pairs that are both non-empty.
  Eq. 3.11's neighbours are (Δrow, Δcol) ∈ {(1, 0), (−1, 1), (0, 1), (1, 1)},
  taken from the whole image (patch borders are arbitrary; cutting neighbours
  there would drop a quarter of the differences along every seam) with the
  image edge replicated.
  The search does not use the literal default: :meth:`VdeParams.for_resolution`
  explains why and what it uses instead.
  Each drop-off window ``1 − (x/a)^b`` of Eq. 3.14 is **clamped at 0**: as
  printed it is negative for x > a, which would turn the rating of a very
  noisy image negative, and when both σ and o exceed a the product of two
  negative windows is positive again — the noisiest images would score as if
  noise-free. With the clamp, M_N ∈ [0, 1] and falls monotonically in σ and o.
* **M_C** (Eqs. 3.16–3.18): θ is the mean fraction of non-empty pixels,
  M_C = 1 − (1 − θ)^30.

Degenerate inputs have defined values, never NaN and never a division by zero:

==========================  ===========  =====  =====  =========================
input                        M_H          M_N    M_C    M
==========================  ===========  =====  =====  =========================
all images empty             0            1      0      0
one view only (no pairs)     0            —      —      0
identical views              0            —      —      0
constant (same gray) image   0            1      1      0
one non-empty pixel          ≤ 1 bit      ≤ 1    ≈ 0    ≈ 0 (finite)
==========================  ===========  =====  =====  =========================

``vde_scores`` is the vectorised numpy fast path used by the search;
:mod:`.metric_oracle` is the plain-loop reference the tests compare it with.
An OpenCL (PoCL) version of the same statistics, ``python -m
volserve.bench.vde_metric``, is slower than this one for one candidate of 6
views at 64²–256² on the 2-core test machine (launch and transfer overheads,
and the renderer needs the same cores) and only wins on batches of 8
candidates at 256²; the search rates one candidate per render, so numpy it is.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

#: Gray levels: the alphabet of the entropy and the unit of σ and o (Section 3.6: 8 bits).
LEVELS = 256
#: Eq. 3.11's neighbour offsets as (Δrow, Δcol).
NEIGHBOURS = ((1, 0), (-1, 1), (0, 1), (1, 1))


@dataclass(frozen=True)
class VdeParams:
    """Metric parameters. The defaults are thesis Table 3.1 read literally, in pixels of the image at hand.

    ``nonempty_only`` takes the noise statistics over non-empty pixels only (σ of
    a patch's non-empty pixels; φ over neighbour pairs that are both non-empty):
    a silhouette against empty space is then not counted as noise. ``o_scale``
    multiplies the pixel deviation before its window: a first derivative per
    pixel grows as the image shrinks, so ``size/reference`` converts it to the
    scale of a ``reference``-pixel viewport. :meth:`for_resolution` sets both.
    """

    a_sigma: float = 14.0
    b_sigma: float = 7.0
    a_o: float = 14.0
    b_o: float = 7.0
    std_patch: int = 20
    dev_patch: int = 10
    b_theta: float = 30.0
    nonempty_only: bool = False
    o_scale: float = 1.0
    #: apply σ's window (Eq. 3.14's first factor); the search does not (see :meth:`for_resolution`)
    sigma_window: bool = True

    def __post_init__(self) -> None:
        if self.std_patch < 1 or self.dev_patch < 1:
            raise ValueError("patch sizes must be >= 1 pixel")
        if not (self.a_sigma > 0 and self.a_o > 0 and self.o_scale > 0):
            raise ValueError("drop-off levels and o_scale must be positive")

    @classmethod
    def for_resolution(cls, size: int, reference: int = 800) -> VdeParams:
        """The noise term of Table 3.1 at search resolution ``size``²: the pixel deviation's window only.

        Patches cover the same fraction of the image as 20×20 and 10×10 pixels do
        at the ``reference`` (the thesis's 800²; at least 2×2), the statistics skip
        empty pixels, and the pixel deviation o is converted to the scale of a
        ``reference/2`` viewport (``o_scale = 2·size/reference``). Why each:

        * read literally at 64²–256², 20×20 patches span a third of the image and
          every clean render's silhouettes give σ of 35–100 gray levels, so M_N —
          hence M — is 0 for every candidate (240 of 240 random Gaussian TFs on
          neghip and engine);
        * σ's window is dropped. The thesis introduces o because σ "does not work
          well if a patch contains a steep color gradient"; at search resolution
          nearly every non-empty patch does (a surface's silhouette is one pixel
          wide), so σ of clean structure (engine, the shells and cylinders of
          neghip and the phantoms: σ 17–40) is as high as that of speckle (σ 36–64)
          and its window kept only the smoothest, fog-like TFs (with it, every
          top result on neghip and engine was a hazy box or a flat silhouette);
        * o separates the two: clean structure 3.5–5.1, speckle from a narrow
          Gaussian on a noisy band 7.2–7.8 at the 800² scale (engine, 64²). A
          64² pixel of a 256³ volume averages several voxels of noise, halving its
          deviation against the 800² viewport the window was set for; at the
          400² scale the window passes structure (M_N ≥ 0.9) and cuts speckle
          (M_N = 0), which is the noise term's purpose (Section 3.2.3).
        """
        f = size / reference
        return cls(std_patch=max(2, round(20 * f)), dev_patch=max(2, round(10 * f)), nonempty_only=True,
                   o_scale=2.0 * f, sigma_window=False)


@dataclass(frozen=True)
class VdeScores:
    """The metric and its parts for a batch of candidates (arrays of shape (B,))."""

    m: np.ndarray
    m_h: np.ndarray
    m_n: np.ndarray
    m_c: np.ndarray
    sigma: np.ndarray
    o: np.ndarray
    theta: np.ndarray


def gray8(frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """8-bit gray values and the non-empty mask of premultiplied RGBA float frames (..., H, W, 4).

    Returns ``(gray, nonempty)``: ``gray`` uint8 with empty pixels set to 0,
    ``nonempty`` bool (alpha rounds to at least 1/255).
    """
    f = np.asarray(frames, dtype=np.float32)
    if f.shape[-1] != 4:
        raise ValueError(f"expected RGBA frames (..., H, W, 4), got shape {f.shape}")
    y = 0.3 * f[..., 0] + 0.59 * f[..., 1] + 0.11 * f[..., 2]
    gray = np.rint(np.clip(y, 0.0, 1.0) * 255.0).astype(np.uint8)
    nonempty = np.rint(np.clip(f[..., 3], 0.0, 1.0) * 255.0) >= 1
    gray[~nonempty] = 0
    return gray, nonempty


def drop_off(x: np.ndarray, a: float, b: float) -> np.ndarray:
    """Eq. 3.14's window 1 − (x/a)^b, clamped to [0, 1] (see the module docstring for why)."""
    return np.clip(1.0 - (np.asarray(x, dtype=np.float64) / a) ** b, 0.0, 1.0)


def coverage_term(theta: np.ndarray, b: float) -> np.ndarray:
    """Eq. 3.18: M_C = 1 − (1 − θ)^b."""
    return 1.0 - (1.0 - np.asarray(theta, dtype=np.float64)) ** b


def vde_scores(gray: np.ndarray, nonempty: np.ndarray, params: VdeParams = VdeParams()) -> VdeScores:
    """The VDE metric of B candidates from their views: ``gray`` uint8 and ``nonempty`` bool, shape (B, V, H, W).

    Raises:
        ValueError: shapes differ, or an image has no pixels.
    """
    g = np.asarray(gray)
    ne = np.asarray(nonempty, dtype=bool)
    if g.ndim != 4 or g.shape != ne.shape:
        raise ValueError(f"gray and nonempty must both be (B, V, H, W); got {g.shape} and {ne.shape}")
    b, v, h, w = g.shape
    if h == 0 or w == 0 or v == 0:
        raise ValueError(f"empty image set {g.shape}")
    g = np.where(ne, g, 0).astype(np.int16)
    m_h = _entropy_part(g)
    if params.nonempty_only:
        sigma = _patch_mean(_patch_std_nonempty(g, ne, params.std_patch), _patch_any(ne, params.std_patch))
        phi = _pixel_deviation_nonempty(g, ne)
        o = _patch_mean(_patch_ratio(phi * ne, ne, params.dev_patch), _patch_any(ne, params.dev_patch))
    else:
        sigma = _patch_mean(_patch_std(g, params.std_patch), _patch_any(ne, params.std_patch))
        o = _patch_mean(_patch_means(_pixel_deviation(g), params.dev_patch) / len(NEIGHBOURS),
                        _patch_any(ne, params.dev_patch))
    o = o * params.o_scale
    m_n = drop_off(o, params.a_o, params.b_o)
    if params.sigma_window:
        m_n = m_n * drop_off(sigma, params.a_sigma, params.b_sigma)
    theta = ne.reshape(b, v, -1).mean(axis=2).mean(axis=1)
    m_c = coverage_term(theta, params.b_theta)
    return VdeScores(m=m_h * m_n * m_c, m_h=m_h, m_n=m_n, m_c=m_c, sigma=sigma, o=o, theta=theta)


def vde_metric(frames: np.ndarray, params: VdeParams = VdeParams()) -> float:
    """M of one candidate from its premultiplied RGBA views (V, H, W, 4)."""
    gray, ne = gray8(frames)
    return float(vde_scores(gray[None], ne[None], params).m[0])


# -- parts ---------------------------------------------------------------------------------------------------

def _entropy_part(g: np.ndarray) -> np.ndarray:
    """M_H (Eq. 3.7) per candidate: mean over view pairs of the entropy of non-zero |differences| in bits."""
    b, v = g.shape[:2]
    pairs = list(combinations(range(v), 2))
    if not pairs:
        return np.zeros(b)
    i, j = (np.array(k) for k in zip(*pairs))
    d = np.abs(g[:, i] - g[:, j]).reshape(b * len(pairs), -1)            # (B·P, H·W), values 0..255
    offset = (np.arange(b * len(pairs)) * LEVELS)[:, None]
    hist = np.bincount((d + offset).ravel(), minlength=b * len(pairs) * LEVELS).reshape(-1, LEVELS)[:, 1:]
    n = hist.sum(axis=1).astype(np.float64)
    # H = log2 n − (1/n) Σ c log2 c, with 0 log 0 = 0 and H = 0 for a pair without non-zero differences.
    c = hist.astype(np.float64)
    clogc = np.where(c > 0, c * np.log2(np.maximum(c, 1.0)), 0.0).sum(axis=1)
    ent = np.where(n > 0, np.log2(np.maximum(n, 1.0)) - clogc / np.maximum(n, 1.0), 0.0)
    return np.maximum(ent, 0.0).reshape(b, len(pairs)).mean(axis=1)


def _edges(size: int, patch: int) -> np.ndarray:
    return np.arange(0, size, patch)


def _patch_means(x: np.ndarray, patch: int) -> np.ndarray:
    """Means of x over patch×patch tiles (smaller at the right/bottom edges), shape (..., rows, cols)."""
    h, w = x.shape[-2:]
    rows, cols = _edges(h, patch), _edges(w, patch)
    s = np.add.reduceat(np.add.reduceat(x, rows, axis=-2), cols, axis=-1)
    counts = np.outer(np.diff(np.append(rows, h)), np.diff(np.append(cols, w)))
    return s / counts


def _patch_std(g: np.ndarray, patch: int) -> np.ndarray:
    """σ_k (Eq. 3.9) of every patch, shape (B, V, rows, cols)."""
    x = g.astype(np.float64)
    mean = _patch_means(x, patch)
    mean2 = _patch_means(x * x, patch)
    # Integer sums are exact in float64 (255² · 400 ≪ 2^53); the clamp only removes −0-ish rounding.
    return np.sqrt(np.maximum(mean2 - mean * mean, 0.0))


def _patch_sums(x: np.ndarray, patch: int) -> np.ndarray:
    h, w = x.shape[-2:]
    return np.add.reduceat(np.add.reduceat(x, _edges(h, patch), axis=-2), _edges(w, patch), axis=-1)


def _patch_ratio(num: np.ndarray, den: np.ndarray, patch: int) -> np.ndarray:
    """Σ num / Σ den per patch (0 where Σ den = 0)."""
    n = _patch_sums(np.asarray(num, dtype=np.float64), patch)
    d = _patch_sums(np.asarray(den, dtype=np.float64), patch)
    return np.where(d > 0, n / np.maximum(d, 1.0), 0.0)


def _patch_std_nonempty(g: np.ndarray, ne: np.ndarray, patch: int) -> np.ndarray:
    """σ_k over the non-empty pixels of every patch (0 for a patch without any)."""
    x = g.astype(np.float64)
    mean = _patch_ratio(x, ne, patch)          # empty pixels hold 0, so Σ x is Σ over non-empty ones
    mean2 = _patch_ratio(x * x, ne, patch)
    return np.sqrt(np.maximum(mean2 - mean * mean, 0.0))


def _patch_any(ne: np.ndarray, patch: int) -> np.ndarray:
    h, w = ne.shape[-2:]
    return np.add.reduceat(np.add.reduceat(ne.astype(np.int32), _edges(h, patch), axis=-2),
                           _edges(w, patch), axis=-1) > 0


def _patch_mean(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Mean of per-patch values over the non-empty patches of all views, per candidate (0 when there are none)."""
    b = values.shape[0]
    vals = np.where(mask, values, 0.0).reshape(b, -1).sum(axis=1)
    n = mask.reshape(b, -1).sum(axis=1)
    return np.where(n > 0, vals / np.maximum(n, 1), 0.0)


def _pixel_deviation(g: np.ndarray) -> np.ndarray:
    """4·φ (Eq. 3.11) of every pixel: the summed |difference| to the four NEIGHBOURS, edge replicated.

    Kept as an integer sum (≤ 4·255 fits int16) and divided by 4 by the caller: this is the
    metric's most expensive part and integer arithmetic halves its time.
    """
    h, w = g.shape[-2:]
    p = np.pad(g, [(0, 0)] * (g.ndim - 2) + [(1, 1), (1, 1)], mode="edge")
    centre = p[..., 1:h + 1, 1:w + 1]
    total = np.zeros(centre.shape, dtype=np.int16)
    for dr, dc in NEIGHBOURS:
        total += np.abs(centre - p[..., 1 + dr:h + 1 + dr, 1 + dc:w + 1 + dc])
    return total


def _pixel_deviation_nonempty(g: np.ndarray, ne: np.ndarray) -> np.ndarray:
    """φ over the NEIGHBOURS that are non-empty (edge replicated); 0 for a pixel without such neighbours."""
    h, w = g.shape[-2:]
    pad = [(0, 0)] * (g.ndim - 2) + [(1, 1), (1, 1)]
    p = np.pad(g, pad, mode="edge")
    pm = np.pad(ne, pad, mode="edge")
    centre = p[..., 1:h + 1, 1:w + 1]
    total = np.zeros(centre.shape, dtype=np.int32)
    count = np.zeros(centre.shape, dtype=np.int32)
    for dr, dc in NEIGHBOURS:
        m = pm[..., 1 + dr:h + 1 + dr, 1 + dc:w + 1 + dc]
        total += np.abs(centre - p[..., 1 + dr:h + 1 + dr, 1 + dc:w + 1 + dc]) * m
        count += m
    return np.where(count > 0, total / np.maximum(count, 1), 0.0)
