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
    canvas_mean_rgb,
    canvas_signature,
    hash_for,
    chromium,
    new_page,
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
    with chromium() as browser:
        yield browser


@pytest.fixture()
def page(browser):
    with new_page(browser, 1200, 760, downloads=True) as page:
        yield page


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

    # Screenshot: a PNG at the size asked for, through scene.render.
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
    page.select_option("#compositing", "alpha_corrected")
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
        assert other.evaluate("volserve.render.compositing") == "alpha_corrected"
        assert other.locator("#compositing").input_value() == "alpha_corrected"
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


# -- one source of truth: server.hello ------------------------------------------------------------------------

_HELLO_JS = "async () => (await volserve.rpc.call('server.hello', {})).capabilities"
_OPTIONS_JS = "(sel) => [...document.querySelectorAll(sel + ' option')].map((o) => o.value)"
_WEB = Path(__file__).resolve().parents[1] / "client" / "web"


def _record_calls(page) -> None:
    """Record every RPC method the page calls from now on (volserve.calls)."""
    page.evaluate("""() => {
        const rpc = volserve.rpc, call = rpc.call.bind(rpc);
        volserve.calls = [];
        rpc.call = (m, p, o) => { volserve.calls.push(m); return call(m, p, o); };
    }""")


def test_option_lists_are_hellos(server, page):
    """Every list the page offers is server.hello's: renderers, compositing per renderer, colormaps,
    basis forms with their parameter ranges and defaults, presets, light types and spaces."""
    open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}}))
    wait_for_still(page)
    caps = page.evaluate(_HELLO_JS)
    renderers = [r["name"] for r in caps["renderers"]]
    assert "slicing" in renderers  # issue 6: the page offers slicing
    assert page.evaluate(_OPTIONS_JS, "#renderer") == renderers
    assert page.evaluate(_OPTIONS_JS, "#tf-colormap") == caps["colormaps"]
    assert page.evaluate(_OPTIONS_JS, "#tf-mode") == ["points", *caps["basis"]]
    # Presets: hello's, in its order, less those the server says do not fit this volume (tf.presets {volume}).
    fitting = page.evaluate("volserve.presets.filter(p => p.fits !== false).map(p => p.name)")
    assert page.evaluate(_OPTIONS_JS, "#preset") == ["", *[n for n in caps["presets"] if n in fitting]]
    assert page.evaluate("volserve.presets.map(p => p.name)") == caps["presets"]
    assert page.evaluate(_OPTIONS_JS, "#light-space") == caps["light_spaces"]
    assert page.eval_on_selector_all("#light-add button", "bs => bs.map(b => b.dataset.lightType)") == caps["light_types"]
    # The renderer's description is shown under the selector.
    current = page.evaluate("volserve.render.renderer")
    about = next(r["description"] for r in caps["renderers"] if r["name"] == current)
    assert page.locator("#renderer-about").inner_text() == about

    # Basis forms: one slider per parameter, with the server's range, starting at its default.
    kind = "double_gaussian" if "double_gaussian" in caps["basis"] else next(iter(caps["basis"]))
    page.select_option("#tf-mode", kind)
    page.wait_for_function("volserve.scheduler.idle")
    sliders = page.eval_on_selector_all(
        "#tf-basis-sliders input", "is => is.map(i => ({name: i.dataset.key, min: +i.min, max: +i.max, value: +i.value}))")
    params = caps["basis"][kind]["params"]
    assert [s["name"] for s in sliders] == [p["name"] for p in params]
    for s, p in zip(sliders, params):
        assert (s["min"], s["max"]) == (p["min"], p["max"]), (s, p)
        assert s["value"] == pytest.approx(p["default"], abs=(p["max"] - p["min"]) / 200), (s, p)
    basis = page.evaluate("volserve.tf.basis")
    for p in params:  # "g1.mu" nests as {g1: {mu}}
        v = basis
        for k in p["name"].split("."):
            v = v[k]
        assert v == pytest.approx(p["default"]), p
    wait_for_still(page)
    _no_errors(page)


def test_no_option_lists_or_defaults_in_the_page_source():
    """The page's files hold no copy of a server table: no renderer, compositing, colormap, preset
    or basis name as a string literal or an <option>, and no DEFAULT_RENDER."""
    from volserve.net.handlers.server import capabilities
    from volserve.net.session import Services  # noqa: F401  (capabilities needs only limits and backend)

    class _Services:
        limits = __import__("volserve.net.limits", fromlist=["Limits"]).Limits()
        backend = None

    caps = capabilities(_Services())
    names = ({r["name"] for r in caps["renderers"]} | set(caps["compositing"]) | set(caps["colormaps"])
             | set(caps["presets"]) | set(caps["basis"]))
    found = []
    for f in sorted(_WEB.rglob("*")):
        if f.suffix not in (".js", ".html"):
            continue
        text = f.read_text()
        for name in names:
            for literal in (f"'{name}'", f'"{name}"', f"`{name}`", f">{name}<"):
                if literal in text:
                    found.append(f"{f.relative_to(_WEB)}: {literal}")
        if "DEFAULT_RENDER" in text:
            found.append(f"{f.relative_to(_WEB)}: DEFAULT_RENDER")
    assert not found, "copies of server tables in the page:\n" + "\n".join(found)


_PATCHED_DEFAULTS = '''
# Test hook (tests/test_browser.py): other server defaults, in the gateway and every worker.
import inspect

def _patch_default(cls, name, value):
    init = cls.__init__
    params = list(inspect.signature(init).parameters)[1:]
    defaults = list(init.__defaults__)
    defaults[params.index(name) - (len(params) - len(defaults))] = value
    init.__defaults__ = tuple(defaults)

from volserve.render.options import Interactive, RenderOptions
from volserve.render.scene import Light
_patch_default(RenderOptions, "step", 1.25)
_patch_default(Interactive, "scale", 0.35)
_patch_default(Light, "intensity", 0.6)
_patch_default(Light, "color", (1.0, 0.9, 0.7))
'''


def test_page_follows_the_servers_defaults(tmp_path_factory, datasets_dir, browser):
    """Served with other defaults (render.step 1.25, interactive scale 0.35, a warm dimmer default
    light), the page shows them, a new light gets them, and links leave them out."""
    srv = ServerProcess.start(tmp_path_factory.mktemp("patched-state"), datasets_dir, sitecustomize=_PATCHED_DEFAULTS)
    page = browser.new_context(viewport={"width": 1200, "height": 760}).new_page()
    page.console_errors = []  # type: ignore[attr-defined]
    page.on("console", lambda m: m.type == "error" and page.console_errors.append(m.text))
    try:
        open_viewer(page, srv.url + hash_for({"dataset": {"path": DATASET}}))
        wait_for_still(page)
        caps = page.evaluate(_HELLO_JS)
        assert caps["defaults"]["render"]["step"] == 1.25 and caps["defaults"]["light"]["intensity"] == 0.6
        assert float(page.locator("#step").input_value()) == 1.25
        assert page.locator("#step-out").inner_text() == "1.25"
        assert float(page.locator("#interactive-scale").input_value()) == 0.35
        scene = page.evaluate(_SCENE_GET_JS)
        assert scene["render"]["step"] == 1.25 and scene["lights"][0]["intensity"] == 0.6
        page.click("[data-light-type=directional]")
        page.wait_for_function("volserve.scheduler.idle && volserve.lights.lights.length === 2")
        added = page.evaluate("volserve.lights.lights[1]")
        assert added["id"] == "l2" and added["intensity"] == 0.6 and added["color"] == [1.0, 0.9, 0.7], added
        assert page.locator("#light-intensity-out").inner_text() == "0.60"
        # The link carries what differs from the defaults only.
        _hash_written(page)
        state = json.loads(base64.urlsafe_b64decode(page.url.split("#", 1)[1] + "=="))
        assert "step" not in state["render"] and "interactive" not in state["render"], state["render"]
        _no_errors(page)
    finally:
        page.context.close()
        srv.stop()


def test_a_renderer_the_page_never_heard_of(server, page):
    """A server that lists one more renderer (hello rewritten on the way): the page offers it with
    its own compositing forms, falling back to one it supports when switching."""
    def rewrite(ws):
        server_ws = ws.connect_to_server()

        def from_server(message):
            msg = json.loads(message) if isinstance(message, str) else None
            caps = msg and isinstance(msg.get("result"), dict) and msg["result"].get("capabilities")
            if caps:
                caps["renderers"].append({"name": "splat_sheet", "description": "sheet-buffer splatting (test)",
                                          "compositing": ["alpha"]})
                message = json.dumps(msg)
            ws.send(message)

        server_ws.on_message(from_server)
        ws.on_message(lambda m: server_ws.send(m))

    page.route_web_socket("**/ws", rewrite)
    open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}}))
    wait_for_still(page)
    assert page.evaluate(_OPTIONS_JS, "#renderer")[-1] == "splat_sheet"
    page.select_option("#compositing", "mip")
    page.wait_for_function("volserve.scheduler.idle")
    _record_updates = page.evaluate(_RECORD_UPDATES_JS)  # noqa: F841
    page.evaluate("""() => { const s = volserve.scheduler; s.send = (p) => { volserve.sentPatches.push(p); return Promise.resolve(); }; }""")
    page.select_option("#renderer", "splat_sheet")  # not sent on to the real server: it does not know it
    page.wait_for_function("volserve.sentPatches.length > 0")
    assert page.evaluate(_OPTIONS_JS, "#compositing") == ["alpha"]
    assert page.evaluate("volserve.sentPatches")[-1]["render"] == {"renderer": "splat_sheet", "compositing": "alpha"}
    assert page.locator("#renderer-about").inner_text() == "sheet-buffer splatting (test)"


def test_slicing_renders(server, page):
    """The renderer selector switches to 3D texture slicing: the compositing list narrows to its
    forms, an unsupported form falls back, the server renders it, and it shows the same volume."""
    open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}}))
    first = wait_for_still(page)
    caps = page.evaluate(_HELLO_JS)
    forms = {r["name"]: r["compositing"] for r in caps["renderers"]}
    sig_ray = canvas_signature(page)
    page.select_option("#compositing", "mip")
    mip = wait_for_still(page, after_seq=first["seq"])
    assert "mip" not in forms["slicing"]
    page.select_option("#renderer", "slicing")
    sliced = wait_for_still(page, after_seq=mip["seq"])
    assert page.evaluate(_OPTIONS_JS, "#compositing") == forms["slicing"]
    scene = page.evaluate(_SCENE_GET_JS)
    assert scene["render"]["renderer"] == "slicing"
    assert scene["render"]["compositing"] == caps["defaults"]["render"]["compositing"]  # mip fell back to the default
    assert page.locator("#compositing").input_value() == scene["render"]["compositing"]
    sig_slice = canvas_signature(page)
    assert sig_slice["std"] > 5.0 and sig_slice["distinct"] > 16, "slicing shows nothing"
    # The same TF and compositing through another renderer: the same picture, near enough.
    assert signature_difference(sig_ray, sig_slice) < 0.15, "slicing shows another picture than ray casting"
    # Its other form renders too, and looks different.
    other = next(f for f in forms["slicing"] if f != scene["render"]["compositing"])
    page.select_option("#compositing", other)
    wait_for_still(page, after_seq=sliced["seq"])
    assert page.evaluate(_SCENE_GET_JS)["render"]["compositing"] == other
    _no_errors(page)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.set_viewport_size({"width": 1400, "height": 900})
    page.select_option("#compositing", scene["render"]["compositing"])
    page.wait_for_timeout(400)
    wait_for_still(page)
    page.locator("#h-render").scroll_into_view_if_needed()
    page.screenshot(path=str(ARTIFACTS / "slicing.png"))


# -- the TF curve is the server's ------------------------------------------------------------------------------

def test_tf_curve_is_tf_sample(server, page):
    """The editor draws tf.sample's curve of the TF being edited (no JS basis functions or colormaps);
    a preset's normalised TF comes from scene.update's answer, never from polling scene.get."""
    open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}}))
    first = wait_for_still(page)
    _record_calls(page)
    presets = page.evaluate("volserve.presets.map(p => p.name)")
    name = "gaussian-viridis" if "gaussian-viridis" in presets else presets[0]
    page.select_option("#preset", name)
    wait_for_still(page, after_seq=first["seq"])
    page.wait_for_function("volserve.tfEditor.sampler.idle && volserve.tfEditor.curve !== null")
    calls = page.evaluate("volserve.calls")
    assert "scene.get" not in calls and "scene.update" in calls and "tf.sample" in calls, calls
    server_tf = page.evaluate(_SCENE_GET_JS)["tf"]
    assert page.evaluate("volserve.tf") == server_tf  # scene.update answered with the normalised TF
    assert page.evaluate("volserve.tfEditor.getTF()")["basis"] == server_tf["basis"]
    page.evaluate("volserve.calls = []")  # the scene.get above was the test's

    def check_curve():
        got = page.evaluate("""async () => {
            const ed = volserve.tfEditor, c = ed.curve;
            const ref = await volserve.rpc.call('tf.sample', {tf: ed.getTF(), volume: volserve.session.volumeId, n: c.n});
            // Where the curve is drawn: near each sample's point the canvas shows the curve's bright line.
            const cv = document.getElementById('tf-canvas'), dpr = window.devicePixelRatio || 1;
            const g = cv.getContext('2d'), path = ed.curvePath();
            // (Away from the control points' handles, which are drawn over the curve in their colour.)
            const handles = ed.mode === 'points' ? ed.points.map((p) => ed._toScreen(p.x, ed._shown(p.rgba[3]))) : [];
            const free = ([x, y]) => handles.every(([hx, hy]) => Math.hypot(hx - x, hy - y) > 8);
            const lit = path.filter((p, i) => i % 8 === 4 && free(p)).map(([x, y]) => {
                const d = g.getImageData(Math.round(x * dpr) - 2, Math.round(y * dpr) - 2, 5, 5).data;  // within 2 px
                let best = 0;
                for (let k = 0; k < d.length; k += 4) best = Math.max(best, d[k] + d[k + 1] + d[k + 2]);
                return best;
            });
            return {curve: {values: c.values, opacity: c.opacity, color: c.color, domain: c.domain}, ref, lit};
        }""")
        for key in ("values", "opacity", "color", "domain"):
            assert got["curve"][key] == got["ref"][key], key
        assert min(got["lit"]) > 450, f"the curve is not drawn where tf.sample puts it: {got['lit']}"
        return got

    got = check_curve()
    assert max(got["ref"]["opacity"]) > 0.05
    # A points TF edited by hand: the curve follows the server's sample again.
    page.select_option("#tf-mode", "points")
    page.wait_for_function("volserve.scheduler.idle && volserve.tfEditor.sampler.idle")
    tfbox = page.locator("#tf-canvas").bounding_box()
    page.mouse.dblclick(tfbox["x"] + 0.3 * tfbox["width"], tfbox["y"] + 0.3 * tfbox["height"])
    page.wait_for_function("volserve.scheduler.idle && volserve.tfEditor.sampler.idle")
    page.wait_for_timeout(100)
    check_curve()
    assert "scene.get" not in page.evaluate("volserve.calls")
    wait_for_still(page)
    _no_errors(page)


# -- lights ----------------------------------------------------------------------------------------------------

def _light_ids(page) -> list[str]:
    return page.eval_on_selector_all("#light-list li", "ls => ls.map(l => l.dataset.lightId)")


def test_lights_panel(server, page):
    """Add, move (sphere and angles), colour, dim, re-space and delete lights: each reaches the server
    as scene.update lights and changes the frame; ids come from the server; max_lights stops adding."""
    page.set_viewport_size({"width": 1400, "height": 900})
    open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}}))
    first = wait_for_still(page)
    caps = page.evaluate(_HELLO_JS)
    assert _light_ids(page) == [l["id"] for l in caps["defaults"]["lights"]]
    page.locator("#shading").check()
    last = wait_for_still(page, after_seq=first["seq"])
    assert page.locator("#light-note").inner_text() == ""
    sig0 = canvas_signature(page)

    def settled(prev):
        return wait_for_still(page, after_seq=prev["seq"])

    # Add a directional light: the server names it l2, the frame gets brighter on one side.
    page.locator("#lights").scroll_into_view_if_needed()
    page.evaluate(_RECORD_UPDATES_JS)
    page.click("[data-light-type=directional]")
    last = settled(last)
    assert _light_ids(page) == ["l1", "l2"]
    assert page.locator("#light-list li[aria-selected=true]").get_attribute("data-light-id") == "l2"
    server_lights = page.evaluate(_SCENE_GET_JS)["lights"]
    assert [l["id"] for l in server_lights] == ["l1", "l2"]
    assert page.evaluate("volserve.sentPatches")[-1]["lights"][1].get("id") is None  # the server assigned it
    sig1 = canvas_signature(page)
    assert signature_difference(sig0, sig1) > 0.05, "adding a light did not change the frame"

    # Move it by dragging on the sphere: interactive updates while dragging, a still on release.
    before = page.evaluate("volserve.lights.selected.direction")
    box = page.locator("#light-sphere").bounding_box()
    cx, cy, r = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2, box["width"] / 2 - 7
    page.evaluate(_RECORD_UPDATES_JS)
    page.mouse.move(cx - 0.5 * r, cy - 0.5 * r)
    page.mouse.down()
    for i in range(1, 9):
        page.mouse.move(cx - 0.5 * r + i * 0.17 * r, cy - 0.5 * r + i * 0.1 * r)
        page.wait_for_timeout(30)
    page.mouse.up()
    last = settled(last)
    moved = page.evaluate("volserve.lights.selected.direction")
    assert moved != pytest.approx(before, abs=0.05)
    assert page.evaluate(_SCENE_GET_JS)["lights"][1]["direction"] == pytest.approx(moved, abs=1e-6)
    sent = [p for p in page.evaluate("volserve.sentPatches") if "lights" in p]
    assert any(p["interacting"] for p in sent) and sent[-1]["interacting"] is False
    assert all(len(p["lights"]) == 2 for p in sent)  # replaced whole
    sig2 = canvas_signature(page)
    assert signature_difference(sig1, sig2) > 0.03, "moving the light did not change the frame"

    # By angles: from the right (azimuth 90°), level: it travels along -x in camera space.
    page.fill("#light-azimuth", "90")
    page.fill("#light-elevation", "0")
    page.locator("#light-elevation").dispatch_event("change")
    last = settled(last)
    assert page.evaluate(_SCENE_GET_JS)["lights"][1]["direction"] == pytest.approx([-1, 0, 0], abs=1e-5)
    sig3 = canvas_signature(page)

    # Colour: a red light makes the picture redder.
    rgb0 = canvas_mean_rgb(page)
    page.evaluate("""() => { const c = document.getElementById('light-color'); c.value = '#ff0000';
                             c.dispatchEvent(new Event('input', {bubbles: true})); }""")
    last = settled(last)
    assert page.evaluate(_SCENE_GET_JS)["lights"][1]["color"] == [1, 0, 0]
    rgb1 = canvas_mean_rgb(page)
    assert rgb1[0] - rgb1[1] > rgb0[0] - rgb0[1] + 1.0, (rgb0, rgb1)

    # Space: world keeps the light where it is now (converted by the camera), so the frame stays.
    page.select_option("#light-space", "world")
    last = settled(last)
    l2 = page.evaluate(_SCENE_GET_JS)["lights"][1]
    assert l2["space"] == "world"
    basis = page.evaluate("volserve.camera.basis()")
    assert l2["direction"] == pytest.approx([-c for c in basis["right"]], abs=1e-4)  # -x of the camera, in the world
    sig4 = canvas_signature(page)
    assert signature_difference(sig4, canvas_signature(page)) < 0.02
    # Intensity 0: the light goes dark and the frame comes back to the one-light picture.
    page.fill("#light-intensity", "0")
    page.locator("#light-intensity").dispatch_event("change")
    last = settled(last)
    assert page.evaluate(_SCENE_GET_JS)["lights"][1]["intensity"] == 0
    assert signature_difference(sig0, canvas_signature(page)) < 0.03, "a light of intensity 0 still shows"
    page.fill("#light-intensity", "1")
    page.locator("#light-intensity").dispatch_event("change")
    last = settled(last)

    # A point light, placed by numbers.
    page.click("[data-light-type=point]")
    last = settled(last)
    assert _light_ids(page) == ["l1", "l2", "l3"]
    assert page.locator("#light-position").is_visible() and not page.locator("#light-direction").is_visible()
    sig5 = canvas_signature(page)
    assert signature_difference(sig4, sig5) > 0.03, "adding a point light did not change the frame"
    page.fill("#light-x", "-60")
    page.locator("#light-x").dispatch_event("change")
    last = settled(last)
    assert page.evaluate(_SCENE_GET_JS)["lights"][2]["position"][0] == -60
    assert signature_difference(sig5, canvas_signature(page)) > 0.02, "moving the point light did not change the frame"

    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.click("#light-list li[data-light-id=l2] .light-pick")  # the directional one: its sphere shows
    assert page.locator("#light-direction").is_visible()
    page.evaluate("document.getElementById('h-lights').scrollIntoView({block: 'start'})")
    page.wait_for_timeout(300)
    page.screenshot(path=str(ARTIFACTS / "lights.png"))

    # Delete both added lights: back to the one-light frame.
    page.click("[aria-label='Delete light l3']")
    last = settled(last)
    page.click("[aria-label='Delete light l2']")
    last = settled(last)
    assert _light_ids(page) == ["l1"] and [l["id"] for l in page.evaluate(_SCENE_GET_JS)["lights"]] == ["l1"]
    assert signature_difference(sig0, canvas_signature(page)) < 0.03, "deleting the lights did not restore the frame"

    # The server's limit: at max_lights the add buttons are disabled.
    limit = caps["limits"]["max_lights"]
    for n in range(2, limit + 1):
        page.click("[data-light-type=directional]")
        page.wait_for_function(f"volserve.scheduler.idle && volserve.lights.lights.length === {n} && volserve.lights.pendingAdd === null")
    assert page.locator("[data-light-type=directional]").is_disabled()
    assert page.locator("[data-light-type=point]").is_disabled()
    assert page.locator("#light-count").inner_text() == f"{limit} / {limit}"
    page.click(f"[aria-label='Delete light l{limit}']")
    page.wait_for_function("volserve.scheduler.idle")
    assert not page.locator("[data-light-type=point]").is_disabled()
    wait_for_still(page)
    _no_errors(page)


def test_lights_survive_a_link(server, page, browser):
    """A link carries the lights; opening it restores them with their ids."""
    open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}}))
    first = wait_for_still(page)
    page.locator("#shading").check()
    page.click("[data-light-type=point]")
    wait_for_still(page, after_seq=first["seq"])
    lights = page.evaluate(_SCENE_GET_JS)["lights"]
    _hash_written(page)
    other = _open_link_in_new_page(browser, page.url)
    try:
        assert other.evaluate(_SCENE_GET_JS)["lights"] == lights
        assert other.eval_on_selector_all("#light-list li", "ls => ls.map(l => l.dataset.lightId)") == ["l1", "l2"]
        assert other.locator("#shading").is_checked()
    finally:
        other.context.close()


# -- rpc.js against binary.json --------------------------------------------------------------------------------

def _schema_header_layouts() -> dict:
    """binary.json's headers in the form of rpc.js's BINARY_HEADERS table, $refs resolved."""
    schemas = Path(__file__).resolve().parents[1] / "proto" / "schemas"
    docs = {f.name: json.loads(f.read_text()) for f in schemas.glob("*.json")}

    def resolve(ref: str, base: str):
        file, _, ptr = ref.partition("#")
        node = docs[file or base]
        for part in ptr.strip("/").split("/"):
            node = node[part]
        return node, file or base

    def field(prop: dict, base: str) -> dict:
        if "$ref" in prop:
            ref = prop["$ref"]
            if ref.endswith("envelope.json#/$defs/object_id"):
                return {"kind": "object_id"}
            if ref.endswith("envelope.json#/$defs/id"):
                return {"kind": "request_id"}
            return field(*resolve(ref, base))
        if "const" in prop:
            return {"kind": "const", "value": prop["const"]}
        if "enum" in prop:
            return {"kind": "enum", "values": prop["enum"]}
        out = {"kind": prop["type"]}
        out.update({k: prop[k] for k in ("minimum", "maximum") if k in prop})
        return out

    out = {}
    for alt in docs["binary.json"]["oneOf"]:
        d, base = resolve(alt["$ref"], "binary.json")
        name = d["properties"]["type"]["const"]
        groups = []
        if "oneOf" in d:
            groups.append(sorted(o["required"][0] for o in d["oneOf"]))
        out[name] = {"required": sorted(d["required"]), "exactlyOne": groups,
                     "additional": d.get("additionalProperties", True) is not False,
                     "fields": {k: field(v, base) for k, v in d["properties"].items()}}
    env = docs["envelope.json"]["$defs"]
    out["_ids"] = {"object_id": {"pattern": env["object_id"]["pattern"], "minLength": env["object_id"]["minLength"],
                                 "maxLength": env["object_id"]["maxLength"]},
                   "request_id": env["id"]["oneOf"]}
    return out


def test_binary_header_layout_matches_schema(server, page):
    """rpc.js's hand copy of the binary header layout (BINARY_HEADERS, ID_RULES) is binary.json's."""
    open_viewer(page, server.url)
    page_side = page.evaluate("""async () => {
        const rpc = await import('./js/rpc.js');
        const out = {};
        for (const [name, h] of Object.entries(rpc.BINARY_HEADERS)) {
            out[name] = {required: [...h.required].sort(), exactlyOne: h.exactlyOne.map((g) => [...g].sort()),
                         additional: h.additional, fields: h.fields};
        }
        return {headers: out, ids: rpc.ID_RULES};
    }""")
    schema = _schema_header_layouts()
    ids = schema.pop("_ids")
    assert page_side["headers"] == schema
    oid = page_side["ids"]["object_id"]
    assert ids["object_id"] == {"pattern": f"^[{oid['charset']}]+$", "minLength": oid["minLength"], "maxLength": oid["maxLength"]}
    assert ids["request_id"] == [{"type": "string", "maxLength": page_side["ids"]["request_id"]["maxLength"]}, {"type": "integer"}]
