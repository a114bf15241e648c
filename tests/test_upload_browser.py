"""Uploads from the web page in headless Chromium against the real server.

A file chosen in the picker renders exactly like the same file opened from the list; a DICOM
folder goes up as its slices; a headerless raw file asks for its layout; cancel stops an
upload with nothing left on the server; a refused upload says why in words.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from browser_helpers import (ARTIFACTS, ServerProcess, canvas_signature, hash_for, chromium, new_page, open_viewer,
                             signature_difference, wait_for_still)

pytestmark = pytest.mark.browser

DATASET = "neghip.nrrd"


@pytest.fixture(scope="module")
def server(tmp_path_factory, datasets_dir):
    srv = ServerProcess.start(tmp_path_factory.mktemp("upload-browser"), datasets_dir)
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


def _errors(page) -> list[str]:
    return page.locator("#messages .msg.error").all_inner_texts()


def _open(page, server, dataset=DATASET, preset="gaussian-viridis"):
    open_viewer(page, server.url + hash_for({"dataset": {"path": dataset}, "preset": preset}))
    return wait_for_still(page)


def test_a_picked_file_uploads_and_renders_like_the_listed_one(server, page, datasets_dir):
    first = _open(page, server)
    listed = canvas_signature(page)
    page.locator("#upload-button").click()
    assert page.locator("#upload-menu").is_visible()
    page.set_input_files("#upload-files", str(datasets_dir / DATASET))
    wait_for_still(page, after_seq=None)
    page.wait_for_function("volserve.dataset && volserve.dataset.upload !== undefined", timeout=60_000)
    got = wait_for_still(page)
    assert got["subscription"] != first["subscription"]
    assert "neghip" in page.locator("#volume-info").inner_text() and "64×64×64" in page.locator("#volume-info").inner_text()
    assert "uploaded" in page.locator("#dataset option:checked").inner_text()
    # Same voxels, same preset (the page keeps a preset that fits): the same picture.
    assert page.evaluate("volserve.presetName") == "gaussian-viridis"
    uploaded = canvas_signature(page)
    assert uploaded["distinct"] > 16
    assert signature_difference(listed, uploaded) < 0.01
    assert page.locator("#upload-progress").is_hidden()
    page.screenshot(path=str(ARTIFACTS / "upload-file.png"))
    assert _errors(page) == [] and page.console_errors == []


def test_a_dicom_folder_uploads_as_one_volume(server, page, datasets_dir, tmp_path):
    folder = tmp_path / "mr-head"
    folder.mkdir()
    for f in sorted((datasets_dir / "mr-series").glob("*.dcm"))[:10]:
        shutil.copy(f, folder / f.name)
    _open(page, server)
    page.set_input_files("#upload-folder", str(folder))
    page.wait_for_function("volserve.dataset && volserve.dataset.upload && volserve.dataset.upload.name === 'mr-head'",
                           timeout=90_000)
    wait_for_still(page)
    assert "512×512×10" in page.locator("#volume-info").inner_text()
    assert canvas_signature(page)["distinct"] > 8
    assert _errors(page) == [] and page.console_errors == []


def test_a_raw_file_asks_for_its_layout(server, page, tmp_path):
    z, y, x = np.mgrid[0:20, 0:24, 0:28]
    ball = ((((x - 14) ** 2 + (y - 12) ** 2 + (z - 10) ** 2) < 64) * 200).astype(np.uint8)
    path = tmp_path / "ball.bin"
    path.write_bytes(b"\0" * 16 + ball.tobytes())
    _open(page, server)
    page.set_input_files("#upload-files", str(path))
    dialog = page.locator("#raw-form")
    dialog.wait_for(state="visible")
    assert page.locator("#raw-ok").is_disabled()            # 64³ u1 is not this file's size
    for axis, n in zip("xyz", (28, 24, 20)):
        page.fill(f"#raw-{axis}", str(n))
    page.select_option("#raw-dtype", "u1")
    page.fill("#raw-offset", "16")
    page.fill("#raw-sz", "2")
    assert page.locator("#raw-ok").is_enabled()
    page.click("#raw-ok")
    page.wait_for_function("volserve.dataset && volserve.dataset.upload && volserve.dataset.upload.name === 'ball'",
                           timeout=60_000)
    wait_for_still(page)
    info = page.evaluate("volserve.session.info")
    assert info["dims"] == [28, 24, 20] and info["spacing"] == [1, 1, 2] and info["value_range"] == [0, 200]
    assert _errors(page) == [] and page.console_errors == []


def test_cancel_stops_an_upload_and_the_server_keeps_nothing(server, page, tmp_path):
    big = tmp_path / "big.npy"
    np.save(big, np.random.default_rng(1).integers(0, 255, size=(128, 512, 512), dtype=np.uint8))  # 32 MiB
    _open(page, server)
    before = page.locator("#volume-info").inner_text()
    # A slow uplink (DevTools throttling applies to the websocket too): 32 MiB take ~16 s.
    cdp = page.context.new_cdp_session(page)
    cdp.send("Network.enable")
    cdp.send("Network.emulateNetworkConditions", {"offline": False, "latency": 0, "downloadThroughput": -1,
                                                  "uploadThroughput": 2 * 1024 * 1024})
    page.set_input_files("#upload-files", str(big))
    page.wait_for_function("volserve.upload.job && volserve.upload.job.upload", timeout=30_000, polling=10)
    upload_id = page.evaluate("volserve.upload.job.upload")
    assert page.locator("#upload-progress").is_visible()
    page.wait_for_function("volserve.upload.bar.value > 0", timeout=30_000)
    assert " of " in page.locator("#upload-bytes").inner_text()
    page.screenshot(path=str(ARTIFACTS / "upload-progress.png"))
    page.click("#upload-cancel")
    page.wait_for_function("!volserve.upload.busy", timeout=30_000)
    page.wait_for_selector("#messages .msg:has-text('cancelled')")
    assert page.locator("#upload-progress").is_hidden()
    assert page.locator("#volume-info").inner_text() == before          # still the volume it showed
    code = page.evaluate("""(id) => volserve.rpc.call('volume.cancel', {upload: id}).then(() => 0, (e) => e.code)""", upload_id)
    assert code == -32001                                                 # the upload is gone on the server
    uploads = server.state_dir / "uploads"
    assert not uploads.exists() or [p for p in uploads.rglob("*") if p.is_file()] == []
    assert _errors(page) == [] and page.console_errors == []


def test_a_refused_upload_says_why_in_words(server, page, datasets_dir):
    _open(page, server)
    page.set_input_files("#upload-files", str(sorted((datasets_dir / "mr-series").glob("*.dcm"))[0]))
    msg = page.locator("#messages .msg.error").first
    msg.wait_for()
    text = msg.inner_text()
    assert "single DICOM slice" in text and "folder" in text
    assert page.locator("#upload-progress").is_hidden()
