"""Parameter spaces of the basis TFs: Table 3.1 ranges, unit cube ↔ parameters ↔ TF JSON, the LUT-aware step."""

from __future__ import annotations

import numpy as np
import pytest

from volserve.search.space import SPACES, TF_ENTRIES, space
from volserve.tf import TransferFunction


@pytest.mark.parametrize("kind", sorted(SPACES))
def test_unit_cube_round_trips_through_tf_json(kind):
    sp = space(kind)
    rng = np.random.default_rng(len(kind))
    for u in rng.random((50, sp.dim)):
        tf_json = sp.tf_json(u, colormap="ct", domain=(10.0, 250.0))
        tf = TransferFunction.from_json(tf_json)                  # what scene.update accepts
        assert tf.to_json()["basis"] == tf_json["basis"] and tf.colormap == "ct" and tf.domain == (10.0, 250.0)
        assert sp.from_basis_json(tf.basis.to_json()) == pytest.approx(u, abs=1e-9)
        x = np.linspace(0, 1, 33)
        alpha = tf.evaluate(10.0 + 240.0 * x)[:, 3]
        assert alpha == pytest.approx(sp.opacity(u, x))


def test_table_3_1_ranges():
    g = space("gaussian")
    lo, hi = g.basis_json(np.zeros(4)), g.basis_json(np.ones(4))
    assert (lo["mu"], lo["a"], lo["b"], hi["mu"], hi["sigma"], hi["a"], hi["b"]) == pytest.approx(
        (0.0, 0.5, 0.0, 1.0, 1.0, 1.0, 1 / 3))
    assert lo["sigma"] == pytest.approx(1 / 255)
    r = space("ramp").basis_json(np.array([0.2, 1.0, 1.0, 0.0]))
    assert r["b"] - r["a"] == pytest.approx(0.5) and r["c"] == pytest.approx(1 / 3)
    assert r["c"] + (r["b"] - r["a"]) * r["m"] == pytest.approx(0.0)            # a falling ramp ends at 0
    dg = space("double_gaussian").basis_json(np.zeros(6))
    assert dg["g1"]["a"] == pytest.approx(0.8) and dg["g1"]["b"] == 0.0 and dg["g2"]["b"] == 0.0
    rg = space("ramp_gaussian").basis_json(np.ones(6))
    assert rg["ramp"]["c"] == 0.0 and rg["ramp"]["b"] - rg["ramp"]["a"] == pytest.approx(0.2)
    assert rg["gaussian"]["b"] == 0.0


def test_outside_points_are_clipped_and_foreign_bases_refused():
    g = space("gaussian")
    assert g.basis_json(np.array([-1.0, 2.0, 0.5, 0.5])) == g.basis_json(np.array([0.0, 1.0, 0.5, 0.5]))
    with pytest.raises(ValueError):
        g.from_basis_json({"kind": "ramp", "a": 0, "b": 1})
    with pytest.raises(ValueError):
        space("spline")


def test_gradient_step_is_one_8bit_tf_entry_per_parameter():
    g = space("gaussian")
    h = g.gradient_step()
    widths = np.array([a.hi - a.lo for a in g.axes])
    assert h * widths == pytest.approx(np.full(4, 1 / (TF_ENTRIES - 1)))
    # Moving µ by that step moves the sampled opacity curve by exactly one entry of the search's TF.
    u = np.array([0.5, 0.1, 1.0, 0.0])
    x = np.linspace(0, 1, TF_ENTRIES)
    shifted = u.copy()
    shifted[0] += h[0]
    assert g.opacity(shifted, x)[1:] == pytest.approx(g.opacity(u, x)[:-1])
