"""Synthetic volumes: values against their formulas, registry and parameter errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from volserve.volume import VolumeError
from volserve.volume.synthetic import (
    PHANTOM_PARTS,
    SYNTHETIC,
    describe_synthetic,
    make_synthetic,
    marschner_lobb,
    marschner_lobb_value,
    phantom,
    ramp,
    shells,
    slab,
    sphere,
)


def coord(i: int, size: int) -> float:
    """Voxel centre i of a [−1, 1] axis sampled with ``size`` points."""
    return -1.0 + 2.0 * i / (size - 1)


def ml_formula(x: float, y: float, z: float, fm: float = 6.0, alpha: float = 0.25) -> float:
    """Marschner & Lobb (1994), written out independently of the module."""
    r = math.sqrt(x * x + y * y)
    rho_r = math.cos(2 * math.pi * fm * math.cos(math.pi * r / 2))
    return (1 - math.sin(math.pi * z / 2) + alpha * (1 + rho_r)) / (2 * (1 + alpha))


def test_marschner_lobb_matches_formula() -> None:
    vol = marschner_lobb()
    assert vol.dims == (41, 41, 41) and vol.data.dtype == np.float32 and vol.name == "marschner_lobb"
    for i, j, k in [(0, 0, 0), (20, 20, 20), (40, 3, 17), (7, 33, 29), (40, 40, 40)]:
        x, y, z = coord(i, 41), coord(j, 41), coord(k, 41)
        assert vol.data[k, j, i] == pytest.approx(ml_formula(x, y, z), abs=1e-6)
        assert marschner_lobb_value(x, y, z) == pytest.approx(ml_formula(x, y, z), abs=1e-12)
    assert 0.0 <= vol.value_range[0] and vol.value_range[1] <= 1.0


def test_marschner_lobb_parameters() -> None:
    vol = marschner_lobb(size=17, fm=3.0, alpha=0.5)
    x, y, z = coord(3, 17), coord(11, 17), coord(5, 17)
    assert vol.data[5, 11, 3] == pytest.approx(ml_formula(x, y, z, 3.0, 0.5), abs=1e-6)


def test_spacing_makes_the_box_minus_one_to_one() -> None:
    for make in SYNTHETIC.values():
        vol = make()
        np.testing.assert_allclose(vol.extent, [2.0, 2.0, 2.0], rtol=1e-12)


def test_sphere_inside_outside_and_volume() -> None:
    size, radius = 65, 0.8
    vol = sphere(size=size, radius=radius, value=2.5)
    c = size // 2
    assert vol.data[c, c, c] == 2.5
    assert vol.data[0, 0, 0] == 0.0
    # Along +x the edge lies at radius: last voxel inside has coordinate ≤ 0.8, the next one > 0.8.
    row = vol.data[c, c, :]
    inside = np.nonzero(row)[0]
    assert coord(inside.max(), size) <= radius < coord(inside.max() + 1, size)
    # Voxel count × voxel volume approximates 4/3 π r³.
    measured = np.count_nonzero(vol.data) * np.prod(vol.spacing)
    assert measured == pytest.approx(4 / 3 * math.pi * radius**3, rel=0.02)
    assert set(np.unique(vol.data)) == {0.0, 2.5}


@pytest.mark.parametrize("axis,array_axis", [("x", 2), ("y", 1), ("z", 0)])
def test_slab_thickness(axis: str, array_axis: int) -> None:
    size, thickness = 81, 0.5
    vol = slab(size=size, thickness=thickness, axis=axis)
    line = np.moveaxis(vol.data, array_axis, 0)[:, 10, 20]
    inside = np.nonzero(line)[0]
    coords = [coord(i, size) for i in inside]
    # Voxel centres every 0.025: |c| ≤ 0.25 holds for exactly 21 of them.
    assert len(inside) == 21 and min(coords) == pytest.approx(-0.25) and max(coords) == pytest.approx(0.25)
    # Constant across the other two axes.
    assert np.all(np.moveaxis(vol.data, array_axis, 0)[inside] == 1.0)


@pytest.mark.parametrize("axis,array_axis", [("x", 2), ("y", 1), ("z", 0)])
def test_ramp_is_linear(axis: str, array_axis: int) -> None:
    vol = ramp(size=32, axis=axis)
    profile = np.moveaxis(vol.data, array_axis, 0)[:, 5, 7]
    np.testing.assert_allclose(profile, np.linspace(0.0, 1.0, 32), atol=1e-7)
    assert np.ptp(np.moveaxis(vol.data, array_axis, 0)[12]) == 0.0


def test_shells_match_their_profile() -> None:
    size, n = 129, 3
    vol = shells(size=size, n=n)
    c = size // 2
    profile = vol.data[c, c, c:]  # along +x from the centre
    r = np.array([coord(i, size) for i in range(c, size)])
    sigma = 0.15 / n
    expected = np.max([(k / n) * np.exp(-0.5 * ((r - 0.9 * k / n) / sigma) ** 2) for k in range(1, n + 1)], axis=0)
    np.testing.assert_allclose(profile, expected, atol=1e-6)
    for k in range(1, n + 1):
        near = np.abs(r - 0.9 * k / n) < 0.1
        # The brightest voxel of each shell is the one nearest its radius, and it is nearly k/n.
        assert abs(r[near][np.argmax(profile[near])] - 0.9 * k / n) <= 1 / (size - 1)
        assert profile[near].max() == pytest.approx(k / n, rel=0.01)
    assert vol.data[c, c, c] < 0.01  # the centre is between shells


def test_phantom_has_its_materials() -> None:
    vol = phantom(size=64)
    assert vol.data.dtype == np.uint8
    values = set(np.unique(vol.data).tolist())
    assert values == {0} | {v for v, *_ in PHANTOM_PARTS}
    assert vol.data[0, 0, 0] == 0


def test_registry_and_describe() -> None:
    kinds = {d["kind"] for d in describe_synthetic()}
    assert kinds == set(SYNTHETIC) == {"marschner_lobb", "shells", "phantom", "sphere", "slab", "ramp"}
    ml = next(d for d in describe_synthetic() if d["kind"] == "marschner_lobb")
    assert ml["params"] == {"size": 41, "fm": 6.0, "alpha": 0.25}
    assert ml["description"]
    json.dumps(describe_synthetic())  # goes over the wire as is


def test_make_synthetic() -> None:
    vol = make_synthetic({"kind": "sphere", "size": 16, "radius": 0.5})
    assert vol.dims == (16, 16, 16) and vol.name == "sphere"
    assert make_synthetic({"kind": "slab", "axis": "x", "thickness": 1}).data.dtype == np.float32
    assert make_synthetic({"kind": "ramp", "size": 8.0}).dims == (8, 8, 8)  # JSON may send 8.0


@pytest.mark.parametrize("spec,param", [
    ({"kind": "blob"}, "kind"),
    ({}, "kind"),
    ({"kind": "sphere", "colour": 3}, "colour"),
    ({"kind": "sphere", "size": 1}, "size"),
    ({"kind": "sphere", "size": 10_000}, "size"),
    ({"kind": "sphere", "size": "big"}, "size"),
    ({"kind": "sphere", "size": True}, "size"),
    ({"kind": "sphere", "size": 8.5}, "size"),
    ({"kind": "sphere", "radius": -1}, "radius"),
    ({"kind": "sphere", "radius": float("nan")}, "radius"),
    ({"kind": "slab", "axis": "w"}, "axis"),
    ({"kind": "slab", "axis": 2}, "axis"),
    ({"kind": "shells", "n": 0}, "n"),
    ({"kind": "marschner_lobb", "fm": None}, "fm"),
])
def test_make_synthetic_errors_name_the_parameter(spec: dict, param: str) -> None:
    with pytest.raises(VolumeError, match=f"'{param}'"):
        make_synthetic(spec)
