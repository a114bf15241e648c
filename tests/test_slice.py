"""The slice renderer and windowed projections (issue 11 item 2) against numpy.

Oracles: the voxels themselves (nearest), exact trilinear interpolation in float64 at the point
where each pixel's ray meets the plane (linear, oblique planes, oriented volumes), the window
formula y = clamp((v - c)/w + 0.5, 0, 1) of proto/README.md, the colormaps of tf/colormaps.py,
numpy reductions for slabs and for the automatic window of projections.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from volserve.render.camera import Camera
from volserve.render.encode import linear_to_srgb
from volserve.render.options import OptionsError, RenderOptions
from volserve.render.plan import VolumeMeta, make_plan
from volserve.render.reference import render_reference, trilinear
from volserve.render.renderers.slice import plane_in_world
from volserve.render.scene import Scene, SceneError
from volserve.render.window import projection_window
from volserve.tf.colormaps import colormap
from volserve.volume import Volume
from volserve.volume.formats.orientation import axes_direction

RNG = np.random.default_rng(7)
DATA = RNG.integers(0, 4096, size=(9, 10, 12)).astype(np.uint16)   # (Z, Y, X): 12 x 10 x 9 voxels
SPACING = (1.1, 1.1, 1.7)   # square pixels in axial views (the oblique test takes its own)


def vol(data=DATA, spacing=SPACING, **kw) -> Volume:
    return Volume(data, spacing=spacing, **kw)


def facing(normal, up, width_world, height_world, center=(0.0, 0.0, 0.0)) -> Camera:
    """An orthographic camera looking along -normal at ``center``, ``height_world`` tall."""
    n = np.asarray(normal, dtype=np.float64)
    n /= np.linalg.norm(n)
    c = np.asarray(center, dtype=np.float64)
    return Camera(position=tuple(c + 100.0 * n), target=tuple(c), up=tuple(up), projection="orthographic",
                  height=float(height_world))


def slice_scene(camera: Camera, **render) -> Scene:
    render = {"renderer": "slice", "compositing": "average", **render}
    return Scene.from_json({"render": render}, default_camera=camera)


def grey_of(img: np.ndarray) -> np.ndarray:
    """The display grey level (0..1) of a linear frame: what its 8-bit sRGB encoding shows / 255.
    Windows give display values (a VOI LUT's output), stored as linear light (render/window.py)."""
    return linear_to_srgb(img[..., 0].astype(np.float64))


def window_y(v, c, w):
    return np.clip((np.asarray(v, dtype=np.float64) - c) / w + 0.5, 0.0, 1.0)


def pixel_points(camera: Camera, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    o, d = camera.rays(width, height)
    return o, d


def test_axis_slice_nearest_is_the_voxel_layer(renderer) -> None:
    """Axis z, index 4: one pixel per voxel of the layer, values exact through a window."""
    v = vol()
    nx, ny = v.dims[0], v.dims[1]
    cam = facing((0, 0, 1), (0, 1, 0), nx * SPACING[0], ny * SPACING[1])
    # Pixel centres land on voxel centres when the view is as wide as the voxels (aspect = nx s_x / ny s_y).
    c, w = 2000.0, 4096.0
    sc = slice_scene(cam, slice={"axis": "z", "index": 4, "interpolation": "nearest"}, window={"center": c, "width": w})
    img = renderer.render(sc, v, nx, ny)
    expect = window_y(DATA[4][::-1], c, w)     # image row 0 is the top: +y up
    assert np.abs(grey_of(img) - expect).max() < 2e-5
    assert (img[..., 3] == 1.0).all()


@pytest.mark.parametrize("interpolation", ["linear", "nearest"])
def test_oblique_plane_matches_trilinear_numpy(renderer, interpolation) -> None:
    """A tilted plane through an off-centre point: every covered pixel is the window of the value
    at the ray's hit point (trilinear or the nearest voxel), uncovered pixels are background."""
    spacing = (0.8, 1.1, 1.7)
    v = vol(spacing=spacing)
    normal = np.array([0.3, -0.5, 1.0])
    normal /= np.linalg.norm(normal)
    origin = np.array([0.6, -0.4, 0.9])
    cam = facing(normal, (0, 1, 0), 16, 16, center=origin)
    c, w = 1800.0, 3000.0
    sc = slice_scene(cam, slice={"origin": list(origin), "normal": list(normal), "interpolation": interpolation},
                     window={"center": c, "width": w}, background=[0.2, 0.0, 0.0, 1.0])
    W = H = 40
    img = renderer.render(sc, v, W, H)
    o, d = pixel_points(cam, W, H)
    t = ((origin - o) @ normal) / (d @ normal)
    p = o + t[:, None] * d
    half = v.extent / 2 + 0.5 * np.asarray(spacing)    # the edge voxels show whole
    inside = np.all(np.abs(p) <= half * (1 + 1e-4), axis=1)
    xi = p / np.array(spacing) + (np.array(v.dims) - 1) / 2
    if interpolation == "nearest":
        xi = np.clip(np.floor(xi + 0.5), 0, np.array(v.dims) - 1)
    val = trilinear(DATA.astype(np.float64), xi)
    expect = np.where(inside, window_y(val, c, w), linear_to_srgb(np.array(0.2))).reshape(H, W)
    got = grey_of(img)
    assert inside.mean() > 0.3
    # Nearest: a hit point within float rounding of a voxel boundary may take the neighbour.
    bad = np.abs(got - expect) > 1e-3
    assert bad.mean() < (0.02 if interpolation == "nearest" else 1e-9), bad.mean()
    assert np.abs(got - expect)[~bad].max() < 1e-3


def test_oriented_volume_slice_is_in_patient_space(renderer) -> None:
    """An RPI-stored volume (cthead's order): the axial plane through world z = 0 seen from above
    with anterior up is the voxel layer k = (n-1)/2 with i and j flipped as the direction says."""
    data = RNG.integers(0, 255, size=(7, 6, 5)).astype(np.uint8)
    v = vol(data, spacing=(1.0, 1.0, 1.0), direction=tuple(map(tuple, axes_direction("RPI"))))
    k = 3   # (7 - 1) / 2: the centre layer is world z = 0
    # Superior view: camera above (+z), up = anterior (-y). Screen right = patient right (-x) = +i;
    # screen up = anterior (-y) = -j (j runs posterior), so row 0 (top) is j = 0.
    cam = Camera(position=(0, 0, 50), target=(0, 0, 0), up=(0, -1, 0), projection="orthographic", height=6.0)
    sc = slice_scene(cam, slice={"origin": [0, 0, 0], "normal": [0, 0, 1], "interpolation": "nearest"},
                     window={"center": 127.5, "width": 255.0})
    img = renderer.render(sc, v, 5, 6)
    np.testing.assert_allclose(grey_of(img) * 255.0, data[k], atol=2e-3)
    # The same plane by voxel axis and index.
    sc2 = slice_scene(cam, slice={"axis": "z", "index": k, "interpolation": "nearest"}, window={"center": 127.5, "width": 255.0})
    np.testing.assert_allclose(renderer.render(sc2, v, 5, 6), img, atol=1e-6)
    point, normal = plane_in_world(sc2.render.slice, VolumeMeta.of(v))
    np.testing.assert_allclose(normal, (0, 0, -1), atol=1e-12)   # k runs inferior
    np.testing.assert_allclose(point, 0.0, atol=1e-12)


@pytest.mark.parametrize("name", ["hot", "viridis", "grayscale"])
def test_colormap_applies_to_the_windowed_value(renderer, name) -> None:
    v = vol()
    nx, ny = v.dims[0], v.dims[1]
    cam = facing((0, 0, 1), (0, 1, 0), nx * SPACING[0], ny * SPACING[1])
    c, w = 2048.0, 2048.0
    sc = slice_scene(cam, slice={"axis": "z", "index": 2, "interpolation": "nearest", "colormap": name},
                     window={"center": c, "width": w})
    img = renderer.render(sc, v, nx, ny)
    y = window_y(DATA[2][::-1], c, w)
    # The LUT holds the colormap at 256 entries, filtered linearly: within one entry's step.
    ramp = colormap(name)
    exact = ramp(y)
    tabled = np.stack([np.interp(y * 255, np.arange(256), ramp(np.linspace(0, 1, 256))[:, k]) for k in range(3)], -1)
    shown = linear_to_srgb(img[..., :3].astype(np.float64))   # colormaps are display colours
    assert np.abs(shown - tabled).max() < 1e-4
    assert np.abs(shown - exact).max() < 0.02


def test_auto_window_is_the_value_range_and_tf_mode_classifies(renderer) -> None:
    v = vol()
    nx, ny = v.dims[0], v.dims[1]
    cam = facing((0, 0, 1), (0, 1, 0), nx * SPACING[0], ny * SPACING[1])
    lo, hi = v.value_range
    sc = slice_scene(cam, slice={"axis": "z", "index": 1, "interpolation": "nearest"})
    assert sc.render.window == "auto"
    got = grey_of(renderer.render(sc, v, nx, ny))
    assert np.abs(got - (DATA[1][::-1] - lo) / (hi - lo)).max() < 2e-5
    tf = {"points": [{"x": 0, "rgba": [1, 0, 0, 0.0]}, {"x": 4095, "rgba": [0, 0, 1, 0.8]}], "domain": [0, 4095]}
    sc = Scene.from_json({"tf": tf, "render": {"renderer": "slice", "compositing": "average",
                                               "slice": {"axis": "z", "index": 1, "interpolation": "nearest",
                                                         "colormap": "tf"}}}, default_camera=cam)
    img = renderer.render(sc, v, nx, ny)
    t = DATA[1][::-1] / 4095.0
    a = 0.8 * t
    np.testing.assert_allclose(img[..., 3], a, atol=2e-3)
    np.testing.assert_allclose(img[..., 2], t * a, atol=2e-3)     # premultiplied blue
    np.testing.assert_allclose(img[..., 0], (1 - t) * a, atol=2e-3)


@pytest.mark.parametrize("compositing,reduce", [("mip", np.max), ("minip", np.min), ("average", np.mean)])
def test_thick_slab_reduces_along_the_normal(renderer, compositing, reduce) -> None:
    """A slab 4 voxel layers thick across z (samples at layer centres with step = one layer):
    the reduction of those layers per pixel."""
    data = RNG.integers(0, 255, size=(8, 5, 6)).astype(np.uint8)
    v = vol(data, spacing=(1.0, 1.0, 1.0))
    cam = facing((0, 0, 1), (0, 1, 0), 6, 5)
    # Plane at index 3.5 (between layers 3 and 4), 4 thick: samples at z-index 2, 3, 4, 5.
    sc = slice_scene(cam, compositing=compositing, step=1.0,
                     slice={"axis": "z", "index": 3.5, "thickness": 4.0, "interpolation": "nearest"},
                     window={"center": 127.5, "width": 255.0})
    img = renderer.render(sc, v, 6, 5)
    expect = reduce(data[2:6].astype(np.float64), axis=0)[::-1]
    np.testing.assert_allclose(grey_of(img) * 255.0, expect, atol=3e-3)


def test_crop_and_clip_planes_leave_background(renderer) -> None:
    v = vol()
    nx, ny = v.dims[0], v.dims[1]
    cam = facing((0, 0, 1), (0, 1, 0), nx * SPACING[0], ny * SPACING[1])
    sc = slice_scene(cam, slice={"axis": "z", "index": 4, "interpolation": "nearest"},
                     crop={"min": [0.5, 0, 0], "max": [1, 1, 1]}, clip_planes=[[0, 1, 0, 0]])
    img = renderer.render(sc, v, nx, ny)
    x = (np.arange(nx) - (nx - 1) / 2) * SPACING[0]
    y = ((ny - 1) / 2 - np.arange(ny)) * SPACING[1]
    keep = (x[None, :] >= -1e-9) & (y[:, None] >= -1e-9)
    assert (img[..., 3][~keep] == 0).all() and (img[..., 3][keep] == 1).all()


def test_slice_options_are_validated_with_paths() -> None:
    for render, path in (({"slice": {"axis": "w"}}, "/slice/axis"), ({"slice": {"normal": [0, 0, 0]}}, "/slice/normal"),
                         ({"slice": {"thickness": -1}}, "/slice/thickness"), ({"slice": {"origin": [1, 2]}}, "/slice/origin"),
                         ({"slice": {"colormap": "nope"}}, "/slice/colormap"), ({"slice": {"extra": 1}}, "/slice/extra"),
                         ({"window": {"center": 1, "width": 0}}, "/window/width"), ({"window": "bright"}, "/window"),
                         ({"renderer": "slice", "compositing": "extinction"}, "/compositing")):
        with pytest.raises(OptionsError) as e:
            RenderOptions.from_json(render)
        assert e.value.path == path, (render, e.value.path)
    with pytest.raises(SceneError) as e:
        Scene.from_json({"render": {"slice": {"interpolation": "cubic"}}})
    assert e.value.path == "/render/slice/interpolation"
    # slice merges field by field, window is replaced whole
    r = RenderOptions.from_json({"slice": {"axis": "y", "index": 2.0}}).merged({"slice": {"index": 3.0}})
    assert r.slice.axis == "y" and r.slice.index == 3.0
    assert RenderOptions().merged({"window": {"center": 1, "width": 2}}).merged({"window": "auto"}).window == "auto"


def test_a_slice_plan_needs_no_tf_table_and_a_camera_edit_rebuilds_nothing(renderer) -> None:
    v = vol()
    cam = facing((0, 0, 1), (0, 1, 0), 10, 10)
    sc = slice_scene(cam, slice={"axis": "z", "index": 4})
    plan = make_plan(sc, VolumeMeta.of(v), 32, 32)
    assert "tf_table" not in plan.kinds and {"volume_texture", "colormap_lut"} <= plan.kinds, plan.kinds
    renderer.render(sc, v, 32, 32)
    before = renderer.cache.stats()
    sc.update({"camera": {"height": 8.0}, "render": {"slice": {"index": 5.0}, "window": {"center": 10, "width": 20}}})
    renderer.render(sc, v, 32, 32)
    after = renderer.cache.stats()
    builds = lambda s: {k: v.get("builds", 0) for k, v in s.get("kinds", s).items() if isinstance(v, dict)}
    assert builds(after) == builds(before), (before, after)


# -- windowed projections ------------------------------------------------------------------------

def projection_scene(v: Volume, compositing: str, **render) -> Scene:
    from volserve.render.camera import view_camera
    return Scene.from_json({"render": {"compositing": compositing, "step": 0.7, "jitter": False, **render}},
                           default_camera=view_camera(v.extent, v.direction, "default"))


@pytest.mark.parametrize("compositing", ["mip", "minip", "average"])
def test_projection_auto_window_matches_numpy_and_the_reference(renderer, compositing) -> None:
    z, y, x = np.mgrid[0:24, 0:24, 0:24].astype(np.float64)
    r = np.sqrt((x - 11.5) ** 2 + (y - 11.5) ** 2 + (z - 11.5) ** 2)
    data = (np.clip(1 - r / 12, 0, 1) * 3000 + 100).astype(np.uint16)
    v = Volume(data)
    w = projection_window(data, compositing)
    parts = [getattr(data, {"mip": "max", "minip": "min"}.get(compositing, "mean"))(axis=a).ravel().astype(np.float64)
             for a in range(3)]
    ends = np.array([np.percentile(p, [1, 99]) for p in parts])
    lo, hi = np.median(ends[:, 0]), np.median(ends[:, 1])
    assert w.center == pytest.approx((lo + hi) / 2) and w.width == pytest.approx(hi - lo)
    sc = projection_scene(v, compositing)
    img = renderer.render(sc, v, 40, 40)
    ref = render_reference(sc, v, 40, 40)
    assert np.abs(img - ref).max() < 2e-3
    covered = ref[..., 3] > 0
    assert covered.mean() > 0.2 and (img[..., 3][covered] > 0.999).all()
    if compositing != "minip":   # the ball's minimum on every ray is its background
        assert img[..., 0][covered].std() > 0.05, "a windowed projection shows structure"


def test_minip_of_constant_background_is_grey_not_black(renderer) -> None:
    """Like aneurism: background on every ray. The projected values are all 0: the window centres
    on 0 and the box shows mid-grey (the data's honest picture), not black."""
    data = np.zeros((20, 20, 20), np.uint8)
    data[8:12, 8:12, 8:12] = 200
    v = Volume(data)
    img = renderer.render(projection_scene(v, "minip"), v, 32, 32)
    covered = img[..., 3] > 0.5
    assert covered.mean() > 0.2
    np.testing.assert_allclose(grey_of(img)[covered], 0.5, atol=1e-3)


def test_projection_window_modes(renderer) -> None:
    data = (np.arange(16 ** 3).reshape(16, 16, 16) % 251).astype(np.uint8)
    v = Volume(data)
    explicit = projection_scene(v, "average", window={"center": 100.0, "width": 50.0})
    img = renderer.render(explicit, v, 24, 24)
    np.testing.assert_allclose(img, render_reference(explicit, v, 24, 24), atol=2e-3)
    tf = {"points": [{"x": 0, "rgba": [0, 1, 0, 0.5]}, {"x": 255, "rgba": [0, 1, 0, 0.5]}]}
    by_tf = Scene.from_json({"tf": tf, "render": {"compositing": "mip", "window": "tf", "jitter": False}},
                            default_camera=explicit.camera)
    img = renderer.render(by_tf, v, 24, 24)
    covered = img[..., 3] > 0
    np.testing.assert_allclose(img[..., 1][covered], 0.5, atol=2e-3)   # the TF's colour and opacity, as before
    np.testing.assert_allclose(img[..., 0][covered], 0.0, atol=1e-6)
    crop = projection_scene(v, "mip", crop={"min": [0, 0, 0], "max": [0.5, 1, 1]})
    from volserve.render.window import cropped_block
    assert cropped_block(data, crop.render.crop).shape == (16, 16, 8)
    np.testing.assert_allclose(renderer.render(crop, v, 24, 24), render_reference(crop, v, 24, 24), atol=2e-3)
