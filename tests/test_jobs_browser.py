"""The page's "Find transfer functions" panel in headless Chromium: submit, progress, gallery, apply, reload."""

from __future__ import annotations

import pytest

from browser_helpers import (ARTIFACTS, ServerProcess, chromium, hash_for, new_page, open_viewer, shown_errors,
                             wait_for_still)

pytestmark = [pytest.mark.browser, pytest.mark.slow]

DATASET = "neghip.nrrd"


@pytest.fixture(scope="module")
def server(tmp_path_factory, datasets_dir):
    srv = ServerProcess.start(tmp_path_factory.mktemp("jobs-browser-state"), datasets_dir)
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def browser():
    with chromium() as browser:
        yield browser


def test_find_transfer_functions_panel(server, browser):
    with new_page(browser, 1280, 900) as page:
        open_viewer(page, server.url + hash_for({"dataset": {"path": DATASET}}))
        wait_for_still(page)
        panel = page.locator("#jobs")
        panel.scroll_into_view_if_needed()
        assert panel.is_visible()
        # The option lists are server.hello's (capabilities.jobs), not the page's.
        caps = page.evaluate("volserve.caps.raw.jobs")
        assert page.locator("#job-basis option").evaluate_all("os => os.map(o => o.value)") == caps["basis"]
        assert page.locator("#job-algorithm option").evaluate_all("os => os.map(o => o.value)") == caps["algorithms"]
        assert page.locator("#job-basis").input_value() == caps["defaults"]["basis"]

        calls = []
        page.on("websocket", lambda ws: ws.on("framesent", lambda f: calls.append(f)))
        page.fill("#job-budget", "150")
        page.fill("#job-seed", "3")
        page.click("#job-submit")
        # Progress: the bar moves while the job runs, the status names evaluations and the best score.
        page.wait_for_function("document.querySelector('#jobs').dataset.state === 'running'", timeout=60_000)
        page.wait_for_function("document.querySelector('#job-progress').value > 0", timeout=60_000)
        assert "evaluations" in page.locator("#job-status").inner_text()
        page.wait_for_function("document.querySelector('#jobs').dataset.state === 'finished'", timeout=180_000)
        assert page.evaluate("document.querySelector('#job-progress').value") == 1
        # Gallery: cards grouped by similarity, each with a loaded PNG thumbnail, score and parameters.
        page.wait_for_function("document.querySelector('#job-gallery').dataset.thumbnails === 'loaded'",
                               timeout=60_000)
        cards = page.locator(".job-card")
        n = cards.count()
        job_id = page.evaluate("volserve.jobsPanel.selected")
        results = page.evaluate("(id) => volserve.rpc.call('jobs.results', {id})", job_id)["results"]
        assert n == len(results) and 1 <= n <= 20
        groups = page.locator(".job-group h3").all_inner_texts()
        assert groups and groups[0] == "Group 1" and len(groups) == len({r["group"] for r in results})
        loaded = page.evaluate("[...document.querySelectorAll('.job-card img')].map(i => i.complete && i.naturalWidth)")
        assert all(w == 96 for w in loaded), loaded
        first = page.locator('.job-card[data-rank="1"]')
        assert "µ" in first.inner_text() and f"{results[0]['score']:.3f}" in first.inner_text()
        # Cards sit in their result's group (the server's similarity groups, best group first).
        for r in results:
            card = page.locator(f'.job-card[data-rank="{r["rank"]}"]')
            assert card.evaluate("(c) => c.closest('.job-group').querySelector('h3').textContent") == \
                f"Group {r['group'] + 1}"
        page.locator("#job-gallery").scroll_into_view_if_needed()
        page.screenshot(path=str(ARTIFACTS / "jobs-panel.png"), full_page=False)

        # Apply: clicking a card puts its TF into the scene (what the server holds afterwards).
        seq = page.evaluate("volserve.stats.last.seq")
        pick = results[min(1, n - 1)]
        page.locator(f'.job-card[data-rank="{pick["rank"]}"]').click()
        wait_for_still(page, after_seq=seq)
        scene_tf = page.evaluate("(id) => volserve.rpc.call('scene.get', {id}).then(r => r.scene.tf)",
                                 page.evaluate("volserve.sceneId"))
        assert scene_tf["basis"] == pytest.approx(pick["tf"]["basis"])
        assert scene_tf.get("colormap") == pick["tf"].get("colormap")

        # The job list survives a reload: the same job is listed and shown again with its gallery.
        page.reload()
        page.wait_for_function("window.volserve !== undefined")
        page.wait_for_function("document.querySelector('#job-gallery').dataset.thumbnails === 'loaded'",
                               timeout=60_000)
        assert page.evaluate("volserve.jobsPanel.selected") == job_id
        assert page.locator("#job-list option").evaluate_all("os => os.map(o => o.value)").count(job_id) == 1
        assert page.locator(".job-card").count() == n
        assert not page.console_errors, page.console_errors
        assert shown_errors(page) == []
