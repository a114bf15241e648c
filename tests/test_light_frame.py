"""Whole lit colour frames (models phong_shadows, extinction) against the float64 frame reference.

The reference (render/reference.py with light/frame_reference.py) shades every ray sample by the
product's documented model (Eq. 4.8: k_a·C × AO or bleeding, each light's diffuse and specular ×
spot beam × area cosine × shadow, the isotropic medium where there is no gradient) with every term
evaluated densely (DenseLight: exact TF at the trilinear field, no τ volume, SAT or cache grid). The
cases live in bench/light.py (``FRAME_CASES``; ``volserve bench light --parts frame_error`` prints the
same rows): a 40³ ball over a floor (smooth tanh edges), 48² frames, covered-pixel RMSE at 120 seeded
covered pixels, the reference's ray step halved from 0.5 voxels until it changes by < 1/10 of the
error (converged_reference; 0.125-0.25), dense terms at 32 AO directions, 16 cone points, step D0/2
(doubling all three changed the three-light frame by 4e-4, a 25th of its error).

Each test asserts ``error with every term < tolerance < error against the reference without one
term / 2``, so a shader or cache that dropped (or froze) any one term fails, and that the error
shrinks when the cache cells do (it is the cache's, not the composition's).

Why the tolerances are what the cache allows (caches at cache_scale 1: one cell per voxel, 39³):
the light cache holds depths at cell corners, filtered linearly, so a factor's error is of first
order in the cell where the depth has a kink (shadow edges, grazing rays) — docs/BENCHMARKS.md
"Illumination" measures the factors at cache points against the same dense reference: cones
50/unit 0.020 RMSE and AO 3 shells 0.026 at 2 voxels per cell, shadow rays 0.001 (at points; the
frame adds the interpolation between them). A factor error δ moves a sample's colour by its weight
times δ: k_d·c·C ≈ 0.4 for a shadow, k_a·C ≈ 0.3 for AO here, so factor errors of 0.01-0.02 give
frame errors of 0.003-0.008, which is what is measured (2x-3x more at cache_scale 0.5, the default).
Tolerances are the measured errors x ~1.6, rounded up (the GL rounding is ~1e-5 of it).
"""

from __future__ import annotations

import pytest

from volserve.bench.light import FRAME_CASES, frame_error_case

#: case → (tolerance on the covered RMSE at cache_scale 1, measured on the 2-core VM / llvmpipe).
TOLERANCE = {
    "phong_shadows_sun": 0.004,          # measured 0.0021 (0.0070 at scale 0.5); without the shadow 0.081
    "extinction_ao_sun": 0.009,          # 0.0053 (0.0150); without AO 0.075, without the soft shadow 0.078
    "phong_shadows_three": 0.004,        # 0.0019 (0.0050); spot beam 0.119, inside point's shadow 0.044,
                                         # camera light's shadow 0.036, camera light's cache left at the
                                         # pre-orbit view 0.032
    "extinction_three": 0.012,           # 0.0076 (0.0111); spot 0.113, inside 0.039, camera 0.031, AO 0.072
    "extinction_bleeding_area": 0.012,   # 0.0077 (0.0127); plain AO for bleeding 0.063, area cosine 0.040,
                                         # shadow 0.100
    "extinction_medium": 0.012,          # 0.0075 (0.0062); unlit medium 0.146, AO 0.046, shadow 0.193
}


def _check(row: dict, tol: float, resolution_bound: bool = True) -> None:
    err = row["by_scale"][0]["rmse_covered"]
    coarse = row["by_scale"][1]["rmse_covered"]
    print(f"{row['case']}: covered RMSE {err:.4f} (cache_scale 0.5: {coarse:.4f}), reference step {row['gt_step']}, "
          f"without: " + ", ".join(f"{k} {v:.4f}" for k, v in row["without"].items()))
    assert row["converged"], row
    assert err < tol, row
    for term, gap in row["without"].items():
        assert gap > 2.0 * tol, (term, gap, tol)      # the tolerance is well below every term's own effect
    if resolution_bound:
        assert coarse > 1.3 * err, row                 # halving the cache resolution grows the error


def test_phong_shadows_one_directional_light_hard_shadow_cache_vs_dense_rays(renderer):
    """(a) Hard shadow rays (250/unit) into the cache against dense rays from every sample."""
    _check(frame_error_case(renderer, "phong_shadows_sun"), TOLERANCE["phong_shadows_sun"])


@pytest.mark.slow
def test_extinction_ao_and_one_soft_shadow(renderer):
    """(b) AO from 3 cube shells of the SAT against sampled-sphere AO; the SAT cone against the dense cone."""
    _check(frame_error_case(renderer, "extinction_ao_sun"), TOLERANCE["extinction_ao_sun"])


@pytest.mark.parametrize("case", ["phong_shadows_three", "extinction_three"])
@pytest.mark.slow
def test_three_lights_spot_inside_point_camera_fixed_after_an_orbit(renderer, case):
    """(c) A world spot, a world point light inside the volume, a camera-fixed directional light, all
    shadowed; rendered after an orbit (the camera light's cache must follow the camera, the world
    lights' stay) with the volume's axes rotated from world (light positions, beams in the volume frame)."""
    _check(frame_error_case(renderer, case), TOLERANCE[case])


@pytest.mark.slow
def test_bleeding_with_an_area_light(renderer):
    """(d) Colour bleeding (τ(1 − C) per channel from the τ and τ·C SATs) and an area light's cosine and shadow."""
    _check(frame_error_case(renderer, "extinction_bleeding_area"), TOLERANCE["extinction_bleeding_area"])


@pytest.mark.slow
def test_gradient_free_medium_is_lit_isotropically(renderer):
    """(e) A homogeneous fog filling the box: no gradient anywhere, k_a·AO + k_d·shadow (LIGHT_MEDIUM).

    Here the error does not shrink with the cells: it is mostly the AO shells' shape, their radius
    rounded to whole cells (the nominal 4 voxels is 3.72 at one cell per voxel: against a reference of
    that radius the error falls from 0.0075 to 0.0049) and cubes, not balls, near the box faces."""
    _check(frame_error_case(renderer, "extinction_medium"), TOLERANCE["extinction_medium"], resolution_bound=False)


def test_every_case_is_tested():
    assert set(TOLERANCE) == set(FRAME_CASES)


def test_phong_spot_and_area_lights_match_the_reference_sample_for_sample(renderer):
    """Model phong with a spot and an area light: the reference applies their factors (it used to light
    them as bare point lights: 0.15 covered RMSE against GL here), same samples as GL to rounding."""
    import numpy as np

    from volserve.bench.light import FRAME_AREA, FRAME_LIGHTS, FRAME_MATERIAL, FRAME_TF, frame_volume
    from volserve.render.camera import framing_camera
    from volserve.render.reference import error_metrics, render_reference
    from volserve.render.scene import Scene
    vol = frame_volume()
    lights = [{**lt, "shadows": False} for lt in (FRAME_LIGHTS[0], FRAME_AREA, FRAME_LIGHTS[1])]
    sc = Scene.from_json({"tf": FRAME_TF, "lights": lights, "render": {
        "step": 0.7, "jitter": True, "seed": 5, "ert": 0.0, "material": FRAME_MATERIAL,
        "illumination": {"model": "phong"}}}, default_camera=framing_camera(vol.extent, direction=(0.2, -1.0, 0.6)))
    img = renderer.render(sc, vol, 40, 40)
    ref = render_reference(sc, vol, 40, 40)
    m = error_metrics(img, ref)
    bare = render_reference(Scene.from_json({**sc.to_json(), "lights": [
        {k: v for k, v in lt.items() if k in ("type", "space", "position", "color", "intensity")} | {"type": "point"}
        for lt in lights]}, default_camera=sc.camera), vol, 40, 40)
    print(f"phong spot+area+point: max abs {m['max_abs']:.2e}, covered RMSE {m['rmse_covered']:.2e}; "
          f"as bare point lights {error_metrics(img, bare)['rmse_covered']:.3f}")
    assert np.isfinite(img).all() and m["max_abs"] < 2e-3, m
    assert error_metrics(img, bare)["rmse_covered"] > 0.02
