"""Grouping of the final results by thumbnail-histogram similarity (thesis Eqs. 3.30–3.31).

Each thumbnail's 8-bit gray histogram (Eq. 3.30) is normalised to fractions of
its pixels, so thumbnails of different sizes compare. The distance of two
thumbnails is half the L1 distance of their histograms, D_ij ∈ [0, 1]; the
similarity index S_i (Eq. 3.31) is i's mean distance to all others. Eq. 3.31
as printed divides count differences by |T|·|X|·max(X), which does not bound
the index; dividing the fractions' L1 distance by 2 (its maximum) and by the
|T| − 1 others does, so S_i ∈ [0, 1] whatever the thumbnail size.

S_i is one number per result and two results with equal S_i need not look
alike, so the groups come from the pairwise distances: single-linkage
clusters at ``threshold`` (results closer than it, directly or through a
chain, share a group). Groups are numbered 0, 1, … in the order of their best
member, so group 0 holds the top result.
"""

from __future__ import annotations

import numpy as np

#: Histogram distance below which two thumbnails count as alike: a quarter of the pixels in other gray levels.
GROUP_THRESHOLD = 0.25


def histograms(thumbnails: list[np.ndarray]) -> np.ndarray:
    """Eq. 3.30 per thumbnail, as fractions of its pixels: (T, 256)."""
    out = np.zeros((len(thumbnails), 256))
    for i, t in enumerate(thumbnails):
        t = np.asarray(t)
        if t.size:
            out[i] = np.bincount(t.astype(np.uint8).ravel(), minlength=256) / t.size
    return out


def distances(thumbnails: list[np.ndarray]) -> np.ndarray:
    """D_ij = ½ Σ_x |G_i(x) − G_j(x)| of normalised histograms, (T, T) in [0, 1]."""
    h = histograms(thumbnails)
    return 0.5 * np.abs(h[:, None, :] - h[None, :, :]).sum(axis=2)


def similarity_indices(thumbnails: list[np.ndarray]) -> np.ndarray:
    """S_i (Eq. 3.31, normalised as in the module docstring); 0 for a single thumbnail."""
    n = len(thumbnails)
    if n < 2:
        return np.zeros(n)
    return distances(thumbnails).sum(axis=1) / (n - 1)


def groups(thumbnails: list[np.ndarray], threshold: float = GROUP_THRESHOLD) -> list[int]:
    """Group id of each thumbnail (given in rank order): single linkage at ``threshold``."""
    n = len(thumbnails)
    d = distances(thumbnails)
    label = [-1] * n
    next_id = 0
    for i in range(n):
        if label[i] >= 0:
            continue
        label[i] = next_id
        stack = [i]
        while stack:
            k = stack.pop()
            for j in range(n):
                if label[j] < 0 and d[k, j] < threshold:
                    label[j] = next_id
                    stack.append(j)
        next_id += 1
    return label
