"""Issue 11 item 1 in the page (headless Chromium, the GL engine on llvmpipe): a drag that starts
while a full-quality still renders gets frames at once, and opening a volume shows a frame
before its still is done.

On main the 2 s drag during an aneurism still got 0 frames (the still ran to its end first)
and opening aneurism showed nothing for 5.5 s. Bounds here are several times what the new
code needs on this shared 2-core machine (docs/BENCHMARKS.md has the measured numbers), and a
fraction of the still they would otherwise wait for.
"""

from __future__ import annotations

import time

import pytest

from browser_helpers import ARTIFACTS, ServerProcess, hash_for, chromium, new_page, open_viewer, wait_for_still

pytestmark = pytest.mark.browser

DATASET = "aneurism.vti"   # 256³: a still of the page's view takes seconds on llvmpipe


@pytest.fixture(scope="module")
def server(tmp_path_factory, datasets_dir):
    srv = ServerProcess.start(tmp_path_factory.mktemp("fair-browser-state"), datasets_dir)
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def page():
    with chromium() as browser, new_page(browser, 1400, 900) as page:
        yield page


def _frames(page) -> tuple[int, str | None, int | None]:
    return tuple(page.evaluate("[volserve.stats.framesDrawn, (volserve.stats.last || {}).quality || null, "
                               "(volserve.stats.last || {}).width || null]"))


def test_a_drag_during_a_still_gets_frames_at_once(server, page):
    t_open = time.monotonic()
    open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}}))
    first_at = None
    while time.monotonic() - t_open < 120:
        n, quality, _ = _frames(page)
        if n >= 1:
            first_at = time.monotonic() - t_open
            break
        page.wait_for_timeout(20)
    still = wait_for_still(page)
    still_at = time.monotonic() - t_open

    # A still of another view starts (a click-release, no drag: full quality)...
    box = page.locator("#view").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.evaluate("(async () => { const c = volserve.camera.toJSON(); "
                  "c.position = [c.position[0] * 0.9, c.position[1] * 1.1, c.position[2]]; "
                  "volserve.scheduler.push({camera: c}); })()")
    page.wait_for_timeout(300)
    last = page.evaluate("[volserve.stats.last.seq, volserve.stats.last.quality]")
    # (its preview may be on screen already: a coarse frame of the new view, not the still)
    assert last[0] == still["seq"] or last[1] == "interactive", f"the still should still be rendering: {last}"

    # ...and the person starts dragging while it renders.
    n0, _, _ = _frames(page)
    page.mouse.move(cx, cy)
    t_press = time.monotonic()
    page.mouse.down()
    first_drag, drag_frames, sizes = None, 0, set()
    i = 0
    while time.monotonic() - t_press < 2.0:
        i += 1
        page.mouse.move(cx + 4 * i, cy + (i % 7))
        page.wait_for_timeout(30)
        n, quality, width = _frames(page)
        if n > n0:
            if quality == "interactive":
                drag_frames += n - n0
                sizes.add(width)
                if first_drag is None:
                    first_drag = time.monotonic() - t_press
            n0 = n
    page.mouse.up()
    wait_for_still(page, after_seq=still["seq"])
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "drag-during-still.png"))

    print(f"\nopen -> first frame {first_at:.2f} s, -> still {still_at:.2f} s; press during a still -> first drag "
          f"frame {first_drag} s, {drag_frames} drag frames in 2 s, widths {sorted(sizes)}")
    assert first_at is not None and first_at < still_at      # a coarse frame before the still
    assert first_drag is not None and first_drag < 1.5, first_drag
    assert drag_frames >= 5, drag_frames
