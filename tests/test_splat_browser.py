"""Headless Chromium: every renderer server.hello lists renders a frame of the same volume (issue 10).

The page reads its renderer list from server.hello only (capabilities.js), so the three
splatters appear by themselves; this drives the selector through every entry, waits for a
full-quality frame of each, and checks it shows the volume the ray caster shows. Artifacts:
test-artifacts/browser/renderer-<name>.png (the 3D view's canvas).

The view is kept small: progressive stills are drawn in bands of rows (render/stills.py) and
a band's time is modelled as proportional to its rows, but a splat pass processes every
splat of its sheet whatever the band, so bands shrink towards one row and a large splatted
still takes minutes on llvmpipe (neghip, splat_axis, 430x658, step 0.5: 24 s whole, 3.5 s
for a 40-row band).
"""

from __future__ import annotations

import base64

import pytest

from browser_helpers import (ARTIFACTS, ServerProcess, canvas_signature, hash_for, chromium, new_page, open_viewer,
                             signature_difference, wait_for_still)

pytestmark = pytest.mark.browser

DATASET = "neghip.nrrd"
_HELLO_JS = "async () => (await volserve.rpc.call('server.hello', {})).capabilities"
_OPTIONS_JS = "(sel) => [...document.querySelectorAll(sel + ' option')].map((o) => o.value)"
_SCENE_GET_JS = "async () => (await volserve.rpc.call('scene.get', {id: volserve.sceneId})).scene"


@pytest.fixture(scope="module")
def server(tmp_path_factory, datasets_dir):
    srv = ServerProcess.start(tmp_path_factory.mktemp("splat-browser-state"), datasets_dir)
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def page(server):
    # A small 3D view: progressive stills band by rows, and a splat pass costs per splat whatever
    # the band, so a still's time grows with its band count (see the module docstring).
    with chromium() as browser, new_page(browser, 820, 520) as page:
        yield page


def test_every_renderer_in_hello_renders_a_frame(server, page):
    # step 1: one sheet per voxel for the sheet splatters (at the default 0.5 they splat every voxel
    # ~9 times, tens of seconds a still on llvmpipe)
    open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}, "render": {"step": 1.0}}))
    last = wait_for_still(page)
    if page.locator("#slices-on").count() and page.locator("#slices-on").is_checked():
        page.locator("#slices-on").uncheck()   # the 3D view alone
        last = wait_for_still(page)
    caps = page.evaluate(_HELLO_JS)
    names = [r["name"] for r in caps["renderers"]]
    assert {"splat_axis", "splat_view", "splat_layered"} <= set(names)
    assert page.evaluate(_OPTIONS_JS, "#renderer") == names
    reference = canvas_signature(page)       # the ray caster, the default renderer
    assert page.evaluate(_SCENE_GET_JS)["render"]["renderer"] == "raycast"
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    for entry in caps["renderers"]:
        name = entry["name"]
        if name != page.evaluate(_SCENE_GET_JS)["render"]["renderer"]:
            page.select_option("#renderer", name)
            last = wait_for_still(page, after_seq=last["seq"], timeout_ms=240_000)
        scene = page.evaluate(_SCENE_GET_JS)
        assert scene["render"]["renderer"] == name and scene["render"]["step"] == 1.0
        assert page.evaluate(_OPTIONS_JS, "#compositing") == entry["compositing"]
        assert page.locator("#renderer-about").inner_text() == entry["description"]
        sig = canvas_signature(page)
        png = page.evaluate("() => document.getElementById('view').toDataURL('image/png')")
        (ARTIFACTS / f"renderer-{name}.png").write_bytes(base64.b64decode(png.split(",", 1)[1]))
        assert sig["std"] > 5.0 and sig["distinct"] >= 8, f"{name} shows nothing"
        if name.startswith("splat") or name == "slicing":
            # the same TF and compositing through another volume renderer: the same picture, near enough
            assert signature_difference(reference, sig) < 0.2, f"{name} shows another picture than ray casting"
    shown = page.locator("#messages .msg.error").all_inner_texts()
    assert shown == [] and page.console_errors == [], (shown, page.console_errors)
