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


def histogram_counts(volume: Volume, bins: int = BINS) -> np.ndarray:
    """Counts of ``bins`` equal bins over the value range, on the OpenCL device (compute/fields.py)."""
    from ..compute.fields import histogram
    lo, hi = volume.value_range
    return histogram(volume.data, bins=bins, value_range=(lo, hi if hi > lo else lo + 1.0))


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


def describe_volume(volume: Volume, counts: np.ndarray | None = None) -> dict:
    """``{info, extent, nbytes, default_tf}`` of a loaded volume; one histogram serves info and TF.

    Args:
        counts: histogram counts if already known (default: the OpenCL histogram).
    """
    counts = histogram_counts(volume) if counts is None else counts
    modality = classify(volume.value_range, counts, volume.source)  # HU or not: which presets fit (tf/modality.py)
    return {"info": {**volume.describe(), "histogram": histogram_json(volume, counts), "modality": modality},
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
