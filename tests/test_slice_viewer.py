"""The desktop viewer's slice views (client/volserve_client/slices.py) against a real server, under Xvfb.

Oracle: the values the server's own probe (volume/probe.py, trilinear in float64) gives at the
world point of a pixel centre, mapped by the window formula; the crosshair's plane math.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import DATASETS
from test_viewer import display, grab_window, pump, server  # noqa: F401 - fixtures

from volserve.volume.probe import probe
from volserve.volume.readers import open_volume

pytestmark = pytest.mark.e2e
tkinter = pytest.importorskip("tkinter", reason="this Python has no tkinter (Debian: apt-get install python3-tk)")

DATASET = "neghip.nrrd"


@pytest.fixture
def app(display, server, tmp_path):  # noqa: F811
    if not (DATASETS / DATASET).exists():
        pytest.skip(f"{DATASET} not in the shared datasets")
    from volserve_client.viewer import ViewerApp
    root = tkinter.Tk()
    viewer = ViewerApp(server, dataset=DATASET, size=(420, 320), shots_dir=tmp_path, root=root)
    yield viewer
    viewer.close()


def shown(app) -> dict[str, int]:
    return dict(app.slice_panel.frames_shown)


def stills(app) -> bool:
    """Every slice view shows a full-quality frame (a coarse preview may come first)."""
    h = app.slice_panel.headers
    return len(h) == 3 and all(x.get("quality") == "still" for x in h.values())


def grey_at(app, name: str, x: int, y: int) -> int:
    return int(app.slice_panel.photos[name].get(x, y)[0])


def expected_grey(app, vol, name: str, x: int, y: int) -> int:
    view = app.link.slices.views[name]
    w, h = view.size
    p = view.world_at(2 * (x + 0.5) / w - 1, 1 - 2 * (y + 0.5) / h, app.link.slices.cursor)
    value = probe(vol, [p])["values"][0]
    win = app.link.slices.window
    return int(np.rint(255 * np.clip((value - win["center"]) / win["width"] + 0.5, 0, 1)))


def test_desktop_slice_views_show_and_follow_the_crosshair(app, artifacts_dir) -> None:
    vol = open_volume(DATASETS / DATASET)
    assert pump(app, 60, lambda: stills(app)), f"no slice stills: {app.slice_panel.headers} {app.message_var.get()!r}"
    pump(app, 0.5)
    assert app.message_var.get() == "", app.message_var.get()
    pts = [(40, 50), (110, 100), (150, 60), (90, 150)]
    for name in ("axial", "coronal", "sagittal"):
        got = [grey_at(app, name, x, y) for x, y in pts]
        want = [expected_grey(app, vol, name, x, y) for x, y in pts]
        assert np.abs(np.subtract(got, want)).max() <= 1, (name, got, want)
    assert app.slice_panel.window_var.get().startswith("W ")

    # The wheel moves the axial plane one voxel toward the viewer (inferior); the frame follows.
    before = shown(app)["axial"]
    z0 = app.link.slices.cursor[2]
    app.slice_panel.wheel("axial", 1)
    assert pump(app, 30, lambda: shown(app)["axial"] > before and abs(app.link.slices.cursor[2] - (z0 - 1)) < 1e-9)
    pump(app, 1.0)
    assert pump(app, 30, lambda: stills(app))
    got = [grey_at(app, "axial", x, y) for x, y in pts]
    want = [expected_grey(app, vol, "axial", x, y) for x, y in pts]
    assert np.abs(np.subtract(got, want)).max() <= 1, (got, want)

    # A click on the coronal view moves the crosshair there: the axial plane takes its height.
    link = app.link.slices
    cor = link.views["coronal"]
    app.link.submit(link.move_cursor("coronal", 0.2, 0.5), "crosshair")
    target = cor.world_at(0.2, 0.5, link.cursor)
    assert pump(app, 30, lambda: abs(link.cursor[2] - target[2]) < 1e-6)
    before = shown(app)["axial"]
    assert pump(app, 30, lambda: shown(app)["axial"] > before)
    pump(app, 1.0)
    assert pump(app, 30, lambda: stills(app))
    got = [grey_at(app, "axial", x, y) for x, y in pts]
    want = [expected_grey(app, vol, "axial", x, y) for x, y in pts]
    assert np.abs(np.subtract(got, want)).max() <= 1, (got, want)
    out = artifacts_dir / "viewer"
    out.mkdir(parents=True, exist_ok=True)
    grab_window(app.root, out / "slices.png")   # the window with its slice views, to look at
