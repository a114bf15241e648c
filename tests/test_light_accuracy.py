"""Light caches against their float64 twins and against the dense float64 reference (light/reference.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from volserve.light.ambient import ambient_oracle, shell_table
from volserve.light.geometry import Cut, LightGeometry, cache_grid
from volserve.light.gpu import read_texture
from volserve.light.nodes import AmbientCache, ExtinctionVolume, ShadowCache
from volserve.light.reference import DenseLight
from volserve.light.sat import sat_oracle
from volserve.light.shadows import cone_oracle
from volserve.render.camera import framing_camera
from volserve.render.resources import BuildContext
from volserve.render.scene import Scene
from volserve.tf import TransferFunction
from volserve.volume.synthetic import make_synthetic

TF_V = 880001   # a TF version for caches built outside a scene


@pytest.fixture(scope="module")
def phantom(renderer):
    vol = make_synthetic({"kind": "phantom", "size": 41})
    tf = TransferFunction.from_json({"preset": "ramp-grayscale"})
    ctx = BuildContext(renderer.ctx, volumes={vol.version: vol}, tfs={TF_V: tf})
    grid = cache_grid(vol.dims, vol.spacing, 0.5)
    tau = renderer.cache.get(ExtinctionVolume(TF_V, vol.version, grid.cells), ctx).values
    rgb = renderer.cache.get(ExtinctionVolume(TF_V, vol.version, grid.cells, "rgb"), ctx).values
    rng = np.random.default_rng(0)
    pts = np.stack([rng.integers(0, n + 1, 300) for n in grid.cells], axis=1)
    return {"vol": vol, "tf": tf, "ctx": ctx, "grid": grid, "d0": min(vol.spacing), "sat": sat_oracle(tau),
            "sat_rgb": tuple(sat_oracle(rgb[..., k]) for k in range(3)), "pts": pts}


def _at(cache: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return cache[pts[:, 2], pts[:, 1], pts[:, 0]]


def test_gl_ao_and_bleeding_equal_their_float64_twin(renderer, phantom):
    p = phantom
    for shells, radius, bleeding in ((1, 3.0, False), (3, 6.0, False), (5, 6.0, True)):
        gl = read_texture(renderer.cache.get(AmbientCache(TF_V, p["vol"].version, p["grid"].cells, shells, radius,
                                                          bleeding), p["ctx"]))
        half, w, _ = shell_table(p["grid"], radius * p["d0"], shells, p["d0"])
        want = ambient_oracle(p["sat"], p["grid"], half, w, p["sat_rgb"] if bleeding else None)
        assert np.abs(gl - want).max() <= 1e-6 * max(1.0, np.abs(want).max()), (shells, radius, bleeding)


def test_gl_cones_equal_their_float64_twin(renderer, phantom):
    p = phantom
    d = np.array([0.31, 0.83, 0.47])
    lights = [LightGeometry("directional", tuple(d / np.linalg.norm(d)), math.tan(math.radians(4.0))),
              LightGeometry("point", (0.1317, -0.2731, 0.0519), math.tan(math.radians(2.0))),      # inside the volume
              LightGeometry("area", (0.4, 1.7, 0.3), 0.0, (0.5, 0.0, 0.1), (0.0, 0.1, 0.6))]
    for light in lights:
        for spu, growth in ((20.0, 0.1), (50.0, 0.0)):
            node = ShadowCache(TF_V, p["vol"].version, p["grid"].cells, light, "cone", spu, growth)
            gl = _at(read_texture(renderer.cache.get(node, p["ctx"])), p["pts"])
            want = cone_oracle(p["sat"], p["grid"], light, spu, growth, p["d0"], p["pts"])
            assert np.abs(gl - want).max() <= 2e-5 * max(1.0, want.max()), (light.kind, spu)


def test_gl_cones_and_rays_with_a_cut_equal_their_float64_twins(renderer, phantom):
    """Crop box and an oblique clip plane: the cut τ volume (cell coverage) and the cone's kept interval
    (light_cut.glsl) against Cut.coverage / cone_oracle; shadow rays end at the cut faces."""
    p = phantom
    g = p["grid"]
    h = 0.5 * np.asarray(g.extent)
    cut = Cut(tuple(h * (-0.6, -0.5, -0.7)), tuple(h * (0.55, 0.6, 0.4)), ((0.3, -0.5, -0.8, 0.1 * h[0]),))   # rays towards the light leave through it
    tau_cut = renderer.cache.get(ExtinctionVolume(TF_V, p["vol"].version, g.cells, cut=cut), p["ctx"]).values
    tau = renderer.cache.get(ExtinctionVolume(TF_V, p["vol"].version, g.cells), p["ctx"]).values
    np.testing.assert_allclose(tau_cut, tau * cut.coverage(g), rtol=1e-6, atol=1e-9)
    assert 0.2 < (tau_cut.sum() / tau.sum()) < 0.8
    d = np.array([0.31, 0.83, 0.47])
    light = LightGeometry("directional", tuple(d / np.linalg.norm(d)), math.tan(math.radians(4.0)))
    node = ShadowCache(TF_V, p["vol"].version, g.cells, light, "cone", 50.0, 0.1, cut=cut)
    gl = _at(read_texture(renderer.cache.get(node, p["ctx"])), p["pts"])
    want = cone_oracle(sat_oracle(tau_cut), g, light, 50.0, 0.1, p["d0"], p["pts"], cut)
    assert np.abs(gl - want).max() <= 2e-5 * max(1.0, want.max())
    uncut = cone_oracle(p["sat"], g, light, 50.0, 0.1, p["d0"], p["pts"])
    assert np.abs(uncut - want).max() > 0.1          # the cut changes the shadows
    # Shadow rays end at the cut faces: against the dense reference of the same cut (DenseLight's τ = 0
    # outside the kept region), at the cache points inside it.
    ray = LightGeometry("directional", light.vector)
    every = np.stack(np.meshgrid(*(np.arange(n + 1) for n in g.cells), indexing="ij"), -1).reshape(-1, 3)
    pts = every[cut.inside(g.point_positions(every))][::7]
    gl = _at(read_texture(renderer.cache.get(ShadowCache(TF_V, p["vol"].version, g.cells, ray, "ray", 250.0, 0.0,
                                                         _lut_uniforms(p), cut), p["ctx"])), pts)
    x = g.point_positions(pts)
    inside = np.ones(len(pts), bool)
    # The dense rays cross the cut faces at arbitrary points, first order in their step: at 0.02 D0 their
    # own error is ~1.5e-4 RMSE here (0.01 halves it), well under the bound.
    want = DenseLight(p["vol"], p["tf"], cut).shadow_ray_depth(x, ray, step=0.02 * p["d0"])
    assert len(pts) > 100
    diff = np.exp(-gl[inside]) - np.exp(-want[inside])
    assert float(np.sqrt(np.mean(diff ** 2))) < 1e-3 and np.abs(diff).max() < 5e-3
    assert np.abs(np.exp(-want) - np.exp(-DenseLight(p["vol"], p["tf"]).shadow_ray_depth(x, ray))).max() > 0.1


def test_a_scene_cut_has_unit_normals_and_finite_coverage():
    """Clip planes of any valid normal, however small: the cut is the same half-space, its coverage finite."""
    from volserve.light.geometry import CacheGrid, scene_cut
    from volserve.render.options import RenderOptions
    from volserve.volume.synthetic import make_synthetic
    vol = make_synthetic({"kind": "sphere", "size": 16})
    for plane in ([0, 0, 1e-300, 0.0], [0, 0, 1e-300, 1e-5], [0, 3.0, 4.0, 1.0]):
        opts = RenderOptions.from_json({"clip_planes": [plane]})
        cut = scene_cut(opts, vol, np.eye(3))
        n = np.asarray(cut.planes[0][:3])
        assert abs(np.linalg.norm(n) - 1) < 1e-12
        cov = cut.coverage(CacheGrid((8, 8, 8), tuple(vol.extent)))
        assert np.isfinite(cov).all() and (cov >= 0).all() and (cov <= 1).all()
    assert scene_cut(RenderOptions.from_json({}), vol, np.eye(3)) is None


def _lut_uniforms(p) -> tuple:
    """The classification uniforms a planner gives a shadow-ray cache for the phantom's TF."""
    from volserve.render.plan import VolumeMeta
    from volserve.render.renderers import common
    scene = Scene.from_json({"tf": p["tf"].to_json()}, default_camera=framing_camera(p["vol"].extent))
    f = common.Feature()
    common.classification(scene, VolumeMeta.of(p["vol"]), f)
    return tuple(sorted((k, v) for k, v in f.uniforms.items() if k.startswith("u_lut") or k in ("u_inv_extent", "u_inv_ref_step")))


def test_ao_is_exactly_one_in_empty_space_and_exp_minus_tau_r_in_a_homogeneous_medium(renderer):
    # A small ball in a large empty volume: cache points whose neighbourhood holds no cell of it read 0 exactly.
    vol = make_synthetic({"kind": "sphere", "size": 48, "radius": 0.3})
    tf = TransferFunction.from_json({"points": [{"x": 0.0, "rgba": [1, 1, 1, 0]}, {"x": 0.5, "rgba": [1, 1, 1, 0]},
                                                {"x": 0.5, "rgba": [1, 1, 1, 0.1]}, {"x": 1.0, "rgba": [1, 1, 1, 0.1]}]})
    ctx = BuildContext(renderer.ctx, volumes={vol.version: vol}, tfs={TF_V + 1: tf})
    grid = cache_grid(vol.dims, vol.spacing, 0.5)
    d0 = min(vol.spacing)
    depth = read_texture(renderer.cache.get(AmbientCache(TF_V + 1, vol.version, grid.cells, 3, 4.0), ctx))
    half, _, radius = shell_table(grid, 4.0 * d0, 3, d0)
    pz, py, px = np.meshgrid(*(np.arange(n + 1) for n in grid.cells[::-1]), indexing="ij")
    pos = grid.point_positions(np.stack([px, py, pz], axis=-1))
    far = np.linalg.norm(pos, axis=-1) > 0.3 + np.sqrt(3) * (half[-1][0] + 1) * grid.cell[0]
    assert far.sum() > 1000
    assert np.all(depth[far] == 0.0) and np.all(np.exp(-depth[far]) == 1.0)
    # Deep inside a homogeneous medium every shell is full: exactly tau x radius (of the cells the shells are made of).
    slab = make_synthetic({"kind": "slab", "size": 40, "thickness": 3.0})
    flat = TransferFunction.from_json({"points": [{"x": 0, "rgba": [1, 1, 1, 0.1]}, {"x": 2, "rgba": [1, 1, 1, 0.1]}]})
    ctx = BuildContext(renderer.ctx, volumes={slab.version: slab}, tfs={TF_V + 2: flat})
    grid = cache_grid(slab.dims, slab.spacing, 0.5)
    d0 = min(slab.spacing)
    depth = read_texture(renderer.cache.get(AmbientCache(TF_V + 2, slab.version, grid.cells, 3, 4.0), ctx))
    half, _, radius = shell_table(grid, 4.0 * d0, 3, d0)
    inner = depth[half[-1][2]:-half[-1][2], half[-1][1]:-half[-1][1], half[-1][0]:-half[-1][0]]
    want = -math.log1p(-0.1) * radius / d0
    assert np.abs(inner - want).max() < 1e-5 * want


def test_caches_against_the_dense_reference(renderer, phantom):
    """Each approximation's error against the same model evaluated densely (bench light reports more)."""
    p = phantom
    dense = DenseLight(p["vol"], p["tf"])
    x = p["grid"].point_positions(p["pts"])
    gl = read_texture(renderer.cache.get(AmbientCache(TF_V, p["vol"].version, p["grid"].cells, 3, 4.0), p["ctx"]))
    ref = dense.ao_depth(x, 4.0 * p["d0"], directions=128)
    ao_rmse = float(np.sqrt(np.mean((np.exp(-_at(gl, p["pts"])) - np.exp(-ref)) ** 2)))
    d = np.array([0.3, 0.8, 0.52])
    light = LightGeometry("directional", tuple(d / np.linalg.norm(d)), math.tan(math.radians(5.0)))
    gl = _at(read_texture(renderer.cache.get(ShadowCache(TF_V, p["vol"].version, p["grid"].cells, light, "cone", 50.0,
                                                         0.1), p["ctx"])), p["pts"])
    cone_rmse = float(np.sqrt(np.mean((np.exp(-gl) - np.exp(-dense.cone_depth(x, light))) ** 2)))
    ray = LightGeometry("directional", light.vector)
    lut = _lut_uniforms(p)
    gl = _at(read_texture(renderer.cache.get(ShadowCache(TF_V, p["vol"].version, p["grid"].cells, ray, "ray", 250.0,
                                                         0.0, lut), p["ctx"])), p["pts"])
    ray_rmse = float(np.sqrt(np.mean((np.exp(-gl) - np.exp(-dense.shadow_ray_depth(x, ray))) ** 2)))
    print(f"factor RMSE vs dense: AO 3 shells {ao_rmse:.4f}, cone 50/unit {cone_rmse:.4f}, shadow ray 250/unit {ray_rmse:.5f}")
    assert ao_rmse < 0.02 and cone_rmse < 0.04 and ray_rmse < 1e-3


def test_bleeding_tints_the_ambient_light_with_the_medium_colour(renderer):
    """A red medium scatters red back: its neighbourhood's ambient red exceeds green and blue (Eq. 4.5 with albedo)."""
    vol = make_synthetic({"kind": "phantom", "size": 32})
    red = TransferFunction.from_json({"points": [{"x": 0.0, "rgba": [1, 0, 0, 0.0]}, {"x": 1.0, "rgba": [1, 0, 0, 0.5]}],
                                      "domain": list(vol.value_range)})
    ctx = BuildContext(renderer.ctx, volumes={vol.version: vol}, tfs={TF_V + 3: red})
    grid = cache_grid(vol.dims, vol.spacing, 0.5)
    out = read_texture(renderer.cache.get(AmbientCache(TF_V + 3, vol.version, grid.cells, 3, 4.0, True), ctx))
    tau, absorbed = out[..., 0], out[..., 1:]
    occluded = tau > 0.05
    assert occluded.sum() > 50
    assert np.all(absorbed[occluded][:, 0] < 1e-6 * tau[occluded] + 1e-7)        # red is not absorbed
    np.testing.assert_allclose(absorbed[occluded][:, 1], tau[occluded], rtol=1e-5)  # green and blue are
    np.testing.assert_allclose(absorbed[occluded][:, 2], tau[occluded], rtol=1e-5)


def test_spot_and_area_lights_shade_by_their_factors(renderer):
    vol = make_synthetic({"kind": "phantom", "size": 32})
    cam = framing_camera(vol.extent)

    def img(lights):
        sc = Scene.from_json({"tf": {"preset": "ramp-grayscale"}, "lights": lights,
                              "render": {"jitter": False, "illumination": {"model": "phong"}}}, default_camera=cam)
        return renderer.render(sc, vol, 32, 32)
    pos = [0.0, 0.0, 3.0]
    point = img([{"type": "point", "space": "world", "position": pos}])
    ambient = img([])
    # A spot of half aperture 90 degrees without falloff lights everything in front of it like the point.
    wide = img([{"type": "spot", "space": "world", "position": pos, "direction": [0, 0, -1], "spot_angle": 90,
                 "spot_falloff": 0.0}])
    np.testing.assert_allclose(wide, point, atol=2e-5)
    # Pointing away it lights nothing.
    away = img([{"type": "spot", "space": "world", "position": pos, "direction": [0, 0, 1], "spot_angle": 60}])
    np.testing.assert_allclose(away, ambient, atol=2e-5)
    # A narrow beam lights less than the point light, more than nothing.
    narrow = img([{"type": "spot", "space": "world", "position": pos, "direction": [0, 0, -1], "spot_angle": 5}])
    assert ambient.sum() < narrow.sum() < point.sum()
    # An area light facing the volume: the emitter cosine is at most 1.
    area = img([{"type": "area", "space": "world", "position": pos, "edge_u": [0.5, 0, 0], "edge_v": [0, 0.5, 0]}])
    assert ambient.sum() < area.sum() <= point.sum() + 1e-3
    edge_on = img([{"type": "area", "space": "world", "position": pos, "edge_u": [0.5, 0, 0], "edge_v": [0, 0, 0.5]}])
    assert edge_on.sum() < area.sum()
