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


def auto_tf(volume: Volume, colormap: str = "bone") -> dict:
    """TF JSON (ramp basis on the value range) that skips the dominant background value."""
    lo, hi = volume.value_range
    if not hi > lo:
        return {"basis": {"kind": "ramp", "a": 0.0, "b": 1.0, "c": 0.0, "m": TOP_OPACITY}, "colormap": colormap}
    sample = volume.data.ravel()[:: max(1, volume.data.size // 2_000_000)].astype(np.float64)
    counts, edges = np.histogram(sample, bins=256, range=(lo, hi))
    peak = int(np.argmax(counts))
    background = edges[peak + 1]
    above = sample[sample > background + 0.01 * (hi - lo)]
    if above.size < 0.001 * sample.size:  # nothing but background: show everything
        start = lo
    else:
        start = float(np.percentile(above, 30))
    a = (start - lo) / (hi - lo)
    a = min(max(a, 0.0), 0.9)
    return {"basis": {"kind": "ramp", "a": a, "b": 1.0, "c": 0.0, "m": TOP_OPACITY / (1.0 - a)},
            "colormap": colormap, "domain": [lo, hi]}
