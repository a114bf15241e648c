"""The page's illumination panel and light controls against the real server, in headless Chromium."""

from __future__ import annotations

import pytest
from browser_helpers import (ARTIFACTS, ServerProcess, canvas_signature, hash_for, chromium, new_page, open_viewer,
                             signature_difference, wait_for_still)

pytestmark = pytest.mark.browser
DATASET = "neghip.nrrd"
_SCENE_GET_JS = "async () => (await volserve.rpc.call('scene.get', {id: volserve.sceneId})).scene"
_HELLO_JS = "async () => (await volserve.rpc.call('server.hello', {})).capabilities"
_OPTIONS_JS = "(sel) => [...document.querySelectorAll(sel + ' option')].map((o) => o.value)"


@pytest.fixture(scope="module")
def server(tmp_path_factory, datasets_dir):
    srv = ServerProcess.start(tmp_path_factory.mktemp("light-browser-state"), datasets_dir)
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def page():
    with chromium() as browser, new_page(browser, 1400, 1000) as page:
        yield page


def test_illumination_panel_and_light_shadows(server, page):
    open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}}))
    last = wait_for_still(page)
    caps = page.evaluate(_HELLO_JS)
    assert page.evaluate(_OPTIONS_JS, "#illum-model") == caps["illumination_models"]
    assert page.evaluate(_OPTIONS_JS, "#render-output") == caps["outputs"]
    assert page.eval_on_selector_all("#light-add button", "bs => bs.map(b => b.dataset.lightType)") == caps["light_types"]
    phong = canvas_signature(page)

    # The extinction model: the server turns shading on; AO rows appear, shadow-ray rows do not.
    page.locator("#illumination").scroll_into_view_if_needed()
    page.select_option("#illum-model", "extinction")
    last = wait_for_still(page, after_seq=last["seq"])
    render = page.evaluate(_SCENE_GET_JS)["render"]
    assert render["shading"] is True and render["illumination"]["model"] == "extinction"
    uses = caps["illumination"]["extinction"]["uses"]
    assert page.locator("#illum-ao-radius").is_visible() == ("ao" in uses)
    assert not page.locator("#illum-shadow-rays-samples-per-unit").is_visible()
    lit = canvas_signature(page)
    assert signature_difference(phong, lit) > 0.02, "ambient occlusion changed nothing"

    # AO radius by its slider: a partial update that keeps the other AO fields.
    page.fill("#illum-ao-radius", "3")
    page.locator("#illum-ao-radius").dispatch_event("change")
    last = wait_for_still(page, after_seq=last["seq"])
    ao = page.evaluate(_SCENE_GET_JS)["render"]["illumination"]["ao"]
    assert ao["radius"] == 3 and ao["shells"] == caps["defaults"]["render"]["illumination"]["ao"]["shells"]

    # A spot light that casts shadows, with its cone angle.
    page.click("[data-light-type=spot]")
    last = wait_for_still(page, after_seq=last["seq"])
    page.locator("#light-shadows").check()
    last = wait_for_still(page, after_seq=last["seq"])
    page.fill("#light-cone", "6")
    page.locator("#light-cone").dispatch_event("change")
    last = wait_for_still(page, after_seq=last["seq"])
    spot = page.evaluate(_SCENE_GET_JS)["lights"][-1]
    assert spot["type"] == "spot" and spot["shadows"] is True and spot["cone_angle"] == 6
    assert page.locator("#light-spot").is_visible()

    # Alt-drag in the view slides the selected light in the view plane (interactive, then a still).
    box = page.locator("#view").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    camera_before = page.evaluate("volserve.camera.toJSON()")
    page.keyboard.down("Alt")
    page.mouse.move(cx, cy)
    page.mouse.down()
    for i in range(1, 6):
        page.mouse.move(cx + 12 * i, cy)
        page.wait_for_timeout(30)
    page.mouse.up()
    page.keyboard.up("Alt")
    last = wait_for_still(page, after_seq=last["seq"])
    moved = page.evaluate(_SCENE_GET_JS)["lights"][-1]
    assert moved["position"][0] > spot["position"][0] + 1e-3, (spot["position"], moved["position"])
    assert page.evaluate("volserve.camera.toJSON()") == camera_before, "an Alt-drag moves the light, not the camera"

    # Show the shadow factor alone, then the AO factor: frames change and the server holds the output.
    page.select_option("#render-output", "ao")
    last = wait_for_still(page, after_seq=last["seq"])
    assert page.evaluate(_SCENE_GET_JS)["render"]["output"] == "ao"
    ao_only = canvas_signature(page)
    assert signature_difference(lit, ao_only) > 0.02
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "illumination.png"))
    page.select_option("#render-output", "color")
    last = wait_for_still(page, after_seq=last["seq"])

    # An area light and back to phong: the cache rows hide.
    page.click("[data-light-type=area]")
    last = wait_for_still(page, after_seq=last["seq"])
    assert page.locator("#light-area").is_visible()
    area = page.evaluate(_SCENE_GET_JS)["lights"][-1]
    assert area["type"] == "area" and len(area["edge_u"]) == 3
    page.select_option("#illum-model", "phong")
    wait_for_still(page, after_seq=last["seq"])
    assert not page.locator("#illum-ao-radius").is_visible()
    assert page.locator("#messages .msg.error").all_inner_texts() == []
    assert page.console_errors == []
