"""End to end: the Tk desktop viewer (client/volserve_client/viewer.py) against a real server.

Starts ``Xvfb`` (skips when it is not installed: ``apt-get install -y xvfb``) and
``python -m volserve serve`` as subprocesses, drives the viewer in-process with
``root.update()`` and checks frames, a drag, a preset switch, the ``s`` screenshot and
an error shown in the status line. Artifacts: test-artifacts/viewer/desktop.png (the
frame canvas as Tk holds it) and window.png (the whole window, grabbed from X).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
import pytest

from conftest import DATASETS, ROOT

pytestmark = pytest.mark.e2e
tkinter = pytest.importorskip("tkinter", reason="this Python has no tkinter (Debian: apt-get install python3-tk)")

SAMPLE_STEP = 8   # photo.get() is one Tcl call per pixel: sample a grid


@pytest.fixture(scope="session")
def display() -> Iterator[str]:
    """A private X server; Xvfb picks a free display number itself (-displayfd).

    Session-scoped: Tk keeps its X connection after ``destroy()``, so an Xvfb stopped while the
    process goes on ends the process at the next Tk call of another module (test_upload_viewer.py).
    """
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        pytest.skip("Xvfb is not installed (apt-get install -y xvfb): the viewer needs an X display")
    r, w = os.pipe()
    proc = subprocess.Popen([xvfb, "-displayfd", str(w), "-screen", "0", "1280x800x24", "-nolisten", "tcp"],
                            pass_fds=(w,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(w)
    try:
        with os.fdopen(r) as f:
            number = f.readline().strip()
        if not number:
            pytest.fail(f"Xvfb exited ({proc.wait(5)}) without reporting a display")
        old = os.environ.get("DISPLAY")
        os.environ["DISPLAY"] = f":{number}"
        yield f":{number}"
        if old is None:
            os.environ.pop("DISPLAY", None)
        else:
            os.environ["DISPLAY"] = old
    finally:
        proc.terminate()
        proc.wait(10)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """``volserve serve`` on a free port; yields the websocket URL once /healthz says ok."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    state = tmp_path_factory.mktemp("viewer-state")
    data = DATASETS if DATASETS.is_dir() else tmp_path_factory.mktemp("viewer-data")
    log = (state / "server.log").open("wb")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "server"), str(ROOT / "client")])}
    proc = subprocess.Popen([sys.executable, "-m", "volserve", "serve", "--host", "127.0.0.1", "--port", str(port),
                             "--data-dir", str(data), "--state-dir", str(state)],
                            cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while True:
            if proc.poll() is not None:
                pytest.fail(f"server exited with {proc.returncode}:\n{(state / 'server.log').read_text()[-3000:]}")
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=2) as resp:
                    if resp.status == 200:
                        break
            except OSError:
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"server not healthy after 60 s:\n{(state / 'server.log').read_text()[-3000:]}")
            time.sleep(0.2)
        yield f"ws://127.0.0.1:{port}/ws"
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()


@pytest.fixture
def app(display: str, server: str, tmp_path: Path):
    from volserve_client.viewer import ViewerApp

    root = tkinter.Tk()
    root.geometry("+0+0")
    viewer = ViewerApp(server, dataset="synthetic:marschner_lobb", size=(560, 400), shots_dir=tmp_path, root=root)
    yield viewer
    viewer.close()


def pump(app, seconds: float, until: Callable[[], bool] | None = None) -> bool:
    """Run the Tk loop for up to ``seconds``; True as soon as ``until()`` holds."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        app.root.update()
        if until is not None and until():
            return True
        time.sleep(0.005)
    return until is None


def settled(app) -> bool:
    """A still frame of the canvas's size showing the newest answered scene.update, nothing left to send."""
    h = app.last_header
    return (app.frames_shown > 0 and h.get("quality") == "still" and app.link._pending is None
            and (app.photo.width(), app.photo.height()) == app.canvas_size()
            and (app.link._updater is None or app.link._updater.done())
            and int(h.get("version") or 0) >= app.link.version)


def pixels(photo) -> np.ndarray:
    """A grid of the PhotoImage's pixels, (rows, cols, 3) uint8, read back with ``get``."""
    return np.array([[photo.get(x, y) for x in range(0, photo.width(), SAMPLE_STEP)]
                     for y in range(0, photo.height(), SAMPLE_STEP)], dtype=np.uint8)


def grab_window(root, path: Path) -> bool:
    """Write the whole window as PNG through Xlib's XGetImage (ctypes); False if Xlib is missing."""
    name = ctypes.util.find_library("X11")
    if not name:
        return False
    x11 = ctypes.CDLL(name)

    class XImage(ctypes.Structure):
        _fields_ = [(n, ctypes.c_int) for n in ("width", "height", "xoffset", "format")] + [
            ("data", ctypes.c_void_p)] + [(n, ctypes.c_int) for n in (
                "byte_order", "bitmap_unit", "bitmap_bit_order", "bitmap_pad", "depth", "bytes_per_line",
                "bits_per_pixel")]

    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XDefaultRootWindow.restype = ctypes.c_ulong
    x11.XDefaultRootWindow.argtypes = [ctypes.c_void_p]
    x11.XGetImage.restype = ctypes.POINTER(XImage)
    x11.XGetImage.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.c_int, ctypes.c_int, ctypes.c_uint,
                              ctypes.c_uint, ctypes.c_ulong, ctypes.c_int]
    dpy = x11.XOpenDisplay(None)
    if not dpy:
        return False
    root.update()
    x, y, w, h = root.winfo_rootx(), root.winfo_rooty(), root.winfo_width(), root.winfo_height()
    img = x11.XGetImage(dpy, x11.XDefaultRootWindow(dpy), x, y, w, h, 0xFFFFFFFF, 2)  # ZPixmap
    if not img or img.contents.bits_per_pixel != 32:
        x11.XCloseDisplay(ctypes.c_void_p(dpy))
        return False
    im = img.contents
    raw = np.frombuffer(ctypes.string_at(im.data, im.bytes_per_line * im.height), dtype=np.uint8)
    bgrx = raw.reshape(im.height, im.bytes_per_line // 4, 4)[:, :im.width]
    rgb = np.ascontiguousarray(bgrx[:, :, 2::-1])
    x11.XCloseDisplay(ctypes.c_void_p(dpy))
    ppm = b"P6\n%d %d\n255\n" % (rgb.shape[1], rgb.shape[0]) + rgb.tobytes()
    tkinter.PhotoImage(master=root, data=ppm, format="PPM").write(str(path), format="png")
    return True


def test_viewer_frames_drag_preset_screenshot(app, artifacts_dir: Path) -> None:
    out = artifacts_dir / "viewer"
    out.mkdir(parents=True, exist_ok=True)

    # 1. connected, opened, a still frame on the canvas that is not blank
    assert pump(app, 20, lambda: settled(app)), f"no still frame; status: {app.status_var.get()!r} " \
                                                f"{app.message_var.get()!r}"
    assert app.message_var.get() == "", app.message_var.get()
    w, h = app.canvas_size()
    assert (app.photo.width(), app.photo.height()) == (w, h), "frame not scaled to the canvas"
    first = pixels(app.photo)
    assert first.max() > 100, "frame is dark everywhere"
    assert len(np.unique(first.reshape(-1, 3), axis=0)) > 50, "frame has almost no distinct colours"
    corner = first[:3, :3].astype(int)
    assert np.abs(corner - first[first.shape[0] // 2, first.shape[1] // 2].astype(int)).max() > 50, \
        "centre and corner look the same: the volume is not in view"
    status = app.status_var.get()
    assert "render " in status and "fps" in status and "latency" in status, status
    assert "GL ?" not in status and "GL " in status, f"no GL renderer in the status line: {status}"

    # 2. left-drag orbit through real Tk events: interactive (smaller, upscaled) frames while
    #    dragging, a still after the release
    c = app.canvas
    interactive = 0
    c.event_generate("<ButtonPress-1>", x=100, y=100)
    for i in range(1, 100):
        c.event_generate("<B1-Motion>", x=100 + 3 * i, y=100 + (i % 20))
        n = app.frames_shown
        pump(app, 0.03)
        if app.frames_shown > n and app.last_header.get("quality") == "interactive":
            interactive += 1
            assert (app.photo.width(), app.photo.height()) == (w, h), "interactive frame not scaled up"
            assert app.last_header["width"] < w, "interactive frames should come at render.interactive.scale"
        if i >= 12 and interactive:
            break
    c.event_generate("<ButtonRelease-1>", x=100 + 3 * i, y=100)
    assert interactive, "no interactive frame while dragging"
    assert pump(app, 15, lambda: settled(app)), "no still frame after the drag"
    orbited = pixels(app.photo)
    diff = np.abs(orbited.astype(int) - first.astype(int)).mean()
    assert diff > 3, f"the drag did not change the frame (mean |Δ| {diff:.2f})"
    assert app.link.version > 0

    # 3. preset via the combobox: its TF and its render options (mip-grayscale: compositing mip)
    app.preset_box.set("mip-grayscale")
    app.preset_box.event_generate("<<ComboboxSelected>>")
    assert pump(app, 15, lambda: settled(app) and app.last_header.get("version", 0) >= app.link.version)
    assert app.compositing_var.get() == "mip"
    mip = pixels(app.photo)
    diff = np.abs(mip.astype(int) - orbited.astype(int)).mean()
    assert diff > 3, f"the preset did not change the frame (mean |Δ| {diff:.2f})"
    assert app.message_var.get() == "", app.message_var.get()
    app.photo.write(str(out / "desktop.png"), format="png")
    grab_window(app.root, out / "window.png")

    # 3b. every renderer server.hello lists is offered; switching to another one changes the frame
    names = [r.name for r in app.hello.renderers]
    assert list(app.renderer_box.cget("values")) == names and app.renderer_var.get() in names
    for other in [n for n in names if n != app.renderer_var.get()]:
        app.renderer_box.set(other)
        app.renderer_box.event_generate("<<ComboboxSelected>>")
        assert pump(app, 20, lambda: settled(app)), f"no still frame from {other}: {app.message_var.get()!r}"
        assert app.message_var.get() == "", app.message_var.get()
        assert app.compositing_var.get() in app.hello.renderer(other).compositing
        assert np.abs(pixels(app.photo).astype(int) - mip.astype(int)).max() > 0, f"{other} drew the same frame"

    # 4. "s": a PNG still at twice the canvas size
    app.root.focus_force()
    app.root.event_generate("<KeyPress-s>")
    assert pump(app, 20, lambda: app.last_saved is not None), f"no screenshot: {app.message_var.get()!r}"
    from volserve.render.encode import decode_image
    shot = decode_image(app.last_saved.read_bytes())
    assert shot.shape[:2] == (2 * h, 2 * w), shot.shape

    # 4b. a refused edit: the error is shown and the panel goes back to what the server holds
    step = app.render["step"]
    app._set_render(step=-1.0)
    assert pump(app, 10, lambda: "step" in app.message_var.get()), app.message_var.get()
    assert pump(app, 10, lambda: app.render["step"] == step and app.step_var.get() == step), app.render

    # 5. a server error lands in the status line, not in a traceback
    app.open_dataset("no/such/file.nrrd")
    assert pump(app, 10, lambda: "no/such/file.nrrd" in app.message_var.get())
    assert "no such file" in app.message_var.get(), app.message_var.get()
    assert app.status_var.get().startswith("render "), "the stats line should stay as it was"


def test_orbit_camera_is_the_web_turntable() -> None:
    """Same conventions as client/web/js/camera.js: azimuth 0 looks down −Z, orbit keeps the distance."""
    from volserve_client.viewer import OrbitCamera

    c = OrbitCamera()
    assert np.allclose(c.position, [0, 0, 3])
    c.orbit(100, 0)                       # drag right: the camera swings to −X (azimuth −0.8 rad)
    assert c.position[0] < 0 and np.isclose(np.linalg.norm(c.position), 3)
    c.orbit(0, 1e6)                       # elevation clamps at 89°, off the up axis
    assert np.isclose(c.elevation, np.radians(89))
    back = OrbitCamera.from_json(c.to_json())
    assert np.allclose(back.position, c.position, atol=1e-5)
    c.pan(10, 0, 100)
    assert np.isclose(float((c.target) @ (c.position - c.target)), 0, atol=1e-9), "pan must move across the view"


def test_png_frames_are_composited_over_the_background() -> None:
    from volserve.render.encode import encode_frame
    from volserve_client import Frame
    from volserve_client.viewer import BACKGROUND, frame_to_ppm

    rgba = np.zeros((4, 6, 4), np.float32)
    rgba[:, 3:] = [1.0, 1.0, 1.0, 1.0]     # right half opaque white, left half empty
    frame = Frame({"format": "png", "width": 6, "height": 4, "seq": 1}, encode_frame(rgba, "png"))
    ppm = frame_to_ppm(frame, size=(12, 8))
    header = b"P6\n12 8\n255\n"
    assert ppm.startswith(header)
    px = np.frombuffer(ppm[len(header):], np.uint8).reshape(8, 12, 3)
    assert (px[:, :4] == BACKGROUND).all() and (px[:, 8:] == 255).all()


def test_panel_choices_and_defaults_come_from_hello(display: str) -> None:
    """Renderers, their compositing forms and the default render options are server.hello's, not the viewer's."""
    from volserve_client import Datasets, Hello
    from volserve_client.viewer import ViewerApp

    root = tkinter.Tk()
    app = ViewerApp("ws://127.0.0.1:9/ws", size=(64, 48), root=root)   # nothing listens: no connection
    pushed: list[dict] = []
    app.link.push = pushed.append                                        # type: ignore[method-assign]
    try:
        hello = Hello("1.0", "test", {
            "renderers": [{"name": "raycast", "description": "ray casting", "compositing": ["extinction", "mip"]},
                          {"name": "slicing", "description": "3D texture slicing", "compositing": ["alpha"]}],
            "compositing": ["extinction", "mip", "alpha"], "limits": {},
            "defaults": {"render": {"renderer": "raycast", "compositing": "mip", "step": 0.75, "shading": True}}})
        app._handle(("connected", hello, Datasets([], []), []))
        assert list(app.renderer_box.cget("values")) == ["raycast", "slicing"]
        assert list(app.compositing_box.cget("values")) == ["extinction", "mip"]
        assert (app.renderer_var.get(), app.compositing_var.get()) == ("raycast", "mip")
        assert app.step_var.get() == 0.75 and app.shading_var.get() is True
        assert pushed == []                                              # showing defaults sends nothing
        app.set_renderer("slicing")                                      # mip is not a slicing form: alpha
        assert pushed == [{"render": {"renderer": "slicing", "compositing": "alpha"}}]
        assert list(app.compositing_box.cget("values")) == ["alpha"] and app.compositing_var.get() == "alpha"
        app.set_renderer("slicing")                                      # no change, no update
        assert len(pushed) == 1
    finally:
        app.close()
