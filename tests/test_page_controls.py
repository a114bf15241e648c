"""The page's smaller controls (issue 11 item 6) in headless Chromium against the real server:
material sliders, the stats overlay toggle, keyboard shortcuts and their help, the screenshot
background, crop-box handles in the view, and errors in words with the code in a details line."""

from __future__ import annotations

import numpy as np
import pytest

from browser_helpers import (ARTIFACTS, ServerProcess, canvas_signature, hash_for, chromium, new_page, open_viewer,
                             signature_difference, wait_for_still)

pytestmark = pytest.mark.browser
DATASET = "neghip.nrrd"


@pytest.fixture(scope="module")
def server(tmp_path_factory, datasets_dir):
    srv = ServerProcess.start(tmp_path_factory.mktemp("page-controls"), datasets_dir)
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


def _open(page, server, **state):
    open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}, **state}))
    return wait_for_still(page)


def _slide(page, selector, value):
    page.eval_on_selector(selector, """(el, v) => { el.value = String(v);
        el.dispatchEvent(new Event('input', {bubbles: true})); el.dispatchEvent(new Event('change', {bubbles: true})); }""",
                          value)


def _clean(page):
    assert page.locator("#messages .msg.error").all_inner_texts() == [] and page.console_errors == []


def test_material_sliders_edit_the_shaded_scene(server, page):
    first = _open(page, server, preset="gaussian-viridis")     # a shaded preset
    assert page.locator("#material-diffuse").is_enabled()
    assert page.locator("#material-diffuse").input_value() == "0.7"        # the server's default
    sig0 = canvas_signature(page)
    _slide(page, "#material-specular", 1.0)
    _slide(page, "#material-shininess", 4)
    _slide(page, "#material-ambient", 0.8)
    wait_for_still(page, after_seq=first["seq"])
    m = page.evaluate("volserve.session.scene.render.material")
    assert (m["specular"], m["shininess"], m["ambient"]) == (1.0, 4.0, 0.8) and m["diffuse"] == 0.7
    assert signature_difference(sig0, canvas_signature(page)) > 0.05
    page.uncheck("#shading")
    page.wait_for_function("document.getElementById('material-diffuse').disabled")
    assert "shading on" in page.locator("#material-hint").inner_text()
    _clean(page)


def test_stats_overlay_and_shortcuts(server, page):
    _open(page, server)
    assert page.locator("#stats").is_visible()
    page.click("#stats-toggle")
    assert page.locator("#stats").is_hidden()
    page.reload()
    page.wait_for_function("window.volserve !== undefined")
    wait_for_still(page)
    assert page.locator("#stats").is_hidden()                     # remembered in this browser
    page.locator("body").press("i")
    assert page.locator("#stats").is_visible()
    page.locator("body").press("?")
    dialog = page.locator("#shortcuts")
    assert dialog.is_visible() and "reset the view" in dialog.inner_text()
    page.screenshot(path=str(ARTIFACTS / "shortcuts.png"))
    page.keyboard.press("Escape")
    assert dialog.is_hidden()
    # r resets the view after an orbit; o switches the projection; typing in a field is not a shortcut.
    home = page.evaluate("volserve.home.toJSON()")
    box = page.locator("#view").bounding_box()
    page.mouse.move(box["x"] + 200, box["y"] + 200)
    page.mouse.down()
    page.mouse.move(box["x"] + 330, box["y"] + 160, steps=6)
    page.mouse.up()
    assert page.evaluate("volserve.camera.toJSON()")["position"] != pytest.approx(home["position"], abs=1e-3)
    page.locator("body").press("r")
    assert page.evaluate("volserve.camera.toJSON()")["position"] == pytest.approx(home["position"], abs=1e-6)
    page.locator("body").press("o")
    assert page.evaluate("volserve.camera.projection") == "orthographic"
    page.fill("#shot-width", "")
    page.locator("#shot-width").press("o")
    assert page.evaluate("volserve.camera.projection") == "orthographic"
    wait_for_still(page)
    _clean(page)


def _png(download) -> np.ndarray:
    from volserve.render.encode import decode_image
    return decode_image(open(download.path(), "rb").read())


def test_screenshot_background_matches_the_choice(server, page):
    _open(page, server, preset="gaussian-viridis")
    page.fill("#shot-width", "96")
    page.fill("#shot-height", "80")
    shots = {}
    for choice in ("transparent", "white", "screen"):
        page.select_option("#shot-background", choice)
        with page.expect_download() as dl:
            page.click("#screenshot")
        shots[choice] = _png(dl.value)
    page.select_option("#shot-background", "custom")
    assert page.locator("#shot-colour").is_visible()
    t, w, s = shots["transparent"], shots["white"], shots["screen"]
    assert t.shape[:2] == (80, 96) and t.shape[2] == 4
    corner = (0, 0)
    assert t[corner][3] < 0.01                                   # nothing there: transparent
    assert np.allclose(w[corner][:3], 1.0, atol=1 / 255) and w[corner][3] > 0.99
    assert np.allclose(s[corner][:3], 0.0, atol=1 / 255) and s[corner][3] > 0.99   # black, as the view shows it
    # Where the volume is, the choices agree with compositing over that colour (8-bit rounding apart).
    a = t[..., 3:4]
    np.testing.assert_allclose(w[..., :3], t[..., :3] * a + (1 - a), atol=3 / 255)
    np.testing.assert_allclose(s[..., :3], t[..., :3] * a, atol=3 / 255)
    assert a.max() > 0.3
    _clean(page)


def test_crop_handles_in_the_view(server, page):
    first = _open(page, server)
    page.click("#crop-handles")
    page.wait_for_function("document.getElementById('crop-overlay').dataset.handles")
    handles = dict(page.evaluate("JSON.parse(document.getElementById('crop-overlay').dataset.handles)"))
    assert set(handles) == {f"{a}-{e}" for a in "xyz" for e in ("min", "max")}
    box = page.locator("#view").bounding_box()
    (hx, hy), (ox, oy) = handles["x-max"], handles["x-min"]
    camera0 = page.evaluate("volserve.camera.toJSON()")
    # Drag the x-max face 40 % of the way towards the x-min face.
    page.mouse.move(box["x"] + hx, box["y"] + hy)
    page.mouse.down()
    for f in np.linspace(0.05, 0.4, 8):
        page.mouse.move(box["x"] + hx + f * (ox - hx), box["y"] + hy + f * (oy - hy))
        page.wait_for_timeout(30)
    page.mouse.up()
    wait_for_still(page, after_seq=first["seq"])
    crop = page.evaluate("volserve.session.scene.render.crop")
    assert crop["min"] == [0, 0, 0] and crop["max"][1:] == [1, 1]
    assert 0.5 < crop["max"][0] < 0.7                             # the face moved with the pointer
    assert float(page.locator("#crop-x-max").input_value()) == pytest.approx(crop["max"][0], abs=0.005)  # step 0.01
    assert page.evaluate("volserve.camera.toJSON()") == camera0      # the drag did not orbit
    page.screenshot(path=str(ARTIFACTS / "crop-handles.png"))
    _clean(page)


def test_errors_in_words_with_the_code_in_details(server, page):
    open_viewer(page, server.url + hash_for({"dataset": {"path": "no-such-volume.nrrd"}}))
    msg = page.locator("#messages .msg.error").first
    msg.wait_for()
    text = msg.locator(".text").inner_text()
    assert "no-such-volume.nrrd" in text and "/params/" not in text and "volume.open:" not in text
    summary = msg.locator("details summary").inner_text()
    assert summary.startswith("code -32004") and "no such file" in summary
    msg.locator("details summary").click()
    body = msg.locator("details pre").inner_text()
    assert "request: volume.open" in body and "field: /params/path" in body
