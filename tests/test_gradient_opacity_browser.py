"""The gradient-opacity editor on the page (gradientopacity.js, under the TF editor) in headless Chromium.

Ticking it starts a curve from the volume's own gradients (tf.sample: volume.info gradient p90); dragging
a point changes the TF the scene holds and the frame; a renderer that cannot apply it is refused with the
server's message and the editor shows the scene's TF again.
"""

from __future__ import annotations

import pytest

from browser_helpers import (ARTIFACTS, ServerProcess, canvas_signature, hash_for, launch_chromium, open_viewer,
                             signature_difference, wait_for_still)

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def server(tmp_path_factory, datasets_dir):
    srv = ServerProcess.start(tmp_path_factory.mktemp("gradient-opacity-browser"), datasets_dir)
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def browser():
    pw, browser = launch_chromium()
    yield browser
    browser.close()
    pw.stop()


@pytest.fixture()
def page(browser):
    context = browser.new_context(viewport={"width": 1400, "height": 900})
    page = context.new_page()
    page.console_errors = []  # type: ignore[attr-defined]
    page.on("console", lambda m: m.type == "error" and page.console_errors.append(m.text))
    page.on("pageerror", lambda e: page.console_errors.append(f"pageerror: {e}"))
    yield page
    context.close()


def _point_on_screen(page, i: int) -> tuple[float, float]:
    """Page coordinates of gradient-opacity point i (the editor's own mapping)."""
    x, y = page.evaluate(f"""() => {{
        const g = volserve.tfEditor.gradient;
        const [gm, f] = g.points[{i}];
        return g.toScreen(gm, f);
    }}""")
    box = page.locator("#go-canvas").bounding_box()
    border = page.evaluate("document.getElementById('go-canvas').clientLeft")
    return box["x"] + border + x, box["y"] + border + y


def test_editing_a_gradient_opacity_point_changes_the_frame(server, page):
    open_viewer(page, server.url + hash_for({"dataset": {"path": "neghip.nrrd"}}))
    first = wait_for_still(page)
    plain = canvas_signature(page)
    curve = page.evaluate("volserve.tfEditor.gradient.curve")
    info = page.evaluate("volserve.session.info.gradient")
    # The x range is the server's: 1.25 x the volume's 99th percentile of |grad v|.
    assert curve["volume"] == info and curve["domain"][1] == pytest.approx(1.25 * info["p99"])
    assert not curve["enabled"] and set(curve["factor"]) == {1.0}
    assert "gradient_opacity" not in page.evaluate("volserve.tf")

    page.check("#go-enabled")
    on = wait_for_still(page, after_seq=first["seq"])
    go = page.evaluate("volserve.tf.gradient_opacity")
    assert go["enabled"] and go["points"][0] == [0, 0] and go["points"][1][0] == pytest.approx(info["p90"], rel=1e-5)
    assert page.evaluate("volserve.session.scene.tf.gradient_opacity") == go
    started = canvas_signature(page)
    assert signature_difference(plain, started) > 0.02

    # Drag the second point (factor 1 at the 90th percentile) right and down: less of the volume stays opaque.
    x, y = _point_on_screen(page, 1)
    page.mouse.move(x, y)
    page.mouse.down()
    box = page.locator("#go-canvas").bounding_box()
    page.mouse.move(x + 0.3 * box["width"], y + 0.5 * box["height"], steps=6)
    page.mouse.up()
    dragged = wait_for_still(page, after_seq=on["seq"])
    go2 = page.evaluate("volserve.session.scene.tf.gradient_opacity")
    assert go2["points"][1][0] > go["points"][1][0] and go2["points"][1][1] < 0.8
    edited = canvas_signature(page)
    assert signature_difference(started, edited) > 0.02
    assert edited["mean"] < started["mean"]
    page.locator("#go-canvas").scroll_into_view_if_needed()
    page.screenshot(path=str(ARTIFACTS / "gradient-opacity.png"))

    # Double-click adds a point; the curve the page draws is the server's sample of the new TF.
    bx, by = box["x"] + 0.85 * box["width"], box["y"] + 0.3 * box["height"]
    page.mouse.dblclick(bx, by)
    added = wait_for_still(page, after_seq=dragged["seq"])
    assert len(page.evaluate("volserve.session.scene.tf.gradient_opacity.points")) == 3
    page.wait_for_function("volserve.tfEditor.gradient.curve.enabled === true")

    # Off: the frame without it comes back (same program variant as before, cached).
    page.uncheck("#go-enabled")
    wait_for_still(page, after_seq=added["seq"])
    assert page.evaluate("volserve.session.scene.tf.gradient_opacity.enabled") is False
    assert signature_difference(plain, canvas_signature(page)) < 0.01
    assert page.locator("#messages .msg.error").all_inner_texts() == [] and page.console_errors == []


def test_a_renderer_without_it_offers_no_curve_and_refuses_one(server, page):
    """server.hello lists which renderers implement gradient opacity: with another one the box is off
    and says why; switching to one while a curve is on is refused by the server, and the page keeps
    the scene the server holds."""
    open_viewer(page, server.url + hash_for({"dataset": {"path": "neghip.nrrd"}}))
    first = wait_for_still(page)
    page.select_option("#renderer", "splat_axis")
    splat = wait_for_still(page, after_seq=first["seq"])
    assert page.locator("#go-enabled").is_disabled()
    note = page.locator("#go-readout").inner_text()
    assert "splat_axis" in note and "raycast" in note, note
    # Back on the ray caster the curve can be turned on; asking splat_axis for it then is refused.
    page.select_option("#renderer", "raycast")
    back = wait_for_still(page, after_seq=splat["seq"])
    assert page.locator("#go-enabled").is_enabled()
    page.click("#go-enabled")
    on = wait_for_still(page, after_seq=back["seq"])
    assert page.evaluate("volserve.session.scene.tf.gradient_opacity.enabled") is True
    page.select_option("#renderer", "splat_axis")
    page.wait_for_function("document.querySelectorAll('#messages .msg.error').length > 0", timeout=30_000)
    shown = " ".join(page.locator("#messages .msg.error").all_inner_texts())
    assert "gradient opacity" in shown and "splat_axis" in shown, shown
    page.wait_for_function("volserve.inSync")
    assert page.evaluate("volserve.session.scene.render.renderer") == "raycast"
    assert page.evaluate("volserve.session.scene.tf.gradient_opacity.enabled") is True
    assert page.evaluate("volserve.stats.last.seq") >= on["seq"]
