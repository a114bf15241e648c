"""Which materials of a phantom a TF isolates: the quality study of the TF search (issue 7; thesis Table 3.3).

The thesis's user study counted the features of a dataset that a set of TFs
made identifiable. On a phantom (:mod:`volserve.volume.phantoms`) the features
are known, so the count is a computation: a TF **isolates** material k when,
in some view, k is *visible* and *dominant* over most of its footprint.

Per view (orthographic, along ±x, ±y, ±z: six views that see every part of a
convex arrangement at least once), the volume is composited front to back with
the TF's opacity per reference step (one voxel, as the renderer defines it) at
each voxel's value, and each voxel's contribution ``T·α`` is credited to its
label (the material the phantom put there, or background). Over material k's
footprint (the pixels whose ray crosses k's mask):

* visible: the pixel's accumulated opacity is at least :data:`VISIBLE` (0.2);
* dominant: k's share of that opacity is at least :data:`DOMINANT` (0.5):
  what one sees there is mostly k, not the materials (or fog) in front of or
  behind it.

k is isolated in a view when at least :data:`FOOTPRINT` (half) of its
footprint is visible and dominant. The projection is numpy (no renderer), so
the study measures the search's TFs, not the renderer.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

#: Accumulated opacity from which a pixel shows something.
VISIBLE = 0.2
#: Share of a pixel's opacity that must come from the material for it to dominate there.
DOMINANT = 0.5
#: Fraction of the footprint where the material must be visible and dominant.
FOOTPRINT = 0.5


def contributions(alpha: np.ndarray, labels: np.ndarray, n_labels: int, axis: int, reverse: bool) -> np.ndarray:
    """Front-to-back compositing along ``axis``: per label, Σ T·α over the ray, shape (n_labels, H, W).

    ``alpha`` is the per-voxel opacity (Z, Y, X); ``labels`` the per-voxel label in [0, n_labels).
    """
    a = np.moveaxis(alpha, axis, 0)
    lab = np.moveaxis(labels, axis, 0)
    if reverse:
        a, lab = a[::-1], lab[::-1]
    hw = a.shape[1] * a.shape[2]
    out = np.zeros(n_labels * hw, dtype=np.float64)
    pixel = np.arange(hw)
    t = np.ones(hw, dtype=np.float64)
    for k in range(a.shape[0]):
        ak = a[k].ravel()
        out += np.bincount(lab[k].ravel().astype(np.int64) * hw + pixel, weights=t * ak, minlength=n_labels * hw)
        t *= 1.0 - ak
    return out.reshape(n_labels, *a.shape[1:])


def isolated_materials(alpha: np.ndarray, masks: np.ndarray) -> list[bool]:
    """For each material (``masks`` (K, Z, Y, X)), whether the opacity volume ``alpha`` isolates it in some view."""
    k_count = masks.shape[0]
    labels = np.zeros(alpha.shape, dtype=np.int16)
    for k in range(k_count):
        labels[masks[k]] = k + 1
    found = [False] * k_count
    for axis in range(3):
        for reverse in (False, True):
            c = contributions(alpha, labels, k_count + 1, axis, reverse)
            total = c.sum(axis=0)
            for k in range(k_count):
                if found[k]:
                    continue
                foot = masks[k].any(axis=axis)
                if not foot.any():
                    continue
                good = (total >= VISIBLE) & (c[k + 1] >= DOMINANT * np.maximum(total, 1e-12))
                if good[foot].mean() >= FOOTPRINT:
                    found[k] = True
    return found


def opacity_volume(volume_data: np.ndarray, domain: tuple[float, float], tf_opacity: np.ndarray) -> np.ndarray:
    """Per-voxel opacity per reference step: the TF's 256 opacity samples over ``domain`` at each voxel's value."""
    lo, hi = domain
    x = (np.asarray(volume_data, dtype=np.float64) - lo) / (hi - lo) * (len(tf_opacity) - 1)
    return np.interp(x, np.arange(len(tf_opacity)), np.asarray(tf_opacity, dtype=np.float64))


def study(masks: np.ndarray, volume_data: np.ndarray, domain: tuple[float, float],
          opacities: Sequence[np.ndarray]) -> dict:
    """Which materials some TF of ``opacities`` (each 256 samples over ``domain``) isolates, and by which ranks."""
    k_count = masks.shape[0]
    by: list[list[int]] = [[] for _ in range(k_count)]
    for rank, op in enumerate(opacities, start=1):
        for k, ok in enumerate(isolated_materials(opacity_volume(volume_data, domain, op), masks)):
            if ok:
                by[k].append(rank)
    isolated = sum(1 for r in by if r)
    return {"materials": k_count, "isolated": isolated, "fraction": isolated / k_count if k_count else 1.0,
            "isolated_by": by}
