"""The preset library on the page (presets.js) in headless Chromium against the real server.

cthead (not Hounsfield units) is offered no CT preset and starts from the histogram TF; an HU
CT volume starts from a CT preset; the thumbnail gallery shows the server's renders of each
fitting preset and applies one on click; a Slicer .vp file loads into the scene and the TF
saves as a ParaView file that reads back the same.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from browser_helpers import ARTIFACTS, ServerProcess, hash_for, chromium, new_page, open_viewer, wait_for_still
from hu_phantom import hu_head

pytestmark = pytest.mark.browser

VP = """1
1
0.8
0.2
0.3
12
8 0 0 80 0 120 0.4 255 0.6
8 0 1 50 1 100 1 255 1
16 0 0 0 0 80 1 0.5 0.2 120 1 0.9 0.6 255 1 1 1
"""


@pytest.fixture(scope="module")
def server(tmp_path_factory, datasets_dir):
    srv = ServerProcess.start(tmp_path_factory.mktemp("presets-browser"), datasets_dir)
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def browser():
    with chromium() as browser:
        yield browser


@pytest.fixture()
def page(browser):
    with new_page(browser, 1400, 900, downloads=True) as page:
        yield page


def _offered(page) -> list[str]:
    return page.eval_on_selector_all("#preset option", "os => os.map(o => o.value).filter(Boolean)")


def _clean(page):
    assert page.locator("#messages .msg.error").all_inner_texts() == [] and page.console_errors == []


def test_cthead_gets_no_hu_preset_and_the_histogram_tf(server, page):
    open_viewer(page, server.url + hash_for({"dataset": {"path": "cthead.nrrd"}}))
    wait_for_still(page)
    offered = _offered(page)
    ct = page.evaluate("volserve.presets.filter(p => p.group === 'CT').map(p => p.name)")
    assert len(ct) >= 12 and not set(ct) & set(offered)
    assert "mr-default" in offered and "ramp-grayscale" in offered
    assert page.evaluate("volserve.presetName") == ""
    assert "hidden" in page.locator("#preset-note").inner_text()
    assert page.evaluate("volserve.session.info.modality.hounsfield") is False
    tf = page.evaluate("volserve.tf")
    assert tf["basis"]["kind"] == "ramp" and tf["domain"] == [0, 3272]   # tf/auto.py's first TF
    page.screenshot(path=str(ARTIFACTS / "presets-cthead.png"))
    _clean(page)


def test_an_hu_ct_volume_starts_from_a_ct_preset(server, page, tmp_path):
    path = tmp_path / "ct-head.npy"
    np.save(path, hu_head(96))
    open_viewer(page, server.url + hash_for({"dataset": {"path": "neghip.nrrd"}}))
    wait_for_still(page)
    page.set_input_files("#upload-files", str(path))
    page.wait_for_function("volserve.dataset && volserve.dataset.upload", timeout=60_000)
    wait_for_still(page)
    assert page.evaluate("volserve.session.info.modality.kind") == "ct_hu"
    assert page.evaluate("volserve.presetName") == "ct-bone"
    offered = _offered(page)
    assert "ct-lung" in offered and "mr-default" not in offered
    assert page.evaluate("volserve.tf.domain") == [-1024, 3071]
    _clean(page)


def test_the_thumbnail_gallery(server, page):
    open_viewer(page, server.url + hash_for({"dataset": {"path": "neghip.nrrd"}}))
    first = wait_for_still(page)
    page.click("#preset-gallery-toggle")
    n = len(_offered(page))
    page.wait_for_function(f"document.getElementById('preset-gallery').dataset.loaded === '{n}'", timeout=240_000)
    srcs = page.eval_on_selector_all("#preset-gallery img", "is => is.map(i => i.src)")
    assert len(srcs) == n and all(s.startswith("blob:") for s in srcs)
    # The renders differ from preset to preset (they are the presets on this volume, not icons).
    sizes = page.evaluate("""async () => Promise.all([...document.querySelectorAll('#preset-gallery img')]
        .map(async (i) => (await (await fetch(i.src)).blob()).size))""")
    assert len(set(sizes)) > n // 2
    page.locator("#preset-gallery").scroll_into_view_if_needed()
    page.screenshot(path=str(ARTIFACTS / "presets-gallery.png"))
    page.click("#preset-gallery button[data-preset='iso-surface']")
    wait_for_still(page, after_seq=first["seq"])
    assert page.evaluate("volserve.presetName") == "iso-surface"
    assert page.locator("#preset").input_value() == "iso-surface"
    assert page.evaluate("volserve.tf.basis.sigma") == pytest.approx(0.02)
    _clean(page)


def test_load_a_slicer_file_and_save_as_paraview(server, page, tmp_path):
    vp = tmp_path / "warm.vp"
    vp.write_text(VP)
    open_viewer(page, server.url + hash_for({"dataset": {"path": "neghip.nrrd"}}))
    first = wait_for_still(page)
    page.set_input_files("#tf-file", str(vp))
    page.wait_for_selector("#messages .msg:has-text('from a slicer file')")
    wait_for_still(page, after_seq=first["seq"])
    tf = page.evaluate("volserve.tf")
    assert [p["x"] for p in tf["points"]] == [0, 80, 120, 255]
    assert [p["rgba"][3] for p in tf["points"]] == [0, 0, 0.4, 0.6]
    render = page.evaluate("volserve.session.scene.render")
    assert render["shading"] is True and render["material"] == {"ambient": 0.2, "diffuse": 0.8, "specular": 0.3,
                                                                "shininess": 12}
    page.select_option("#tf-save-format", "paraview")
    with page.expect_download() as dl:
        page.click("#tf-save")
    saved = json.loads(open(dl.value.path()).read())
    assert dl.value.suggested_filename.endswith(".json")
    rgb = saved[0]["RGBPoints"]
    assert rgb[0::4] == [0, 80, 120, 255] and saved[0]["Points"][1::4] == [0, 0, 0.4, 0.6]
    _clean(page)
