"""A volume's description — value range, histogram, first TF — made where the voxels are.

The gateway keeps this (``volume.info``, default cameras, a new scene's TF), never the
voxels: the render worker computes it with the volume it loads for rendering anyway
(engine op ``describe``), so each file is read once per process that needs it and the
gateway imports neither pyopencl nor a reader's decoder.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np

from ..tf.auto import BINS, auto_tf_from_histogram
from ..tf.modality import classify
from .model import Volume, VolumeError


#: Integer types whose levels a bincount covers (at most 2^16 of them).
_LEVEL_TYPES = (np.uint8, np.uint16, np.int16)


def histogram_counts(volume: Volume, bins: int = BINS) -> np.ndarray:
    """Counts of ``bins`` equal bins over the value range: integer data of up to 16 bits by one
    bincount of its levels (~80 ms for 256³ u8 on this CPU, against ~280 ms for the OpenCL kernel
    on PoCL and ~140 ms for np.histogram: the kernel was most of ``volume.open``'s describe), other types on the OpenCL device
    (compute/fields.py). Both equal :func:`numpy_histogram_counts` exactly."""
    data = volume.data
    if data.dtype.type in _LEVEL_TYPES:
        return level_histogram_counts(volume, bins)
    from ..compute.fields import histogram
    lo, hi = volume.value_range
    return histogram(data, bins=bins, value_range=(lo, hi if hi > lo else lo + 1.0))


def level_histogram_counts(volume: Volume, bins: int = BINS) -> np.ndarray:
    """:func:`numpy_histogram_counts` of integer data through its levels: count each level once
    (bincount), then bin the levels with np.histogram weighted by their counts — the same bin
    edges and rounding as the oracle, so the counts are identical."""
    data = np.asarray(volume.data)
    lo, hi = volume.value_range
    base = int(np.iinfo(data.dtype).min)
    n_levels = int(np.iinfo(data.dtype).max) - base + 1
    levels = np.zeros(n_levels, np.int64)
    for slab in data:   # slab by slab: bincount's int64 copy of its input stays small and in cache
        flat = slab.reshape(-1)
        levels += np.bincount(flat if base == 0 else flat.astype(np.int32) - base, minlength=n_levels)
    values = np.nonzero(levels)[0]
    counts, _ = np.histogram(values + base, bins=bins, range=(lo, hi if hi > lo else lo + 1.0),
                             weights=levels[values])
    return counts.astype(np.int64)


def numpy_histogram_counts(volume: Volume, bins: int = BINS) -> np.ndarray:
    """The same counts with numpy (the oracle; engines without OpenCL, tests)."""
    lo, hi = volume.value_range
    counts, _ = np.histogram(volume.data, bins=bins, range=(lo, hi if hi > lo else lo + 1.0))
    return counts.astype(np.int64)


def histogram_json(volume: Volume, counts: np.ndarray) -> dict:
    """``volume.info`` histogram: counts over the value range and log10(1+count) for display."""
    lo, hi = volume.value_range
    return {"bins": np.asarray(counts, dtype=np.int64).tolist(), "range": [lo, hi],
            "log": np.round(np.log10(1.0 + np.asarray(counts, dtype=np.float64)), 5).tolist()}


#: Voxels gradient_stats looks at, at most (a strided subset beyond): ~0.1 s for any volume.
GRADIENT_SAMPLES = 1 << 21


def gradient_stats(volume: Volume) -> dict:
    """``volume.info`` gradient: |∇v| in data units per world length (the unit gradient opacity uses,
    tf/model.py), by central differences at voxels one voxel inside the faces, over a strided subset
    of at most :data:`GRADIENT_SAMPLES` voxels: ``{p50, p90, p99, max, samples, unit}``. An axis with fewer
    than three voxels contributes no component (the renderers' edge clamp makes it ~0)."""
    d = volume.data
    step = 1
    inner = [max(n - 2, 1) for n in d.shape]
    total = int(np.prod(inner, dtype=np.int64))
    if total > GRADIENT_SAMPLES:
        step = int(np.ceil((total / GRADIENT_SAMPLES) ** (1.0 / 3.0)))
    core = tuple(slice(1, -1, step) if n >= 3 else slice(0, 1) for n in d.shape)
    shape = d[core].shape
    mag2 = np.zeros(shape, np.float64)
    spacing_zyx = (volume.spacing[2], volume.spacing[1], volume.spacing[0])
    for axis, n in enumerate(d.shape):
        if n < 3:
            continue
        hi, lo = list(core), list(core)
        hi[axis], lo[axis] = slice(2, None, step), slice(0, -2, step)
        g = (d[tuple(hi)].astype(np.float64) - d[tuple(lo)]) / (2.0 * spacing_zyx[axis])
        mag2 += g * g
    mag = np.sqrt(mag2).ravel()
    if not mag.size:
        return {"p50": 0.0, "p90": 0.0, "p99": 0.0, "max": 0.0, "samples": 0, "unit": "data units per world length"}
    p50, p90, p99 = np.percentile(mag, [50, 90, 99])
    return {"p50": float(p50), "p90": float(p90), "p99": float(p99), "max": float(mag.max()), "samples": int(mag.size),
            "unit": "data units per world length"}


def describe_volume(volume: Volume, counts: np.ndarray | None = None) -> dict:
    """``{info, extent, nbytes, default_tf}`` of a loaded volume; one histogram serves info and TF.

    Args:
        counts: histogram counts if already known (default: the OpenCL histogram).
    """
    counts = histogram_counts(volume) if counts is None else counts
    modality = classify(volume.value_range, counts, volume.source)  # HU or not: which presets fit (tf/modality.py)
    return {"info": {**volume.describe(), "histogram": histogram_json(volume, counts), "modality": modality,
                     "gradient": gradient_stats(volume)},
            "extent": [float(e) for e in volume.extent],
            "nbytes": volume.nbytes,
            "default_tf": auto_tf_from_histogram(counts, volume.value_range)}


@contextlib.contextmanager
def read_errors() -> Iterator[None]:
    """Report a load's OS-level failures as VolumeErrors, the one type the gateway maps for clients.

    Readers raise VolumeError for bad content; a file that vanished, cannot be read or does not
    fit in memory comes up as OSError/MemoryError, which would otherwise reach the client as
    an internal error across the process boundary.
    """
    try:
        yield
    except VolumeError:
        raise
    except FileNotFoundError as e:
        raise VolumeError(f"{e.filename or 'the volume'}: no such file (was it removed?)") from e
    except OSError as e:
        raise VolumeError(f"{e.filename or 'the volume'}: cannot read the volume: {type(e).__name__}: "
                          f"{e.strerror or e}") from e
    except MemoryError as e:
        raise VolumeError("not enough memory in the render worker to load the volume") from e
