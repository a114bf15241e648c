"""The first TF picked from a volume's histogram."""

from __future__ import annotations

import numpy as np

from volserve.tf import TransferFunction
from volserve.tf.auto import auto_tf, auto_tf_from_histogram
from volserve.volume import Volume


def test_background_peak_is_hidden_and_structure_gets_opacity():
    rng = np.random.default_rng(0)
    data = np.zeros((32, 32, 32), np.uint8)          # air
    data[8:24, 8:24, 8:24] = rng.integers(100, 200, (16, 16, 16))  # an object above it
    vol = Volume(data)
    tf = TransferFunction.from_json(auto_tf(vol)).resolved(vol.value_range)
    rgba = tf.evaluate(np.array([0.0, 5.0, 150.0, 199.0]))
    assert rgba[0, 3] == 0 and rgba[1, 3] == 0, "the background stays transparent"
    assert rgba[2, 3] > 0 and rgba[3, 3] > rgba[2, 3], "the object is visible, densest most opaque"
    # The ramp starts inside the object's values (30th percentile of 100..199 ~ 130).
    a = auto_tf(vol)["basis"]["a"] * 199
    assert 110 < a < 150


def test_constant_and_background_only_volumes():
    assert auto_tf_from_histogram(np.zeros(256), (5.0, 5.0))["basis"]["a"] == 0.0
    counts = np.zeros(256)
    counts[0] = 1e6
    counts[200] = 1   # a stray voxel: fewer than 0.1 % above the background
    assert auto_tf_from_histogram(counts, (0.0, 1.0))["basis"]["a"] == 0.0


def test_matches_between_cl_histogram_and_numpy_counts():
    vol = Volume(np.random.default_rng(1).normal(size=(20, 20, 20)).astype(np.float32))
    lo, hi = vol.value_range
    counts, _ = np.histogram(vol.data, bins=256, range=(lo, hi))
    assert auto_tf(vol) == auto_tf_from_histogram(counts, (lo, hi))
