"""The desktop viewer's upload (client/volserve_client/viewer.py) against the real server, under Xvfb.

The file dialog's choice uploads and shows the volume (a frame that is not blank, the name in
the panel); a headerless file asks for its layout in a dialog; Cancel stops a big upload (the
client then sends volume.cancel: tests/test_upload_client.py checks the server keeps nothing). The starting preset follows the server's data-aware rule.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import DATASETS
from hu_phantom import hu_head
from test_viewer import display, grab_window, pixels, pump, server, settled  # noqa: F401 - fixtures, helpers

pytestmark = pytest.mark.e2e
tkinter = pytest.importorskip("tkinter", reason="this Python has no tkinter (Debian: apt-get install python3-tk)")


@pytest.fixture
def app(display: str, server: str, tmp_path: Path):  # noqa: F811 - the fixtures imported above
    from volserve_client.viewer import ViewerApp
    root = tkinter.Tk()
    viewer = ViewerApp(server, dataset="synthetic:sphere", size=(320, 240), shots_dir=tmp_path, root=root)
    assert pump(viewer, 60, lambda: settled(viewer)), viewer.message_var.get()
    yield viewer
    viewer.close()


def test_upload_from_the_file_dialog(app, monkeypatch, tmp_path):
    from tkinter import filedialog
    chosen = tmp_path / "neghip.nrrd"
    shutil.copy(DATASETS / "neghip.nrrd", chosen)
    monkeypatch.setattr(filedialog, "askopenfilenames", lambda **kw: (str(chosen),))
    before = app.frames_shown
    app.upload_file_button.invoke()
    assert pump(app, 60, lambda: app.dataset_var.get() == "neghip (uploaded)" and settled(app)
                and app.frames_shown > before), app.message_var.get()
    assert "neghip 64×64×64 u1" in app.root.title()
    img = pixels(app.photo)
    assert img.max() > 60 and len(np.unique(img.reshape(-1, 3), axis=0)) > 20
    assert not app.progress_frame.winfo_ismapped()
    assert app.message_var.get() == "", app.message_var.get()


def test_a_dicom_folder_and_a_ct_preset(app, monkeypatch, tmp_path):
    from tkinter import filedialog
    folder = tmp_path / "series"
    folder.mkdir()
    for f in sorted((DATASETS / "mr-series").glob("*.dcm"))[:8]:
        shutil.copy(f, folder / f.name)
    monkeypatch.setattr(filedialog, "askdirectory", lambda **kw: str(folder))
    app.upload_folder_button.invoke()
    assert pump(app, 90, lambda: app.dataset_var.get() == "series (uploaded)" and settled(app)), app.message_var.get()
    assert "512×512×8" in app.root.title() and app.preset_var.get() == ""      # MR: no CT preset
    np.save(tmp_path / "head.npy", hu_head(48))
    app.upload_files([tmp_path / "head.npy"])
    assert pump(app, 60, lambda: app.dataset_var.get() == "head (uploaded)" and settled(app)), app.message_var.get()
    assert app.preset_var.get() == "ct-bone"                                  # HU CT: the first CT preset


def test_a_raw_file_asks_for_its_layout(app, monkeypatch, tmp_path):
    from tkinter import simpledialog
    raw = tmp_path / "blob.dat_"
    (np.arange(24 * 20 * 16, dtype=np.uint16).reshape(16, 20, 24) % 900).astype(">u2").tofile(raw)
    asked = []
    monkeypatch.setattr(simpledialog, "askstring", lambda *a, **kw: asked.append(kw.get("initialvalue")) or "24 20 16 u2 big")
    app.upload_files([raw])
    assert pump(app, 60, lambda: app.dataset_var.get() == "blob.dat_ (uploaded)" and settled(app)), app.message_var.get()
    assert asked == ["64 64 64 u1"] and "24×20×16 u2" in app.root.title()


def test_cancel_an_upload(app, tmp_path, artifacts_dir, monkeypatch):
    import time

    import volserve_client.client as client_module
    stream = client_module._stream_chunks

    def slow(files, chunk):   # ~20 ms a chunk: the upload outlasts the click however fast the machine
        for piece in stream(files, chunk):
            time.sleep(0.02)
            yield piece
    monkeypatch.setattr(client_module, "_stream_chunks", slow)
    big = tmp_path / "big.npy"
    np.save(big, np.zeros((96, 512, 512), dtype=np.uint16))          # 48 MiB
    app.upload_files([big])
    assert pump(app, 30, lambda: app.progress_frame.winfo_ismapped() and app.progress_var.get() > 0)
    (artifacts_dir / "viewer").mkdir(parents=True, exist_ok=True)
    pump(app, 0.3)
    grab_window(app.root, artifacts_dir / "viewer" / "upload-progress.png")
    app.cancel_button.invoke()
    assert pump(app, 30, lambda: "cancelled" in app.message_var.get()), app.message_var.get()
    assert pump(app, 10, lambda: not app.progress_frame.winfo_ismapped())
    assert app.link._upload.cancelled()
