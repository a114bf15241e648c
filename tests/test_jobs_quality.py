"""The isolation count of the quality study (search/quality.py) on phantoms with known materials."""

from __future__ import annotations

import numpy as np
import pytest

from volserve.search.quality import contributions, isolated_materials, opacity_volume, study
from volserve.search.space import space
from volserve.volume.phantoms import make_phantom

X = np.linspace(0, 1, 256)


def _gauss(mu, sigma, a=1.0, b=0.0):
    sp = space("gaussian")
    return sp.opacity(sp.unit(np.array([mu, sigma, a, b])), X)


def test_contributions_composite_front_to_back():
    alpha = np.zeros((4, 1, 1))
    alpha[1], alpha[3] = 0.5, 1.0
    labels = np.array([0, 1, 0, 2]).reshape(4, 1, 1)
    c = contributions(alpha, labels, 3, axis=0, reverse=False)
    assert c[:, 0, 0] == pytest.approx([0.0, 0.5, 0.5])     # 0.5 then 1.0 behind it: T = 0.5
    back = contributions(alpha, labels, 3, axis=0, reverse=True)
    assert back[:, 0, 0] == pytest.approx([0.0, 0.0, 1.0])  # the opaque voxel hides the rest


def test_a_gaussian_on_a_material_isolates_it_and_fog_isolates_nothing():
    ph = make_phantom(2)
    values = [m.value for m in ph.materials]
    own = [isolated_materials(opacity_volume(ph.volume.data, (0, 255), _gauss(v, 0.02)), ph.masks) for v in values]
    assert sum(own[k][k] for k in range(len(values))) >= 3          # most materials by their own value
    fog = _gauss(0.5, 0.5, 1.0, 1 / 3)                              # per-step offset 1/3: a solid box
    assert not any(isolated_materials(opacity_volume(ph.volume.data, (0, 255), fog), ph.masks))
    empty = np.zeros(256)
    assert not any(isolated_materials(opacity_volume(ph.volume.data, (0, 255), empty), ph.masks))
    st = study(ph.masks, ph.volume.data, (0, 255), [fog, *(_gauss(v, 0.02) for v in values)])
    assert st["materials"] == 4 and st["isolated"] >= 3 and 1 not in sum(st["isolated_by"], [])
