"""Browser tests of the web viewer (client/web) against the real server, in headless Chromium.

The server runs as a subprocess (``python -m volserve serve``) on the shared datasets;
set VOLSERVE_TEST_SERVER_URL=http://host:port/ to drive one that is already running
instead (the reconnect test is skipped then, because it restarts the server).
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import pytest

from browser_helpers import (
    ARTIFACTS,
    ServerProcess,
    binary_cases,
    canvas_signature,
    hash_for,
    launch_chromium,
    load_vectors,
    open_viewer,
    signature_difference,
    wait_for_still,
)

pytestmark = pytest.mark.browser

DATASET = "neghip.nrrd"  # 64³ u8: quick to render on llvmpipe, and it has structure to see


@pytest.fixture(scope="module")
def server(tmp_path_factory, datasets_dir):
    srv = ServerProcess.start(tmp_path_factory.mktemp("browser-state"), datasets_dir)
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
    context = browser.new_context(viewport={"width": 1200, "height": 760}, accept_downloads=True)
    page = context.new_page()
    page.console_errors = []  # type: ignore[attr-defined]
    page.on("console", lambda m: m.type == "error" and page.console_errors.append(m.text))
    page.on("pageerror", lambda e: page.console_errors.append(f"pageerror: {e}"))
    yield page
    context.close()


def _no_errors(page) -> None:
    shown = page.locator("#messages .msg.error").all_inner_texts()
    assert shown == [], f"errors shown to the person: {shown}"
    assert page.console_errors == [], page.console_errors


def test_viewer_shows_orbits_and_edits(server, page):
    """Load, draw a non-blank frame, orbit with the mouse, edit the TF, take a screenshot."""
    open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}}))
    first = wait_for_still(page)
    assert first["format"] == "jpeg" and first["quality"] == "still"

    # What the person sees: the GL renderer string, the volume's info, a non-blank frame.
    assert page.locator("#stat-gl").inner_text() not in ("", "–", "unknown")
    assert "64×64×64" in page.locator("#volume-info").inner_text()
    sig0 = canvas_signature(page)
    assert sig0["distinct"] > 16, f"frame looks blank: {sig0['distinct']} distinct colours"
    assert sig0["std"] > 5.0, f"frame looks flat: std {sig0['std']:.2f}"
    assert page.evaluate("volserve.stats.framesDrawn") >= 1

    # Orbit: drag across the canvas; frames arrive while dragging and a still follows on release.
    box = page.locator("#view").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    seq = first["seq"]
    camera0 = page.evaluate("volserve.camera.toJSON()")
    page.mouse.move(cx, cy)
    page.mouse.down()
    for i in range(1, 16):
        page.mouse.move(cx + 12 * i, cy + 3 * i)
        page.wait_for_timeout(30)
    page.mouse.up()
    orbited = wait_for_still(page, after_seq=seq)
    sig1 = canvas_signature(page)
    assert signature_difference(sig0, sig1) > 0.1, "dragging did not change the frame"
    assert page.evaluate("volserve.camera.toJSON()")["position"] != pytest.approx(camera0["position"], abs=1e-3)
    assert page.evaluate("volserve.stats.latencyMs") is not None  # round trip measured
    assert page.locator("#stat-latency").inner_text().endswith("ms")

    # TF: apply a different preset (its render options come along), then drag a control point.
    presets = page.evaluate("volserve.presets.map(p => p.name)")
    current = page.evaluate("volserve.presetName")
    other = next(n for n in ("shells-rainbow", "gaussian-viridis", *presets) if n in presets and n != current)
    page.select_option("#preset", other)
    preset_frame = wait_for_still(page, after_seq=orbited["seq"])
    sig2 = canvas_signature(page)
    assert signature_difference(sig1, sig2) > 0.1, f"applying preset {other} did not change the frame"
    scene_tf = page.evaluate("volserve.tf")
    assert "basis" in scene_tf or "points" in scene_tf

    page.select_option("#tf-mode", "points")  # the basis curve becomes editable points
    converted = wait_for_still(page, after_seq=preset_frame["seq"])
    sig3 = canvas_signature(page)
    n_points = page.evaluate("volserve.tfEditor.points.length")
    assert n_points >= 2
    # Double-click adds a point; dragging it up adds that material; right-click removes it.
    tfbox = page.locator("#tf-canvas").bounding_box()
    x0, y0 = tfbox["x"] + 0.45 * tfbox["width"], tfbox["y"] + 0.55 * tfbox["height"]
    page.mouse.dblclick(x0, y0)
    assert page.evaluate("volserve.tfEditor.points.length") == n_points + 1
    added = page.evaluate("volserve.tfEditor.selected")
    page.mouse.move(x0, y0)
    page.mouse.down()
    page.mouse.move(x0, tfbox["y"] + 10, steps=6)
    page.mouse.up()
    assert page.evaluate(f"volserve.tfEditor.points[{added}].rgba[3]") > 0.85
    edited = wait_for_still(page, after_seq=converted["seq"])
    sig4 = canvas_signature(page)
    assert signature_difference(sig3, sig4) > 0.1, "dragging a TF control point did not change the frame"
    assert page.evaluate("volserve.presetName") == "" and page.locator("#preset").input_value() == ""
    page.mouse.click(x0, tfbox["y"] + 10, button="right")
    assert page.evaluate("volserve.tfEditor.points.length") == n_points
    wait_for_still(page, after_seq=edited["seq"])
    sig4 = canvas_signature(page)
    assert signature_difference(sig3, sig4) < 0.05, "removing the added point did not restore the frame"

    # Render controls reach the server: MIP looks different again.
    last = page.evaluate("volserve.stats.last.seq")
    page.select_option("#compositing", "mip")
    wait_for_still(page, after_seq=last)
    assert page.evaluate("volserve.render.compositing") == "mip"
    sig5 = canvas_signature(page)
    assert signature_difference(sig4, sig5) > 0.1, "switching to MIP did not change the frame"
    page.select_option("#compositing", "extinction")
    wait_for_still(page, after_seq=page.evaluate("volserve.stats.last.seq"))

    # Screenshot: a PNG at the size asked for, through the render method.
    page.fill("#shot-width", "320")
    page.fill("#shot-height", "200")
    with page.expect_download(timeout=120_000) as dl:
        page.click("#screenshot")
    png = Path(dl.value.path()).read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert struct.unpack(">II", png[16:24]) == (320, 200)
    assert dl.value.suggested_filename.endswith("320x200.png")

    # Flow control: the stream kept going, so every frame was acknowledged.
    assert page.evaluate("volserve.stats.framesDrawn") >= 5
    _no_errors(page)

    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.evaluate("document.querySelector('.panel').scrollTop = 0")
    page.wait_for_timeout(300)
    page.screenshot(path=str(ARTIFACTS / "viewer.png"))


def test_hash_restores_the_view(server, page, browser):
    """The URL hash carries dataset, camera, TF and render options; opening it shows the same view."""
    open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}}))
    first = wait_for_still(page)
    box = page.locator("#view").bounding_box()
    page.mouse.move(box["x"] + 200, box["y"] + 200)
    page.mouse.down()
    page.mouse.move(box["x"] + 320, box["y"] + 150, steps=8)
    page.mouse.up()
    page.select_option("#compositing", "alpha")
    wait_for_still(page, after_seq=first["seq"])
    page.wait_for_function("location.hash.length > 10 && volserve.scheduler.idle")
    page.wait_for_timeout(500)  # the hash is written 300 ms after the last edit
    url = page.url
    camera = page.evaluate("volserve.camera.toJSON()")
    tf = page.evaluate("volserve.tf")

    other = browser.new_context(viewport={"width": 1200, "height": 760}).new_page()
    try:
        open_viewer(other, url)
        wait_for_still(other)
        assert other.evaluate("volserve.dataset") == {"path": DATASET}
        restored = other.evaluate("volserve.camera.toJSON()")
        for key in ("position", "target", "up"):
            assert restored[key] == pytest.approx(camera[key], abs=1e-4)
        assert other.evaluate("volserve.render.compositing") == "alpha"
        assert other.locator("#compositing").input_value() == "alpha"
        assert other.evaluate("volserve.tf") == tf or other.evaluate("volserve.presetName") == page.evaluate("volserve.presetName")
        assert other.locator("#messages .msg.error").count() == 0
    finally:
        other.context.close()


def test_server_errors_are_shown(server, page):
    """A refused scene.update shows the server's message and JSON path; the viewer keeps working."""
    open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}}))
    first = wait_for_still(page)
    page.evaluate("volserve.scheduler.push({render: {...volserve.render, step: -1}})")
    msg = page.locator("#messages .msg.error").first
    msg.wait_for(timeout=20_000)
    text = msg.inner_text()
    assert "-32602" in text and "step" in text, text
    # Still usable: dismiss, edit, get a frame.
    msg.locator("button").click()
    page.select_option("#compositing", "mip")
    wait_for_still(page, after_seq=first["seq"])
    assert page.locator("#messages .msg.error").count() == 0


def test_reconnects_after_server_restart(server, page):
    """Connection loss is shown; the page reconnects and re-creates its scene with the same view."""
    if server.external:
        pytest.skip("VOLSERVE_TEST_SERVER_URL given: cannot restart someone else's server")
    open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}}))
    wait_for_still(page)
    page.select_option("#compositing", "mip")
    page.locator("#clipping").scroll_into_view_if_needed()
    page.focus("#crop-z-min")
    page.keyboard.press("PageUp")  # crop z to [0.1, 1]
    page.locator("#clip-enabled").check()
    page.click("[data-clip-axis=y]")
    wait_for_still(page, after_seq=page.evaluate("volserve.stats.last.seq"))
    camera = page.evaluate("volserve.camera.toJSON()")
    crop = page.evaluate("volserve.render.crop")
    assert crop["min"][2] == pytest.approx(0.1)
    drawn = page.evaluate("volserve.stats.framesDrawn")

    server.restart()
    page.wait_for_function("document.getElementById('connection').dataset.state === 'open' && volserve.sceneId !== null"
                           f" && volserve.stats.framesDrawn > {drawn}", timeout=90_000)
    assert page.evaluate("volserve.render.compositing") == "mip"
    # Crop and clip plane come back on the new scene.
    scene = page.evaluate("async () => (await volserve.rpc.call('scene.get', {id: volserve.sceneId})).scene")
    assert scene["render"]["crop"] == crop and scene["render"]["clip_planes"] == [[0, 1, 0, 0]]
    assert page.locator("#clip-enabled").is_checked()
    assert float(page.locator("#crop-z-min").input_value()) == pytest.approx(0.1)
    restored = page.evaluate("volserve.camera.toJSON()")
    assert restored["position"] == pytest.approx(camera["position"], abs=1e-4)
    # The loss was shown while it lasted and cleared once the scene was back.
    assert page.evaluate("volserve.messages.items.has('connection')") is False
    assert page.evaluate("volserve.reconnects") >= 1


_CODEC_JS = """async (cases) => {
    const rpc = await import('./js/rpc.js');
    const bytes = (s) => Uint8Array.from(atob(s), (c) => c.charCodeAt(0));
    return cases.map((c) => {
        try {
            const got = c.kind === 'binary' ? rpc.parseBinaryFrame(bytes(c.data).buffer) : rpc.parseTextMessage(c.data);
            return { name: c.name, ok: true, kind: got.kind || got.header.type };
        } catch (e) {
            return { name: c.name, ok: false, code: e.code ?? null, path: e.path ?? null, error: String(e.message || e),
                     protocol: e instanceof rpc.ProtocolError };
        }
    });
}"""


def _judge(page, cases) -> list[str]:
    """Run the page's codec over the cases; the disagreements, one line each."""
    results = page.evaluate(_CODEC_JS, [c.for_page() for c in cases])
    wrong = []
    for case, r in zip(cases, results):
        if r["ok"] != case.accept:
            wrong.append(f"{case.name} ({case.description}): page {'accepted' if r['ok'] else 'refused: ' + r['error']}")
        elif not r["ok"] and not r["protocol"]:
            wrong.append(f"{case.name}: refused with a {r['error']!r} instead of a ProtocolError")
        elif not r["ok"] and case.code is not None and (r["code"], r["path"]) != (case.code, case.path):
            wrong.append(f"{case.name}: refused as ({r['code']}, {r['path']!r}), vector says ({case.code}, {case.path!r})")
    return wrong


def test_rpc_codec_against_protocol_vectors(server, page):
    """js/rpc.js judges messages as the protocol does: the shared vectors and binary framing cases."""
    open_viewer(page, server.url)
    cases = load_vectors()
    if not cases:
        pytest.skip("proto/vectors/{valid,invalid}/*.json not written yet")
    wrong = _judge(page, cases)
    assert not wrong, "js/rpc.js disagrees with proto/vectors:\n" + "\n".join(wrong)
    assert sum(not c.accept for c in cases) >= 10  # the envelope errors are really exercised

    binary = binary_cases()
    wrong = _judge(page, binary)
    assert not wrong, "js/rpc.js disagrees with the server's framing and binary.json:\n" + "\n".join(wrong)
    assert sum(c.accept for c in binary) >= 5 and sum(not c.accept for c in binary) >= 20

    # The encoder: what encodeBinaryFrame builds, the server's unpack_binary reads back.
    from volserve.net.framing import unpack_binary
    header = {"type": "upload", "upload": "u7", "offset": 65536}
    built = page.evaluate("""async (h) => {
        const rpc = await import('./js/rpc.js');
        return btoa(String.fromCharCode(...rpc.encodeBinaryFrame(h, new Uint8Array([1, 2, 3, 250]))));
    }""", header)
    assert unpack_binary(base64.b64decode(built)) == (header, bytes([1, 2, 3, 250]))
    request = page.evaluate("""async () => (await import('./js/rpc.js')).encodeRequest(9, 'scene.get', {id: 's1'})""")
    assert json.loads(request) == {"jsonrpc": "2.0", "id": 9, "method": "scene.get", "params": {"id": "s1"}}


def test_client_modules(server, page):
    """Camera math, URL-state codec, update coalescing and touch gestures, inside the page."""
    open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}}))
    wait_for_still(page)
    out = page.evaluate(
        """async () => {
            const cam = await import('./js/camera.js');
            const st = {...(await import('./js/updates.js')), ...(await import('./js/urlstate.js'))};
            const r = {};
            // Orbit keeps the distance to the target; fromJSON(toJSON) is the identity.
            const c = new cam.OrbitCamera().frame([63, 63, 63]);
            const d0 = cam.norm(cam.sub(c.position, c.target));
            c.orbit(120, -45);
            r.orbitDistance = [d0, cam.norm(cam.sub(c.position, c.target))];
            const back = cam.OrbitCamera.fromJSON(c.toJSON()).toJSON();
            r.roundTrip = [c.toJSON(), back];
            // Pan moves the target across the view, not along it.
            const before = [...c.target];
            const fwd = c.basis().forward;
            c.pan(50, -20, 600);
            const moved = cam.sub(c.target, before);
            r.panAlongView = cam.dot(moved, fwd);
            r.panLength = cam.norm(moved);
            // Projection switch keeps the visible height at the target.
            const h0 = c.worldPerPixel(600);
            c.setProjection('orthographic');
            r.orthoScale = [h0, c.worldPerPixel(600)];
            // base64url state, with non-ASCII text.
            const state = {dataset: {path: 'dir/ü 1.nrrd'}, camera: c.toJSON(), n: [1.5, -2]};
            const enc = st.encodeHashState(state);
            r.hashSafe = /^[A-Za-z0-9_-]+$/.test(enc);
            r.hashBack = st.decodeHashState('#' + enc);
            r.state = state;
            try { st.decodeHashState('#not-json!'); r.badHash = 'accepted'; } catch (e) { r.badHash = 'refused'; }
            // Scheduler: many pushes between frames coalesce; never two sends in flight.
            const frames = [];
            let inFlight = 0, maxInFlight = 0;
            const sent = [];
            const resolvers = [];
            const s = new st.UpdateScheduler((p) => {
                inFlight++; maxInFlight = Math.max(maxInFlight, inFlight); sent.push(p);
                return new Promise((res) => resolvers.push(() => { inFlight--; res(); }));
            }, {raf: (f) => frames.push(f)});
            for (let i = 0; i < 10; i++) s.push({camera: {i}, interacting: true});
            s.push({tf: {x: 1}});
            frames.shift()();
            for (let i = 10; i < 20; i++) s.push({camera: {i}, interacting: i < 19});
            while (frames.length) frames.shift()();  // nothing goes out while one is in flight
            r.sentWhileBusy = sent.length;
            resolvers.shift()();
            await new Promise((res) => setTimeout(res, 0));
            while (frames.length) frames.shift()();
            resolvers.shift()();
            await new Promise((res) => setTimeout(res, 0));
            r.sent = sent;
            r.maxInFlight = maxInFlight;
            r.idle = s.idle;
            // Partial render patches merge per field (as scene.update does) instead of replacing each other.
            const merged = [], rafs = [];
            const s2 = new st.UpdateScheduler((p) => { merged.push(p); return new Promise(() => {}); }, {raf: (f) => rafs.push(f)});
            s2.push({render: {step: 1, interactive: {scale: 0.3}}});
            s2.push({render: {crop: null, interactive: {step: 3}}, interacting: true});
            rafs.shift()();
            r.merged = merged;
            // Clip plane model: plane -> controls -> plane is the identity; axis planes keep axis and flip.
            const clip = await import('./js/clipping.js');
            const planes = [[0, -1, 0, -5], [1, 0, 0, 12.5], [0.6, 0, -0.8, 3], [0, 0, -2, 4]];
            r.clipBack = planes.map((p) => clip.clipPlanes(clip.clipFromPlanes([p], null)));
            r.clipY = clip.clipFromPlanes([[0, -1, 0, -5]], null);
            r.clipOff = clip.clipPlanes({...r.clipY, enabled: false});
            r.crops = [clip.normalizeCrop({min: [0, 0, 0], max: [1, 1, 1]}), clip.normalizeCrop({min: [0.5, 0, 0], max: [0.5, 1, 1]}),
                       clip.normalizeCrop({min: [0.1, 0, 0], max: [0.9, 1, 1]})];
            r.halfDiagonal = clip.halfDiagonal({dims: [10, 20, 20], spacing: [2, 0.5, 1]});
            return r;
        }""")
    assert out["orbitDistance"][1] == pytest.approx(out["orbitDistance"][0], rel=1e-9)
    a, b = out["roundTrip"]
    for key in ("position", "target", "up"):
        assert b[key] == pytest.approx(a[key], abs=1e-5)
    assert out["panAlongView"] == pytest.approx(0.0, abs=1e-6) and out["panLength"] > 0
    assert out["orthoScale"][1] == pytest.approx(out["orthoScale"][0], rel=1e-6)
    assert out["hashSafe"] and out["hashBack"] == out["state"] and out["badHash"] == "refused"
    assert out["sentWhileBusy"] == 1 and out["maxInFlight"] == 1 and out["idle"]
    assert out["sent"] == [{"camera": {"i": 9}, "interacting": True, "tf": {"x": 1}},
                           {"camera": {"i": 19}, "interacting": False}]
    assert out["merged"] == [{"render": {"step": 1, "crop": None, "interactive": {"scale": 0.3, "step": 3}}, "interacting": True}]
    assert out["clipBack"] == [[[0, -1, 0, -5]], [[1, 0, 0, 12.5]], [[0.6, 0, -0.8, 3]], [[0, 0, -1, 2]]]
    assert out["clipY"] == {"enabled": True, "axis": "y", "normal": [0, 1, 0], "flip": True, "offset": -5}  # y <= -5
    assert out["clipOff"] == []
    assert out["crops"] == [None, None, {"min": [0.1, 0, 0], "max": [0.9, 1, 1]}]
    assert out["halfDiagonal"] == pytest.approx(15.0)

    # Touch: a two-finger pinch outwards zooms in (the camera comes closer), one finger orbits.
    box = page.locator("#view").bounding_box()
    gestures = page.evaluate(
        """(box) => {
            const app = window.volserve, c = document.getElementById('view');
            const ev = (type, id, x, y) => c.dispatchEvent(new PointerEvent(type, {pointerId: id, pointerType: 'touch',
                clientX: box.x + x, clientY: box.y + y, bubbles: true, isPrimary: id === 1, button: 0}));
            const dist = () => { const p = app.camera.position, t = app.camera.target;
                                 return Math.hypot(p[0] - t[0], p[1] - t[1], p[2] - t[2]); };
            const d0 = dist(), az0 = app.camera.azimuth;
            ev('pointerdown', 1, 200, 200); ev('pointerdown', 2, 260, 200);
            for (let k = 1; k <= 5; k++) { ev('pointermove', 1, 200 - 10 * k, 200); ev('pointermove', 2, 260 + 10 * k, 200); }
            ev('pointerup', 2, 310, 200); ev('pointerup', 1, 150, 200);
            const d1 = dist();
            ev('pointerdown', 3, 200, 200);
            for (let k = 1; k <= 5; k++) ev('pointermove', 3, 200 + 15 * k, 200);
            ev('pointerup', 3, 275, 200);
            return {d0, d1, az0, az1: app.camera.azimuth};
        }""", box)
    assert gestures["d1"] < gestures["d0"] * 0.8, gestures
    assert gestures["az1"] != pytest.approx(gestures["az0"]), gestures

    # Mouse: the wheel zooms out (scrolling down), a right-drag pans the target across the view.
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    dist = "(c => Math.hypot(...c.position.map((p, i) => p - c.target[i])))(volserve.camera)"
    d0 = page.evaluate(dist)
    page.mouse.move(cx, cy)
    page.mouse.wheel(0, 400)
    assert page.evaluate(dist) > d0 * 1.3
    t0 = page.evaluate("volserve.camera.target")
    page.mouse.down(button="right")
    page.mouse.move(cx + 80, cy + 40, steps=5)
    page.mouse.up(button="right")
    t1 = page.evaluate("volserve.camera.target")
    assert max(abs(a - b) for a, b in zip(t0, t1)) > 1.0, (t0, t1)
    wait_for_still(page)
    _no_errors(page)


def test_dataset_picker_and_bad_links(server, page):
    """The picker opens files and synthetic kinds; a link to a missing dataset says so and falls back."""
    open_viewer(page, server.url + hash_for({"dataset": {"path": "no-such-volume.nrrd"}}))
    err = page.locator("#messages .msg.error").first
    err.wait_for(timeout=30_000)
    assert "no-such-volume.nrrd" in err.inner_text() and "code -3200" in err.inner_text(), err.inner_text()
    first = wait_for_still(page)  # the default dataset instead
    assert page.evaluate("volserve.dataset") != {"path": "no-such-volume.nrrd"}

    values = page.eval_on_selector_all("#dataset option", "os => os.map(o => o.value)")
    assert f"file:{DATASET}" in values
    synthetic = [v for v in values if v.startswith("synthetic:")]
    assert synthetic, values
    kind = "synthetic:sphere" if "synthetic:sphere" in synthetic else synthetic[0]
    page.select_option("#dataset", kind)
    page.wait_for_function(f"volserve.dataset && volserve.dataset.synthetic && volserve.dataset.synthetic.kind === {kind[10:]!r}")
    wait_for_still(page)
    assert page.evaluate("volserve.stats.last.scene") != first["scene"]
    assert kind[10:] in page.locator("#volume-info").inner_text()
    sig = canvas_signature(page)
    assert sig["std"] > 5.0, "synthetic volume shows nothing"
    err.locator("button").click()
    page.console_errors[:] = [e for e in page.console_errors if "no-such-volume" not in e]  # the one we caused
    _no_errors(page)



_RECORD_UPDATES_JS = """() => {
    const s = volserve.scheduler, send = s.send;
    volserve.sentPatches = [];
    s.send = (p) => { volserve.sentPatches.push(JSON.parse(JSON.stringify(p))); return send(p); };
}"""

_SCENE_GET_JS = "async () => (await volserve.rpc.call('scene.get', {id: volserve.sceneId})).scene"


def _drag_slider(page, selector: str, start: float, end: float, steps: int = 8) -> None:
    """Drag a range input's thumb with the mouse from fraction ``start`` to ``end`` of its track."""
    el = page.locator(selector)
    el.scroll_into_view_if_needed()
    box = el.bounding_box()
    thumb = 8  # half of Chromium's 16 px thumb: the thumb's centre runs over width - 16
    track = box["width"] - 2 * thumb
    y = box["y"] + box["height"] / 2
    page.mouse.move(box["x"] + thumb + start * track, y)
    page.mouse.down()
    for i in range(1, steps + 1):
        page.mouse.move(box["x"] + thumb + (start + (end - start) * i / steps) * track, y)
        page.wait_for_timeout(30)
    page.mouse.up()


def _open_link_in_new_page(browser, url: str):
    other = browser.new_context(viewport={"width": 1200, "height": 760}).new_page()
    open_viewer(other, url)
    wait_for_still(other)
    return other


def _hash_written(page) -> None:
    page.wait_for_function("volserve.scheduler.idle")
    page.wait_for_timeout(500)  # the hash is written 300 ms after the last edit


def test_crop_box(server, page, browser):
    """The crop sliders reach the server (interacting while dragged), change the frame, keep min < max,
    and a shared link restores the crop."""
    open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}}))
    first = wait_for_still(page)
    sig0 = canvas_signature(page)
    assert page.locator("#crop-reset").is_disabled()

    # Drag x max down with the mouse: interactive updates while dragging, a still on release.
    page.evaluate(_RECORD_UPDATES_JS)
    _drag_slider(page, "#crop-x-max", 1.0, 0.55)
    wait_for_still(page, after_seq=first["seq"])
    crop = page.evaluate("volserve.render.crop")
    assert crop["min"] == [0, 0, 0] and crop["max"][1:] == [1, 1], crop
    assert 0.45 < crop["max"][0] < 0.65, crop
    assert float(page.locator("#crop-x-max").input_value()) == pytest.approx(crop["max"][0])
    assert page.locator("#crop-x-max + output").inner_text() == f"{crop['max'][0]:.2f}"
    sig1 = canvas_signature(page)
    assert signature_difference(sig0, sig1) > 0.1, "cropping x did not change the frame"
    assert page.evaluate(_SCENE_GET_JS)["render"]["crop"] == crop  # what the server holds
    sent = [p for p in page.evaluate("volserve.sentPatches") if "render" in p]
    assert sent and all(set(p["render"]) == {"crop"} for p in sent), sent  # scene.update {id, render: {crop}}
    assert any(p.get("interacting") is True for p in sent), "dragging did not mark the updates as interacting"
    assert sent[-1]["interacting"] is False and sent[-1]["render"]["crop"] == crop

    # min < max per axis: x min pushed to the end stops just below x max; Home takes it back.
    page.focus("#crop-x-min")
    page.keyboard.press("End")
    pushed = page.evaluate("volserve.render.crop")
    assert pushed["min"][0] == pytest.approx(crop["max"][0] - 0.01) and pushed["max"][0] == crop["max"][0]
    assert float(page.locator("#crop-x-min").input_value()) == pytest.approx(pushed["min"][0])
    page.keyboard.press("Home")
    assert page.evaluate("volserve.render.crop") == crop
    wait_for_still(page)  # the two edits may coalesce into no change at all
    _no_errors(page)

    # A shared link restores the crop, its sliders and the frame.
    _hash_written(page)
    other = _open_link_in_new_page(browser, page.url)
    try:
        assert other.evaluate("volserve.render.crop") == crop
        assert other.evaluate(_SCENE_GET_JS)["render"]["crop"] == crop
        assert float(other.locator("#crop-x-max").input_value()) == pytest.approx(crop["max"][0])
        assert not other.locator("#crop-reset").is_disabled()
        assert signature_difference(sig1, canvas_signature(other)) < 0.05, "the link shows a different frame"
        assert other.locator("#messages .msg.error").count() == 0
    finally:
        other.context.close()

    # Reset: the whole box again.
    last = page.evaluate("volserve.stats.last.seq")
    page.click("#crop-reset")
    wait_for_still(page, after_seq=last)
    assert page.evaluate(_SCENE_GET_JS)["render"]["crop"] is None
    assert float(page.locator("#crop-x-max").input_value()) == 1.0
    assert signature_difference(sig0, canvas_signature(page)) < 0.05, "reset did not bring the whole volume back"
    _no_errors(page)


def test_clip_plane(server, page, browser):
    """The clip plane: enable (x axis through the centre), orient along the view, flip, move; a link restores it."""
    open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}}))
    first = wait_for_still(page)
    sig0 = canvas_signature(page)
    offset = page.locator("#clip-offset")
    assert offset.is_disabled() and page.locator("#clip-flip").is_disabled()
    # The offset slider spans ± half the diagonal of dims × spacing (64³ voxels of spacing 1).
    half = 0.5 * (3 * 64.0 ** 2) ** 0.5
    assert float(offset.get_attribute("max")) == pytest.approx(half, rel=1e-6)
    assert float(offset.get_attribute("min")) == pytest.approx(-half, rel=1e-6)

    page.locator("#clipping").scroll_into_view_if_needed()
    page.locator("#clip-enabled").check()
    enabled = wait_for_still(page, after_seq=first["seq"])
    assert page.evaluate("volserve.render.clip_planes") == [[1, 0, 0, 0]]
    assert page.evaluate(_SCENE_GET_JS)["render"]["clip_planes"] == [[1, 0, 0, 0]]
    sig1 = canvas_signature(page)
    assert signature_difference(sig0, sig1) > 0.1, "enabling the clip plane did not change the frame"
    assert not offset.is_disabled()

    # View direction (the camera's forward vector when pressed), flipped, moved: n = -forward, d = offset.
    forward = page.evaluate("volserve.camera.basis().forward")
    page.click("[data-clip-axis=view]")
    page.click("#clip-flip")
    offset.fill("8")
    page.wait_for_function("volserve.scheduler.idle")
    plane = page.evaluate("volserve.render.clip_planes")
    assert len(plane) == 1 and plane[0][:3] == pytest.approx([-c for c in forward], abs=1e-5), (plane, forward)
    assert plane[0][3] == pytest.approx(8.0, abs=0.2)  # the slider snaps to its step
    assert page.locator("[data-clip-axis=view]").get_attribute("aria-pressed") == "true"
    assert page.locator("[data-clip-axis=x]").get_attribute("aria-pressed") == "false"
    assert page.locator("#clip-flip").get_attribute("aria-pressed") == "true"
    # Unflipped through the centre: the near half is cut away and the section faces the camera.
    page.click("#clip-flip")
    offset.fill("0")
    page.wait_for_function("volserve.scheduler.idle")
    plane = page.evaluate("volserve.render.clip_planes")
    assert plane[0][:3] == pytest.approx(forward, abs=1e-5) and plane[0][3] == 0, plane
    # A crop as well, for the picture: both cuts apply together.
    page.focus("#crop-y-max")
    for _ in range(3):
        page.keyboard.press("PageDown")
    moved = wait_for_still(page, after_seq=enabled["seq"])
    scene = page.evaluate(_SCENE_GET_JS)
    assert scene["render"]["clip_planes"] == plane and scene["render"]["crop"]["max"][1] < 1
    sig2 = canvas_signature(page)
    assert signature_difference(sig1, sig2) > 0.05, "turning and moving the clip plane did not change the frame"
    _no_errors(page)

    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.locator("#clipping").scroll_into_view_if_needed()
    page.wait_for_timeout(300)
    page.screenshot(path=str(ARTIFACTS / "clipping.png"))

    # A shared link restores the plane, its controls (view axis, flipped, offset) and the frame.
    _hash_written(page)
    clip = page.evaluate("volserve.clipPanel.clip")
    other = _open_link_in_new_page(browser, page.url)
    try:
        assert other.evaluate("volserve.render.clip_planes") == plane
        assert other.evaluate(_SCENE_GET_JS)["render"]["clip_planes"] == plane
        assert other.evaluate("volserve.clipPanel.clip") == clip
        assert other.locator("#clip-enabled").is_checked()
        assert other.locator("[data-clip-axis=view]").get_attribute("aria-pressed") == "true"
        assert float(other.locator("#clip-offset").input_value()) == pytest.approx(plane[0][3], abs=1e-6)
        assert signature_difference(sig2, canvas_signature(other)) < 0.05, "the link shows a different frame"
        assert other.locator("#messages .msg.error").count() == 0
    finally:
        other.context.close()

    # Off again: an empty list of planes.
    page.locator("#clip-enabled").uncheck()
    wait_for_still(page, after_seq=moved["seq"])
    assert page.evaluate(_SCENE_GET_JS)["render"]["clip_planes"] == []
    assert offset.is_disabled()
    _no_errors(page)
