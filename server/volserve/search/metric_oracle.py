"""The VDE metric written plainly from thesis Eqs. 3.4–3.19: the test reference for :mod:`.metric`.

Loops over view pairs, patches and pixels, one equation at a time, with the
same definitions as :mod:`.metric` (empty pixels, non-empty patches, edge
replication, clamped windows). Slow: use it on small images only.
"""

from __future__ import annotations

import math

import numpy as np

from .metric import NEIGHBOURS, VdeParams


def entropy_pair(ri: np.ndarray, rj: np.ndarray) -> float:
    """H_{i,j} (Eqs. 3.4–3.6) in bits, the difference 0 excluded from the alphabet."""
    hist = [0] * 256                                       # Eq. 3.4
    for a, b in zip(ri.ravel().tolist(), rj.ravel().tolist()):
        hist[abs(a - b)] += 1
    nonzero = sum(hist[1:])                                # the denominator of Eq. 3.5
    if nonzero == 0:
        return 0.0
    h = 0.0
    for x in range(1, 256):
        if hist[x]:
            p = hist[x] / nonzero                          # Eq. 3.5
            h -= p * math.log2(p)                          # Eq. 3.6
    return h


def tiles(h: int, w: int, patch: int) -> list[tuple[slice, slice]]:
    return [(slice(r, min(r + patch, h)), slice(c, min(c + patch, w)))
            for r in range(0, h, patch) for c in range(0, w, patch)]


def pixel_deviation(img: np.ndarray, m: int, n: int, mask: np.ndarray | None = None) -> float:
    """φ(m, n), Eq. 3.11, neighbours outside the image replaced by the nearest edge pixel.

    With ``mask``, only neighbours inside the mask count (0 when none does).
    """
    h, w = img.shape
    total, count = 0.0, 0
    for u, v in NEIGHBOURS:
        mm = min(max(m + u, 0), h - 1)
        nn = min(max(n + v, 0), w - 1)
        if mask is not None and not mask[mm, nn]:
            continue
        total += abs(float(img[m, n]) - float(img[mm, nn]))
        count += 1
    if mask is None:
        return total / 4.0
    return total / count if count else 0.0


def vde_oracle(gray: np.ndarray, nonempty: np.ndarray, params: VdeParams = VdeParams()) -> dict[str, float]:
    """M and its parts for one candidate: ``gray`` (V, H, W) integers 0..255, ``nonempty`` (V, H, W) bool."""
    views = [np.where(ne, g, 0).astype(np.int64) for g, ne in zip(gray, nonempty)]
    masks = [np.asarray(ne, dtype=bool) for ne in nonempty]
    nv = len(views)
    h, w = views[0].shape

    pairs = [(i, j) for i in range(nv) for j in range(i + 1, nv)]
    m_h = sum(entropy_pair(views[i], views[j]) for i, j in pairs) / len(pairs) if pairs else 0.0   # Eq. 3.7

    sigmas = []
    for img, ne in zip(views, masks):
        for rs, cs in tiles(h, w, params.std_patch):
            if not ne[rs, cs].any():
                continue                                   # empty patches are skipped
            patch = img[rs, cs].astype(np.float64)
            if params.nonempty_only:
                patch = patch[ne[rs, cs]]
            mean = patch.sum() / patch.size                # Eq. 3.8
            sigmas.append(math.sqrt(((mean - patch) ** 2).sum() / patch.size))   # Eq. 3.9
    sigma = sum(sigmas) / len(sigmas) if sigmas else 0.0   # Eq. 3.10 over non-empty patches

    devs = []
    for img, ne in zip(views, masks):
        for rs, cs in tiles(h, w, params.dev_patch):
            if not ne[rs, cs].any():
                continue
            if params.nonempty_only:
                phis = [pixel_deviation(img, m, n, ne) for m in range(rs.start, rs.stop)
                        for n in range(cs.start, cs.stop) if ne[m, n]]
            else:
                phis = [pixel_deviation(img, m, n) for m in range(rs.start, rs.stop) for n in range(cs.start, cs.stop)]
            devs.append(sum(phis) / len(phis))             # Eq. 3.12
    o = (sum(devs) / len(devs) if devs else 0.0) * params.o_scale   # Eq. 3.13

    def window(x: float, a: float, b: float) -> float:     # Eq. 3.14, clamped at 0
        return max(0.0, 1.0 - (x / a) ** b)

    m_n = window(o, params.a_o, params.b_o)
    if params.sigma_window:
        m_n *= window(sigma, params.a_sigma, params.b_sigma)
    theta = sum(ne.sum() / ne.size for ne in masks) / nv   # Eqs. 3.16–3.17
    m_c = 1.0 - (1.0 - theta) ** params.b_theta            # Eq. 3.18
    return {"m": m_h * m_n * m_c, "m_h": m_h, "m_n": m_n, "m_c": m_c, "sigma": sigma, "o": o, "theta": theta}
