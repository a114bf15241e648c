"""Multi-material phantoms: masks, fractions and voxel values agree; seeded."""

from __future__ import annotations

import numpy as np
import pytest

from volserve.volume.phantoms import gaussian_blur, make_phantom


@pytest.mark.parametrize("seed,k", [(1, 3), (2, 5), (7, 4)])
def test_masks_and_values_are_consistent(seed, k):
    ph = make_phantom(seed, size=48, materials=k, blur=1.0, noise=0.02)
    data = ph.volume.data.astype(np.float64) / 255
    assert ph.masks.shape == (k, 48, 48, 48) and ph.volume.data.dtype == np.uint8
    assert not np.any(ph.masks.sum(axis=0) > 1)                        # disjoint
    assert all(m.sum() >= 50 for m in ph.masks)                        # each material visible
    assert ph.fractions.sum(axis=0) == pytest.approx(np.ones((48, 48, 48)), abs=1e-5)
    values = np.array([0.0] + [m.value for m in ph.materials])
    assert ph.clean == pytest.approx(np.tensordot(values, ph.fractions, axes=1), abs=1e-5)
    # Away from boundaries (fraction ≈ 1) each material's voxels sit at its value plus the noise.
    for i, m in enumerate(ph.materials):
        core = ph.fractions[i + 1] > 0.999
        assert ph.masks[i][core].all()                                 # the core is inside the mask
        if core.sum() > 100:
            err = data[core] - m.value
            assert abs(err.mean()) < 0.005
            assert err.std() == pytest.approx(0.02, rel=0.25)
    background = ph.fractions[0] > 0.999
    assert np.median(data[background]) <= 1 / 255 + 1e-9              # noise clipped at 0
    # Blur mixes values only near boundaries: where a mask holds, its own fraction dominates.
    dominant = np.argmax(ph.fractions, axis=0)
    inside = ph.masks.any(axis=0)
    label = np.where(inside, np.argmax(ph.masks, axis=0) + 1, 0)
    assert (dominant == label).mean() > 0.95


def test_phantoms_are_seeded():
    a, b, c = make_phantom(5, size=32), make_phantom(5, size=32), make_phantom(6, size=32)
    assert np.array_equal(a.volume.data, b.volume.data) and a.describe() == b.describe()
    assert not np.array_equal(a.volume.data, c.volume.data)


def test_material_values_are_separable_and_float_phantoms():
    ph = make_phantom(3, size=(40, 32, 24), materials=6, min_gap=0.12, noise=0.0, blur=0.0, dtype="f4")
    assert ph.volume.dims == (40, 32, 24) and ph.volume.data.dtype == np.float32
    v = sorted(m.value for m in ph.materials)
    assert v[0] >= 0.12 and np.min(np.diff(v)) >= 0.12
    # Without blur and noise the volume is exactly the painted labels' values.
    values = np.array([0.0] + [m.value for m in ph.materials], dtype=np.float32)
    label = np.where(ph.masks.any(axis=0), np.argmax(ph.masks, axis=0) + 1, 0)
    assert np.array_equal(ph.volume.data, values[label])


def test_blur_keeps_a_partition_of_unity():
    rng = np.random.default_rng(0)
    labels = rng.integers(0, 3, (10, 12, 14))
    parts = [gaussian_blur((labels == k).astype(np.float32), 1.5) for k in range(3)]
    assert sum(parts) == pytest.approx(np.ones(labels.shape), abs=1e-5)
    with pytest.raises(ValueError):
        make_phantom(1, materials=0)
