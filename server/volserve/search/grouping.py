"""Grouping of the final results by thumbnail-histogram similarity (thesis Eqs. 3.30–3.31).

Each thumbnail's 8-bit gray histogram (Eq. 3.30) is normalised to fractions of
its pixels, so thumbnails of different sizes compare. The distance of two
thumbnails is half the L1 distance of their histograms, D_ij ∈ [0, 1]; the
similarity index S_i (Eq. 3.31) is i's mean distance to all others. Eq. 3.31
as printed divides count differences by |T|·|X|·max(X), which does not bound
the index; dividing the fractions' L1 distance by 2 (its maximum) and by the
|T| − 1 others does, so S_i ∈ [0, 1] whatever the thumbnail size.

S_i is one number per result and two results with equal S_i need not look
alike, so the groups come from the pairwise distances: *complete* linkage in
rank order — a result joins the first group all of whose members are closer
than ``threshold`` to it, else it starts a new group. Groups are numbered
0, 1, … in the order of their best member, so group 0 holds the top result.
Single linkage (any chain of close pairs) put all 20 results of a neghip
search in one group: hazy variants lie 0.09–0.13 apart and chain through
the middle, so the iso-shells (0.18–0.24 from the hazes) joined them too.
Measured there: pairwise distances 0.12 / 0.16 / 0.23 (10th / 50th / 90th
percentile); at :data:`GROUP_THRESHOLD` 0.15 complete linkage gives 6 groups,
the shells apart from the hazes.
"""

from __future__ import annotations

import numpy as np

#: Histogram distance below which two thumbnails count as alike: 15 % of the pixels in other gray levels
#: (see the module docstring for the measurement).
GROUP_THRESHOLD = 0.15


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
    """Group id of each thumbnail (given in rank order): complete linkage at ``threshold``, in rank order."""
    d = distances(thumbnails)
    members: list[list[int]] = []
    label = []
    for i in range(len(thumbnails)):
        for g, group in enumerate(members):
            if all(d[i, j] < threshold for j in group):
                group.append(i)
                label.append(g)
                break
        else:
            members.append([i])
            label.append(len(members) - 1)
    return label
