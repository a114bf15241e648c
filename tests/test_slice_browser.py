"""Chromium tests of the slice views and the standard views (issue 11 items 2 and 4).

The server runs on a data folder made here: a 16x14x13 u8 grid whose voxels are known, an
oriented phantom (NIfTI, sform RIP) with a marker on its anterior face at the patient's right
and top, a CT DICOM series in Hounsfield units, and copies of cthead and the MR series for
the README screenshots. Oracles: the voxels (numpy), the window formula, view_camera.
"""

from __future__ import annotations

import base64
import shutil
from pathlib import Path

import nibabel
import numpy as np
import pytest

from browser_helpers import ARTIFACTS, ServerProcess, hash_for, chromium, new_page, open_viewer, wait_for_still
from test_orientation import RAS, TF, stored, write_dicom

from volserve.render.camera import view_camera
from volserve.volume.formats.orientation import axes_direction

pytestmark = pytest.mark.browser

DIMS = (16, 14, 13)   # X, Y, Z; odd Z: the centre plane is voxel layer 6
_k, _j, _i = np.mgrid[0:DIMS[2], 0:DIMS[1], 0:DIMS[0]]
GRID = ((7 * _i + 13 * _j + 29 * _k) % 256).astype(np.uint8)
GRID[0, 0, 0], GRID[-1, -1, -1] = 0, 255      # the full range is [0, 255]: window c 127.5, w 255 shows v


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory, datasets_dir):
    d = tmp_path_factory.mktemp("slice-data")
    np.save(d / "grid.npy", GRID)
    vol = stored(axes_direction("RIP"), spacing=(0.9, 1.1, 1.3))
    aff = np.eye(4)
    aff[:3, :3] = RAS @ (np.asarray(vol.direction) * np.asarray(vol.spacing))
    aff[:3, 3] = RAS @ np.asarray(vol.origin)
    img = nibabel.Nifti1Image(np.ascontiguousarray(np.rint(vol.data).astype(np.uint16).transpose(2, 1, 0)), aff)
    img.header.set_sform(aff, code=1)
    nibabel.save(img, d / "phantom.nii.gz")
    hu = (np.linspace(-1000, 1200, 10 * 12 * 14).reshape(14, 12, 10) + 1024).astype(np.uint16)
    write_dicom(d / "ct", hu, np.eye(3), (0.7, 0.7, 1.5), (0.0, 0.0, 0.0), slope=1.0, intercept=-1024.0)
    shutil.copy(datasets_dir / "cthead.nrrd", d / "cthead.nrrd")
    shutil.copytree(datasets_dir / "mr-series", d / "mr-series")
    return d


@pytest.fixture(scope="module")
def server(tmp_path_factory, data_dir):
    srv = ServerProcess.start(tmp_path_factory.mktemp("slice-state"), data_dir)
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def browser():
    with chromium() as browser:
        yield browser


@pytest.fixture()
def page(browser):
    with new_page(browser, 1400, 900) as page:
        yield page


def no_errors(page) -> None:
    shown = page.locator("#messages .msg.error").all_inner_texts()
    assert shown == [], f"errors shown to the person: {shown}"
    assert page.console_errors == [], page.console_errors


def slices_settled(page, timeout_ms: int = 120_000) -> None:
    """Every slice view shows a still of its newest scene state (the pushes are synchronous, so
    call this right after the gesture)."""
    try:
        page.wait_for_function("volserve.slices.inSync", timeout=timeout_ms, polling=50)
    except Exception as e:
        state = page.evaluate("""() => ({probing: volserve.slices.probing, views: volserve.slices.list.map((v) => ({
            name: v.plane.name, idle: v.scheduler.idle, settled: v.stream.settled, last: v.last, version: v.version}))})""")
        raise AssertionError(f"slice views not in sync: {state}") from e


def open_dataset(page, server, path: str, orientation: str | None = None, **state) -> None:
    ds = {"path": path, **({"orientation": orientation} if orientation else {})}
    open_viewer(page, server.url + hash_for({"dataset": ds, **state}))
    wait_for_still(page)
    slices_settled(page)


def voxel_world(i, j, k, dims=DIMS, spacing=(1.0, 1.0, 1.0)):
    """World point (LPS centred) of voxel (i, j, k) of an identity-oriented grid."""
    return [(i - (dims[0] - 1) / 2) * spacing[0], (j - (dims[1] - 1) / 2) * spacing[1], (k - (dims[2] - 1) / 2) * spacing[2]]


def shown_layer(page, view: str, k: int, step: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(grey levels on the canvas at the centres of layer k's voxels, the voxels) for view `view`."""
    pts = [(i, j) for j in range(0, DIMS[1], step) for i in range(0, DIMS[0], step)]
    got = page.evaluate("""([name, worlds]) => {
        const v = volserve.slices.byName[name];
        const ctx = v.canvas.getContext('2d');
        return worlds.map((w) => { const [x, y] = v.pixelOf(w);
            return ctx.getImageData(Math.floor(x), Math.floor(y), 1, 1).data[0]; });
    }""", [view, [voxel_world(i, j, k) for i, j in pts]])
    return np.array(got, dtype=np.int64), np.array([GRID[k, j, i] for i, j in pts], dtype=np.int64)


def test_slice_views_show_the_expected_slice_and_follow_the_gestures(server, page) -> None:
    open_dataset(page, server, "grid.npy")
    assert page.locator(".slice-view").count() == 3
    # Full range window (c 127.5, w 255): the grey level of a voxel is its value; nearest voxels.
    page.select_option("#slice-window-preset", "range")
    page.select_option("#slice-interpolation", "nearest")
    slices_settled(page)
    assert page.evaluate("volserve.slices.window") == {"center": 127.5, "width": 255}
    got, want = shown_layer(page, "axial", 6)
    assert np.abs(got - want).max() <= 1, (got, want)

    # Wheel up on the axial view: one voxel layer toward the viewer (inferior: layer 5).
    box = page.locator('.slice-view[data-plane="axial"] canvas.slice-canvas').bounding_box()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.wheel(0, -40)
    slices_settled(page)
    assert page.evaluate("volserve.slices.cursor")[2] == pytest.approx(-1.0)
    got, want = shown_layer(page, "axial", 5)
    assert np.abs(got - want).max() <= 1

    # Click on the sagittal view at voxel height k = 10: the crosshair moves there, the axial view follows.
    x, y = page.evaluate("(w) => volserve.slices.byName.sagittal.clientOf(w)", voxel_world(7.5, 4, 10))
    page.mouse.click(x, y)
    slices_settled(page)
    cursor = page.evaluate("volserve.slices.cursor")
    assert cursor[2] == pytest.approx(voxel_world(0, 0, 10)[2], abs=0.05)
    got, want = shown_layer(page, "axial", 10)
    assert np.abs(got - want).max() <= 1

    # The value under the pointer (volume.probe, data units) of voxel (3, 9, 10).
    x, y = page.evaluate("(w) => volserve.slices.byName.axial.clientOf(w)", voxel_world(3, 9, 10))
    page.mouse.move(x, y)
    page.wait_for_function("() => { const p = volserve.slices.lastProbe; return p && p.view === 'axial' && "
                           "Math.round(p.voxel[0]) === 3 && Math.round(p.voxel[1]) === 9; }", timeout=20_000)
    probe = page.evaluate("volserve.slices.lastProbe")
    assert probe["value"] == GRID[10, 9, 3]
    assert page.locator('.slice-view[data-plane="axial"] .slice-readout').inner_text().startswith(str(GRID[10, 9, 3]))

    # Right-drag on the coronal view: width grows with the horizontal drag, the level with upward drags.
    box = page.locator('.slice-view[data-plane="coronal"] canvas.slice-canvas').bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx, cy)
    page.mouse.down(button="right")
    page.mouse.move(cx - 60, cy - 40, steps=4)
    page.mouse.up(button="right")
    slices_settled(page)
    w = page.evaluate("volserve.slices.window")
    assert w["width"] < 255 and w["center"] > 127.5
    got, want = shown_layer(page, "axial", 10)
    expect = np.rint(255 * np.clip((want - w["center"]) / w["width"] + 0.5, 0, 1))
    assert np.abs(got - expect).max() <= 1, (w, got, expect)
    assert page.locator("#slice-wl").inner_text().startswith("W ")

    # Ruler: 8 voxels apart along x on the axial view is 8 mm.
    page.click("#slice-ruler")
    a = page.evaluate("(w) => volserve.slices.byName.axial.clientOf(w)", voxel_world(2, 5, 10))
    b = page.evaluate("(w) => volserve.slices.byName.axial.clientOf(w)", voxel_world(10, 5, 10))
    page.mouse.move(*a)
    page.mouse.down()
    page.mouse.move(*b, steps=5)
    page.mouse.up()
    assert page.evaluate("volserve.slices.byName.axial.rulerLength()") == pytest.approx(8.0, abs=0.15)
    assert "8.0" in page.locator('.slice-view[data-plane="axial"] .slice-readout').inner_text()
    # Only the value range windows for data that is not CT in Hounsfield units.
    assert page.eval_on_selector_all("#slice-window-preset option", "os => os.map(o => o.value)") == ["auto", "range"]
    no_errors(page)


def test_hu_window_presets_for_ct(server, page) -> None:
    open_dataset(page, server, "ct")
    options = page.eval_on_selector_all("#slice-window-preset option", "os => os.map(o => o.value)")
    assert {"brain", "bone", "lung", "abdomen"} <= set(options)
    page.select_option("#slice-window-preset", "lung")
    slices_settled(page)
    assert page.evaluate("volserve.slices.window") == {"center": -600, "width": 1500}
    scene = page.evaluate("""async () => (await volserve.rpc.call('scene.get', {id: volserve.slices.list[0].sceneId})).scene""")
    assert scene["render"]["renderer"] == "slice" and scene["render"]["window"] == {"center": -600.0, "width": 1500.0}
    no_errors(page)


def red_centroid(page):
    """(share, x, y) of red pixels on the 3D canvas, x right and y up in [-1, 1], or None."""
    return page.evaluate("""() => {
        const c = document.getElementById('view');
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0, sx = 0, sy = 0;
        for (let y = 0; y < c.height; y++) for (let x = 0; x < c.width; x++) {
            const i = 4 * (y * c.width + x);
            if (d[i] > 120 && d[i + 1] < 0.5 * d[i] && d[i + 2] < 0.5 * d[i]) { n++; sx += x; sy += y; }
        }
        if (n < 5) return null;
        return [n / (c.width * c.height), 2 * (sx / n + 0.5) / c.width - 1, 1 - 2 * (sy / n + 0.5) / c.height];
    }""")


def test_standard_views_show_the_expected_face(server, page) -> None:
    """The phantom (stored RIP, marker on its anterior face at the patient's right and top): the
    A button frames it as the server would and shows the marker upper left; P hides it; S shows
    it at the top, on the right (seen from above with the nose up)."""
    open_dataset(page, server, "phantom.nii.gz", tf=TF, render={"ert": 0.0})
    info = page.evaluate("volserve.session.info")
    assert info["orientation"]["axes"] == "RIP" and info["orientation"]["source"] == "nifti-sform"
    buttons = page.eval_on_selector_all(".viewbar .views button", "bs => bs.map(b => b.dataset.view)")
    assert set(buttons) == {"anterior", "posterior", "left", "right", "superior", "inferior"}
    extent = (np.asarray(info["dims"]) - 1) * np.asarray(info["spacing"])
    seen = {}
    for view in ("anterior", "posterior", "superior"):
        seq = page.evaluate("volserve.stats.last.seq")
        page.click(f'.viewbar .views button[data-view="{view}"]')
        wait_for_still(page, after_seq=seq)
        cam = page.evaluate("volserve.camera.toJSON()")
        expect = view_camera(extent, info["orientation"]["direction"], view)
        np.testing.assert_allclose(cam["position"], expect.position, rtol=1e-4, atol=1e-3)
        np.testing.assert_allclose(cam["up"], expect.up, atol=1e-5)
        seen[view] = red_centroid(page)
    front = seen["anterior"]
    assert front is not None and front[1] < -0.05 and front[2] > 0.05, seen
    assert seen["posterior"] is None, seen
    top = seen["superior"]
    assert top is not None and top[2] > 0.2 and top[1] > 0.05, seen
    no_errors(page)


def test_axes_picker_reopens_a_file_with_named_axes(server, page) -> None:
    """cthead's file names no space: it opens as LPS (face-down); the Axes picker (codes from
    server.hello) re-opens it as RPI, the server reports the request as the source, the link keeps it."""
    open_dataset(page, server, "cthead.nrrd")
    codes = page.evaluate("Array.from(document.querySelectorAll('#axes option')).map((o) => o.value)")
    hello = page.evaluate("volserve.caps.raw.orientation.axes_codes")
    assert codes == [""] + hello and len(hello) == 48
    info = lambda: page.evaluate("async () => (await volserve.rpc.call('volume.info', {id: volserve.session.volumeId})).orientation")  # noqa: E731
    assert info()["axes"] == "LPS" and info()["source"] == "default"
    page.select_option("#axes", "RPI")
    # The file is opened again: a new scene and stream (their frame numbers start over).
    page.wait_for_function("volserve.dataset && volserve.dataset.orientation === 'RPI'", timeout=120000)
    wait_for_still(page)
    got = info()
    assert got["axes"] == "RPI" and got["source"] == "request: RPI"
    page.wait_for_function("location.hash.length > 1")
    assert page.evaluate("volserve.dataset") == {"path": "cthead.nrrd", "orientation": "RPI"}
    no_errors(page)


@pytest.mark.parametrize("path,name", [("cthead.nrrd", "cthead"), ("mr-series", "mr-series")])
def test_readme_screenshots(server, page, path, name) -> None:
    """The page with the slice views on real data, for the README (test-artifacts/browser/).
    cthead's file carries no orientation: it is opened with its axes named (RPI)."""
    open_dataset(page, server, path, orientation="RPI" if name == "cthead" else None)
    if name == "cthead":   # the crosshair off-centre, a ruler on the axial view
        x, y = page.evaluate("(w) => volserve.slices.byName.coronal.clientOf(w)", [20.0, 0.0, 25.0])
        page.mouse.click(x, y)
        slices_settled(page)
        page.click("#slice-ruler")
        a = page.evaluate("(w) => volserve.slices.byName.axial.clientOf(w)", [-60.0, -20.0, 25.0])
        b = page.evaluate("(w) => volserve.slices.byName.axial.clientOf(w)", [55.0, -20.0, 25.0])
        page.mouse.move(*a)
        page.mouse.down()
        page.mouse.move(*b, steps=4)
        page.mouse.up()
        assert page.evaluate("volserve.slices.byName.axial.rulerLength()") == pytest.approx(115.0, abs=1.0)
    for v in ("axial", "coronal", "sagittal"):
        std = page.evaluate("""(name) => { const c = volserve.slices.byName[name].canvas;
            const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; let s = 0, s2 = 0;
            for (let i = 0; i < d.length; i += 4) { s += d[i]; s2 += d[i] * d[i]; }
            const n = d.length / 4; return Math.sqrt(s2 / n - (s / n) ** 2); }""", v)
        assert std > 20, f"{name} {v} view looks blank (std {std:.1f})"
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / f"slices-{name}.png"))
    no_errors(page)


def test_projections_are_windowed_and_follow_the_slice_window(server, page) -> None:
    """MinIP in the 3D view: the server's automatic window by default (not black), then the
    slices' window once the person picks it, moving with a right-drag on a slice view."""
    open_dataset(page, server, "cthead.nrrd", orientation="RPI")
    seq = page.evaluate("volserve.stats.last.seq")
    page.select_option("#compositing", "minip")
    wait_for_still(page, after_seq=seq)
    main = lambda: page.evaluate("async () => (await volserve.rpc.call('scene.get', {id: volserve.sceneId})).scene.render")  # noqa: E731
    assert main()["window"] == "auto"
    page.screenshot(path=str(ARTIFACTS / "minip-cthead.png"))
    bright = page.evaluate("""() => { const c = document.getElementById('view');
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; let n = 0;
        for (let i = 0; i < d.length; i += 4) if (d[i] > 60) n++; return n / (d.length / 4); }""")
    assert bright > 0.2, f"MinIP of cthead looks black ({100 * bright:.1f} % of pixels above grey 60)"
    seq = page.evaluate("volserve.stats.last.seq")
    page.select_option("#projection-window", "slices")
    wait_for_still(page, after_seq=seq)
    assert main()["window"] == page.evaluate("volserve.slices.window")
    box = page.locator('.slice-view[data-plane="axial"] canvas.slice-canvas').bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    seq = page.evaluate("volserve.stats.last.seq")
    page.mouse.move(cx, cy)
    page.mouse.down(button="right")
    page.mouse.move(cx + 40, cy + 30, steps=3)
    page.mouse.up(button="right")
    wait_for_still(page, after_seq=seq)
    slices_settled(page)
    w = page.evaluate("volserve.slices.window")
    assert main()["window"] == pytest.approx(w)
    no_errors(page)
