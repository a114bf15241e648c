"""A first TF for a volume nobody has styled yet, from its histogram.

Most scans are dominated by one background value (air in CT, zero padding in
simulations): the TF hides it and ramps opacity over the values above it, so a first
look at any dataset shows structure instead of a grey fog or nothing.
"""

from __future__ import annotations

import numpy as np

from ..volume import Volume

#: Opacity of the densest values per reference step: opaque enough to show surfaces,
#: transparent enough to see into the volume.
TOP_OPACITY = 0.35
#: Histogram bins the heuristic reads (the same 256 that ``volume.info`` reports).
BINS = 256


def auto_tf_from_histogram(counts: np.ndarray, value_range: tuple[float, float], colormap: str = "bone") -> dict:
    """TF JSON (ramp basis) from ``counts`` of equal bins over ``value_range``.

    The ramp starts at the 30th percentile of the voxels brighter than the dominant
    (background) bin plus 1 % of the range, and rises to TOP_OPACITY at the maximum.
    """
    lo, hi = (float(v) for v in value_range)
    counts = np.asarray(counts, dtype=np.float64)
    if not hi > lo or counts.sum() == 0:
        return {"basis": {"kind": "ramp", "a": 0.0, "b": 1.0, "c": 0.0, "m": TOP_OPACITY}, "colormap": colormap}
    n = len(counts)
    first = min(int(np.argmax(counts)) + 1 + int(np.ceil(0.01 * n)), n)
    above = counts[first:]
    if above.sum() < 0.001 * counts.sum():  # nothing but background: show everything
        a = 0.0
    else:
        cum = np.cumsum(above) / above.sum()
        a = (first + int(np.searchsorted(cum, 0.3))) / n
    a = min(max(a, 0.0), 0.9)
    return {"basis": {"kind": "ramp", "a": a, "b": 1.0, "c": 0.0, "m": TOP_OPACITY / (1.0 - a)},
            "colormap": colormap, "domain": [lo, hi]}


def auto_tf(volume: Volume, colormap: str = "bone") -> dict:
    """:func:`auto_tf_from_histogram` of the volume (histogram on the OpenCL device)."""
    from ..compute.fields import histogram
    lo, hi = volume.value_range
    counts = histogram(volume.data, bins=BINS, value_range=(lo, hi)) if hi > lo else np.zeros(BINS)
    return auto_tf_from_histogram(counts, (lo, hi), colormap)
