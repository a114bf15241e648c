"""The three splatters (thesis 2.5, ch. 5) against closed forms and the float64 reference, and their resources."""

from __future__ import annotations

import math

import numpy as np
import pytest

from volserve.render.camera import Camera, framing_camera
from volserve.render.plan import UNDER, InstancedSplats, VolumeMeta, make_plan
from volserve.render.reference import error_metrics, render_reference
from volserve.render.renderers import RENDERERS
from volserve.render.renderers.splat_passes import ADD, KAPPA
from volserve.render.scene import Scene, SceneError
from volserve.splat import kernels
from volserve.volume import Volume
from volserve.volume.synthetic import make_synthetic

SPLATTERS = ("splat_axis", "splat_view", "splat_layered")
W = H = 48


def _scene(tf, camera, renderer, **render) -> Scene:
    render = {"renderer": renderer, "ert": 0.0, "jitter": False, **render}
    return Scene.from_json({"tf": tf, "render": render}, default_camera=camera)


def _chord(o, d, lo, hi):
    with np.errstate(divide="ignore"):
        ta, tb = (lo - o) / d, (hi - o) / d
    t0 = np.maximum(np.minimum(ta, tb).max(1), 0)
    t1 = np.maximum(ta, tb).min(1)
    return np.maximum(t1 - t0, 0)


def test_the_table_lists_the_splatters_with_blend_compositing():
    for name in SPLATTERS:
        assert name in RENDERERS
        forms = RENDERERS[name].compositing
        assert forms[0] == "extinction" and len(forms) >= 2 and "mip" not in forms
    with pytest.raises(SceneError) as e:
        Scene.from_json({"render": {"renderer": "splat_layered", "compositing": "mip"}})
    assert e.value.path == "/render/compositing"


@pytest.mark.parametrize("name", SPLATTERS)
@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
@pytest.mark.parametrize("direction", [(0, 0, 1), (0.3, 0.5, 1.0)])
def test_homogeneous_slab_closed_form(renderer, name, projection, direction):
    """A slab of homogeneous medium (crop box): alpha = 1 - exp(-tau L), L each ray's chord.

    Normalised splatting reconstructs a constant exactly wherever a footprint reaches, and each
    sheet's ray segment is clipped to the box, so only float32 rounding remains (measured
    below 3e-6; bound 2e-5 as for slicing).
    """
    vol = Volume(np.full((33, 33, 33), 0.5, np.float32), name="const")
    a0 = 0.08
    tf = {"points": [{"x": 0.0, "rgba": [1, 0.5, 0.25, a0]}, {"x": 1.0, "rgba": [1, 0.5, 0.25, a0]}], "domain": [0, 1]}
    d = np.asarray(direction, dtype=np.float64) / np.linalg.norm(direction)
    if projection == "orthographic":
        cam = Camera(position=tuple(60 * d), target=(0, 0, 0), up=(0, 1, 0), projection="orthographic", height=40)
    else:
        cam = Camera(position=tuple(70 * d), target=(0, 0, 0), up=(0, 1, 0), fov=40)
    crop = {"min": [0.0, 0.0, 0.3], "max": [1.0, 1.0, 0.7]}
    img = renderer.render(_scene(tf, cam, name, crop=crop, step=0.75), vol, W, H)
    o, dirs = cam.rays(W, H)
    half = vol.extent / 2
    L = _chord(o, dirs, np.array([-half[0], -half[1], -half[2] + 0.3 * 2 * half[2]]),
               np.array([half[0], half[1], -half[2] + 0.7 * 2 * half[2]])).reshape(H, W)
    expect = 1 - np.exp(-(-math.log(1 - a0)) * L)
    assert expect.max() > 0.5
    np.testing.assert_allclose(img[..., 3], expect, atol=2e-5)
    np.testing.assert_allclose(img[..., 1], 0.5 * expect, atol=2e-5)


ML_TF = {"points": [{"x": 0.0, "rgba": [0.1, 0.2, 0.9, 0.0]}, {"x": 0.45, "rgba": [0.9, 0.5, 0.1, 0.05]},
                    {"x": 0.55, "rgba": [1.0, 0.9, 0.3, 0.2]}, {"x": 1.0, "rgba": [1, 1, 1, 0.2]}], "domain": [0, 1]}


@pytest.fixture(scope="module")
def ml_truth():
    """Marschner–Lobb, reference at step 1/16 with midpoint samples (the slicing test's ground truth)."""
    vol = make_synthetic({"kind": "marschner_lobb"})
    cam = framing_camera(vol.extent)
    return vol, cam, render_reference(_scene(ML_TF, cam, "raycast"), vol, W, H, step=1 / 16, jitter="midpoint")


#: Covered-pixel RMSE / max abs against the trilinear reference on Marschner–Lobb (41^3, fm 6):
#: measured (48^2, step 1) and the bound asserted. The splatters reconstruct with their own
#: kernels (the Gaussian blurs, the cubic interpolates), so the error is the method's, not
#: float noise: ray casting at the same step measures rmse 1.2e-3.
ML_BOUNDS = {"splat_axis": (5.5e-3, 0.05), "splat_view": (5.5e-3, 0.05), "splat_layered": (4.5e-3, 0.05)}


@pytest.mark.parametrize("name", SPLATTERS)
def test_marschner_lobb_against_the_reference(renderer, ml_truth, name):
    vol, cam, gt = ml_truth
    m = error_metrics(renderer.render(_scene(ML_TF, cam, name, step=1.0), vol, W, H), gt)
    rmse, max_abs = ML_BOUNDS[name]
    assert m["rmse_covered"] < rmse and m["max_abs"] < max_abs, m


@pytest.mark.parametrize("name", SPLATTERS)
def test_alpha_and_extinction_differ_and_extinction_is_closer(renderer, ml_truth, name):
    """Thesis Fig. 5.3: first-order alpha (a = min(tau len, 1)) against exponential extinction."""
    vol, cam, gt = ml_truth
    forms = RENDERERS[name].compositing
    alpha = [f for f in forms if f.startswith("alpha") and "corrected" not in f][0]
    ext = renderer.render(_scene(ML_TF, cam, name, step=1.0), vol, W, H)
    alp = renderer.render(_scene(ML_TF, cam, name, step=1.0, compositing=alpha), vol, W, H)
    assert np.abs(ext - alp).max() > 0.01
    assert error_metrics(ext, gt)["rmse"] < error_metrics(alp, gt)["rmse"]


def _phantom():
    vol = make_synthetic({"kind": "phantom", "size": 48})
    lo, hi = vol.value_range
    tf = {"points": [{"x": lo, "rgba": [0, 0, 0, 0]}, {"x": lo + 0.3 * (hi - lo), "rgba": [0, 0, 0, 0]},
                     {"x": lo + 0.35 * (hi - lo), "rgba": [1, 0.6, 0.2, 0.1]}, {"x": hi, "rgba": [1, 1, 1, 0.3]}]}
    return vol, tf, framing_camera(vol.extent)


@pytest.mark.parametrize("name", SPLATTERS)
def test_removing_transparent_voxels_changes_no_pixel(renderer, name):
    """The effective-splat rule (splat/buckets.py) drops voxels but no visible contribution."""
    vol, tf, cam = _phantom()
    a = renderer.render(_scene(tf, cam, name, skip_empty=True, step=1.0), vol, W, H)
    b = renderer.render(_scene(tf, cam, name, skip_empty=False, step=1.0), vol, W, H)
    assert a[..., 3].max() > 0.2
    np.testing.assert_allclose(a, b, atol=1e-5)


@pytest.mark.parametrize("name", SPLATTERS)
def test_opacity_culling_changes_the_image_by_less_than_ert(renderer, name):
    """A pixel stops taking splats once its transmittance is below ert, so what it misses is
    at most ert times the brightest premultiplied colour (1 unshaded); near-opaque TF."""
    vol, _, cam = _phantom()
    lo, hi = vol.value_range
    tf = {"points": [{"x": lo, "rgba": [0, 0, 0, 0]}, {"x": lo + 0.3 * (hi - lo), "rgba": [0, 0, 0, 0]},
                     {"x": lo + 0.35 * (hi - lo), "rgba": [1, 0.6, 0.2, 0.6]}, {"x": hi, "rgba": [1, 1, 1, 0.9]}]}
    ert = 0.02
    full = renderer.render(_scene(tf, cam, name, step=1.0, ert=0.0), vol, W, H)
    culled = renderer.render(_scene(tf, cam, name, step=1.0, ert=ert), vol, W, H)
    assert (full[..., 3] > 1 - ert).mean() > 0.05, "the test needs finished pixels"
    diff = np.abs(full - culled)
    assert diff.max() <= ert * 1.0001 and diff.max() > 0, diff.max()


@pytest.mark.parametrize("name", SPLATTERS)
def test_crop_clip_planes_and_background(renderer, name):
    vol, tf, cam = _phantom()
    crop = {"min": [0.1, 0.0, 0.2], "max": [1.0, 0.8, 1.0]}
    sc = _scene(tf, cam, name, clip_planes=[[1, 0, 0, 2.0]], crop=crop, step=0.5, background=[0.2, 0.3, 0.4, 1.0])
    img = renderer.render(sc, vol, W, H)
    ref = render_reference(sc, vol, W, H, step=1 / 8, jitter="midpoint")
    full = renderer.render(_scene(tf, cam, name, step=0.5, background=[0.2, 0.3, 0.4, 1.0]), vol, W, H)
    np.testing.assert_allclose(img[..., 3], 1.0, atol=1e-6)
    m = error_metrics(img, ref)
    assert m["rmse"] < 0.01, m
    assert np.abs(img - full).max() > 0.05, "clipping must change the image"


#: RMSE against the shaded reference (phantom 48^3 at 48^2, step 1): measured 0.021 (axis),
#: 0.022 (view), 0.0116 (layered); ray casting 0.0030. Shading multiplies the reconstruction's
#: difference from trilinear at material boundaries (the Gaussian's blur most), see
#: docs/BENCHMARKS.md for the images.
SHADED_RMSE = {"splat_axis": 0.032, "splat_view": 0.033, "splat_layered": 0.018}


@pytest.mark.parametrize("name", SPLATTERS)
def test_shading_lights_the_splats(renderer, name):
    """Normals from the gradient field (precomputed) or central differences agree; the lit image
    is much closer to the lit reference than to the unlit one, within the measured bound."""
    vol, tf, cam = _phantom()
    pre = renderer.render(_scene(tf, cam, name, step=1.0, shading=True, gradients="precomputed"), vol, W, H)
    fly = renderer.render(_scene(tf, cam, name, step=1.0, shading=True, gradients="on_the_fly"), vol, W, H)
    flat = renderer.render(_scene(tf, cam, name, step=1.0), vol, W, H)
    # Agree but for a few pixels where the gradient is nearly zero: the half-float field (scaled
    # by its peak) rounds tiny gradients to 0 (unlit) where central differences still light them.
    diff = np.abs(pre - fly)
    assert np.mean(diff > 2e-3) < 0.005 and diff.mean() < 1e-4 and diff.max() < 0.06, (diff.mean(), diff.max())
    assert np.abs(pre - flat).max() > 0.05
    ref = render_reference(_scene(tf, cam, name, step=1.0, shading=True), vol, W, H, step=1 / 8, jitter="midpoint")
    unlit = render_reference(_scene(tf, cam, name, step=1.0), vol, W, H, step=1 / 8, jitter="midpoint")
    e = error_metrics(pre, ref)["rmse"]
    assert e < SHADED_RMSE[name] and e < 0.5 * error_metrics(pre, unlit)["rmse"], e


# -- plans and resources ----------------------------------------------------------------------------

def _orbit_camera(vol, azimuth_deg, elevation_deg=10.0):
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    d = np.array([math.cos(e) * math.sin(a), math.sin(e), math.cos(e) * math.cos(a)])
    return {"position": list(120 * d), "target": [0, 0, 0], "up": [0, 1, 0]}


def test_plans_are_instanced_splats_then_composites_under():
    vol, tf, cam = _phantom()
    meta = VolumeMeta.of(vol)
    for name in SPLATTERS:
        plan = make_plan(_scene(tf, cam, name, step=1.0, shading=True), meta, 40, 30)
        splats = [p for p in plan.passes if isinstance(p.geometry, InstancedSplats)]
        comps = [p for p in plan.passes if p.name.startswith("composite")]
        assert splats and all(p.blend == ADD and p.clear == (0, 0, 0, 0) and p.target is not None for p in splats)
        assert comps and all(p.blend == UNDER for p in comps)
        assert plan.passes[-1].target is None and plan.passes[-1].name == "resolve"
        assert {"splat_buckets" if name != "splat_view" else "splat_view_buckets", "effective_splats",
                "splat_footprints", "splat_target", "tf_lut", "volume_texture", "gradient_field"} <= plan.kinds
    layered = make_plan(_scene(tf, cam, "splat_layered"), meta, 40, 30)
    comps = [p for p in layered.passes if p.name.startswith("composite")]
    assert len(comps) == vol.dims[2]   # one layer per voxel slice along the major axis (z here)
    assert all(p.uniforms["u_kappa"] == pytest.approx(KAPPA) for p in comps)
    targets = [p.target.slot for p in layered.passes if isinstance(p.geometry, InstancedSplats)]
    assert set(targets) == {"layer0", "layer1", "layer2"} and targets[:4] == ["layer2", "layer0", "layer1", "layer2"]
    # exactly one splat per voxel: every layer's splat pass draws only its own bucket
    ranges = [(p.geometry.lo, p.geometry.hi) for p in layered.passes if isinstance(p.geometry, InstancedSplats)]
    real = [r for r in ranges if r[0] <= r[1]]
    assert all(lo == hi for lo, hi in real) and sorted(lo for lo, _ in real) == list(range(vol.dims[2]))
    # the layers' neighbours are the other two slots of the round robin
    for p in comps:
        assert len({p.resources["u_prev"].slot, p.resources["u_sheet"].slot, p.resources["u_next"].slot}) == 3


def test_buckets_rebuild_only_when_the_major_axis_changes(renderer):
    """Orbit within a 45-degree sector: no bucket, effective-splat or footprint build. Crossing the
    boundary: one bucket build (the new axis), effective splats kept. A TF edit: new effective
    splats and buckets, the neighbourhood ranges kept. View-aligned sheets re-sort per view."""
    vol, tf, cam = _phantom()
    scene = _scene(tf, cam, "splat_layered", step=1.0)
    c = renderer.cache

    def frame(az):
        scene.update({"camera": _orbit_camera(vol, az)})
        renderer.render(scene, vol, 24, 24)

    frame(10.0)                           # z is the major axis
    before = c.builds.copy()
    for az in (15.0, 20.0, 30.0, 40.0):
        frame(az)
    assert (c.builds - before)["splat_buckets"] == 0 and (c.builds - before)["effective_splats"] == 0
    assert (c.builds - before)["splat_footprints"] == 0
    frame(50.0)                           # past 45 degrees: x is the major axis
    d = c.builds - before
    assert d["splat_buckets"] == 1 and d["effective_splats"] == 0
    before = c.builds.copy()
    frame(20.0)                           # back: z's buckets are still cached
    assert (c.builds - before)["splat_buckets"] == 0
    tf2 = {**tf, "points": [dict(p) for p in tf["points"]]}
    tf2["points"][2]["rgba"] = [1, 0.6, 0.2, 0.3]
    scene.update({"tf": tf2})
    before = c.builds.copy()
    renderer.render(scene, vol, 24, 24)
    d = c.builds - before
    assert d["effective_splats"] == 1 and d["splat_buckets"] == 1 and d["splat_neighbourhood"] == 0
    view = _scene(tf, cam, "splat_view", step=1.0)
    before = c.builds.copy()
    for az in (10.0, 12.0, 14.0):
        view.update({"camera": _orbit_camera(vol, az)})
        renderer.render(view, vol, 24, 24)
    assert (c.builds - before)["splat_view_buckets"] == 3


def test_layered_kappa_matches_the_kernel_and_splat_counts():
    """The composite's kappa is the kernel's; the buckets hold each effective voxel once."""
    assert KAPPA == pytest.approx(kernels.kappa())
    from volserve.render.resources import BuildContext, ResourceCache
    from volserve.splat.buckets import REACH_LAYERED, axis_buckets
    from volserve.splat.nodes import EffectiveSplats
    vol, tf, cam = _phantom()
    sc = _scene(tf, cam, "splat_layered")
    cache = ResourceCache()
    node = EffectiveSplats(sc.versions["tf"], vol.version, REACH_LAYERED)
    splats = cache.get(node, BuildContext(None, {vol.version: vol}, {sc.versions["tf"]: sc.tf}))
    assert 0 < splats.count < vol.data.size
    b = axis_buckets(splats.coords, vol.dims, 2)
    assert b.coords.shape[0] == splats.count and b.offsets[-1] == splats.count
    every = cache.get(EffectiveSplats(0, vol.version, -1), BuildContext(None, {vol.version: vol}, {}))
    assert every.count == vol.data.size


def test_the_light_cache_lights_splats(renderer):
    """render.illumination (issue 8's light cache, through common.illumination): the extinction
    model with a shadowed light and ambient occlusion changes every splatter's image, and the
    three splatters, reading one cache, agree on the AO term (render.output "ao")."""
    vol, tf, cam = _phantom()
    light = [{"type": "directional", "direction": [0.4, -0.6, -0.7], "space": "camera", "shadows": True}]

    def image(name, **render):
        sc = Scene.from_json({"tf": tf, "lights": light, "render": {"renderer": name, "ert": 0.0, "step": 1.0,
                                                                    "shading": True, **render}},
                             default_camera=cam)
        return renderer.render(sc, vol, W, H)

    ill = {"model": "extinction", "ao": {"enabled": True}}
    aos = {}
    for name in SPLATTERS:
        phong, ext = image(name), image(name, illumination=ill)
        assert np.abs(ext - phong).max() > 0.05, name
        aos[name] = image(name, illumination=ill, output="ao")
        assert aos[name][..., :3].max() <= 1.0 + 1e-5 and aos[name][..., 3].max() > 0.5
    for name in ("splat_axis", "splat_view"):
        assert error_metrics(aos[name], aos["splat_layered"])["rmse"] < 0.02, name


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_layered_splatting_matches_its_float64_model(renderer, projection):
    """splat_layered against splat/reference.py's float64 model of the same method (exact oriented
    footprints at each ray's shear, exact TF, float64 compositing): what is left is the GL
    implementation's discretisation (29^2 footprint images of 64^2, the shear of the ray through
    each voxel, float32), measured rmse 6e-5 (orthographic) / 1.4e-4 (perspective), a 25th of
    the method's own difference from the trilinear reference (3.4e-3 to 3.8e-3)."""
    from volserve.splat.reference import layered_model
    vol = make_synthetic({"kind": "marschner_lobb", "size": 33})
    d = np.array([0.35, 0.3, 1.0]) / np.linalg.norm([0.35, 0.3, 1.0])
    cam = Camera(position=tuple(5 * d), target=(0, 0, 0), up=(0, 1, 0), projection=projection, height=2.6, fov=30)
    sc = _scene(ML_TF, cam, "splat_layered")
    n = 32
    model = layered_model(sc, vol, n, n)
    gl = renderer.render(sc, vol, n, n)
    ref = render_reference(sc, vol, n, n, step=1 / 16, jitter="midpoint")
    impl = error_metrics(gl, model)
    method = error_metrics(model, ref)["rmse_covered"]
    assert impl["covered"] > 0.7
    assert impl["rmse_covered"] < 3e-4 and impl["max_abs"] < 4e-3, impl
    assert impl["rmse_covered"] < 0.1 * method, (impl, method)


def test_all_splat_variants_compile(renderer):
    """Every combination the splat planners can ask for links on this GL."""
    import itertools

    from volserve.render.shaders import source
    ctx = renderer.ctx
    n = 0
    for kernel in ("KERNEL_GAUSSIAN", "KERNEL_CUBIC"):
        for shading, pre, cull in itertools.product((False, True), (False, True), (False, True)):
            if pre and not shading:
                continue
            vdefs = {kernel: True, **({"SHADING": True} if shading else {}), **({"GRADIENT_PRECOMPUTED": True} if pre else {})}
            fdefs = {kernel: True, **({"SHADING": True} if shading else {}), **({"CULL": True} if cull else {})}
            ctx.program(vertex_shader=source("splat.vert", vdefs), fragment_shader=source("splat.frag", fdefs)).release()
            n += 1
    vert = source("splat_sheet.vert")
    for comp in ("EXTINCTION", "ALPHA_CORRECTED", "ALPHA_FIRST_ORDER"):
        for extra in ({}, {"LAYERED": True}, {"SHADING": True, "N_LIGHTS": 2}, {"LAYERED": True, "SHADING": True, "N_LIGHTS": 1},
                      {"LIGHT_OUTPUT": 2, "LIGHT_AO_SLOT": 0, "N_PACKS": 1},
                      {"LAYERED": True, "SHADING": True, "N_LIGHTS": 1, "LIGHT_MEDIUM": True, "LIGHT_AO_SLOT": 0,
                       "N_PACKS": 1, "LIGHT_FACTOR": True}):
            for planes in (0, 2):
                defs = {f"COMPOSITING_{comp}": True, **extra, **({"N_CLIP_PLANES": planes} if planes else {})}
                ctx.program(vertex_shader=vert, fragment_shader=source("splat_composite.frag", defs)).release()
                n += 1
    ctx.program(vertex_shader=source("fullscreen.vert"), fragment_shader=source("splat_resolve.frag")).release()
    assert n == 12 + 36


def test_layered_popping_at_a_45_degree_flip_is_the_methods(renderer):
    """Across the 45-degree flip of the layer axis (views 0.1 degree apart) splat_layered's image
    changes over 3x as much as the float64 reference's, and its float64 model changes as much
    as it does: the popping comes from the method (kappa is exact only for rays along the layer
    axis; at the flip the shear is 1 on both sides, along different axes), not from the GL
    implementation. Measured (Marschner–Lobb 33^3, 48^2, orthographic, elevation 20): GL 5.9e-3,
    model 5.8e-3, reference 0.9e-3, splat_axis 3.9e-3; at 20 degrees (no flip) all 1.5e-3."""
    from volserve.bench.splat import covered_change
    from volserve.splat.reference import layered_model
    vol = make_synthetic({"kind": "marschner_lobb", "size": 33})
    cam0 = framing_camera(vol.extent, direction=(0.0, 0.0, 1.0), projection="orthographic")
    n = 48
    scenes = [_scene(ML_TF, cam0.orbit(a, 20.0), "splat_layered") for a in (44.95, 45.05)]
    axes = [make_plan(sc, VolumeMeta.of(vol), n, n).passes[1].uniforms["u_sheet_n"] for sc in scenes]
    assert axes[0] != axes[1], "the two views must lie on either side of the flip"
    c_gl = covered_change(*[renderer.render(sc, vol, n, n) for sc in scenes])
    c_model = covered_change(*[layered_model(sc, vol, n, n) for sc in scenes])
    c_ref = covered_change(*[render_reference(sc, vol, n, n, step=1 / 16, jitter="midpoint") for sc in scenes])
    assert c_gl > 3 * c_ref, (c_gl, c_ref)
    assert abs(c_gl - c_model) < 0.1 * c_model, (c_gl, c_model)
