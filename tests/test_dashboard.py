"""The dashboard in headless Chromium (Debian's, driven by playwright) against a real server."""

from __future__ import annotations

import pytest

from tests.service_harness import Server, spec, wait_for

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]
# Long enough to watch (the server is stopped before it ends): two strategies x two seeds.
WATCHED = spec("watched", total_steps=100_000)

# How many pixels of the chart's canvas carry the first configuration's colour.
CURVE_PIXELS = """() => {
  const canvas = document.querySelector('#chart canvas');
  const { data } = canvas.getContext('2d').getImageData(0, 0, canvas.width, canvas.height);
  let n = 0;
  for (let i = 0; i < data.length; i += 4) {
    if (Math.abs(data[i] - 0x2f) < 24 && Math.abs(data[i + 1] - 0x6f) < 24 && Math.abs(data[i + 2] - 0xdf) < 24 && data[i + 3] > 200) n++;
  }
  return n;
}"""


@pytest.fixture()
def page(tmp_path):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        # A fresh profile per test (playwright passes it as --user-data-dir); never a downloaded browser.
        context = playwright.chromium.launch_persistent_context(
            tmp_path / "profile",
            executable_path=CHROMIUM,
            args=CHROMIUM_FLAGS,
            headless=True,
            viewport={"width": 1280, "height": 1100},
        )
        try:
            yield context.new_page()
        finally:
            context.close()


def test_dashboard_shows_progress_curves_workers_and_rows_live(page, tmp_path):
    server = Server(tmp_path / "data", "--workers", "2").start()
    try:
        page.goto(server.url + "/")
        page.wait_for_selector("#no-experiments", state="visible")
        assert server.submit(WATCHED).status_code == 201

        progress = page.locator('progress[data-id="watched"]')
        progress.wait_for(timeout=60_000)

        def used() -> int:
            return int(progress.get_attribute("value") or 0)

        first = wait_for(used, 90, "the progress bar to move")
        wait_for(lambda: used() > first, 90, "the progress bar to advance")
        assert used() <= int(progress.get_attribute("max"))

        page.wait_for_function("Number(document.getElementById('chart').dataset.points) > 0", timeout=60_000)
        wait_for(lambda: page.evaluate(CURVE_PIXELS) > 50, 30, "the first curve to be drawn")
        assert page.locator("#workers tbody tr.worker").count() == 2
        assert page.locator("#workers tbody tr.node").count() == 1  # actors grouped by their Ray node
        assert page.locator("#latest tbody tr").count() > 0
        assert page.locator(".links a", has_text="parquet").first.get_attribute("href") == "/experiments/watched/evaluations.parquet"
        page.screenshot(path=str(tmp_path / "dashboard.png"), full_page=True)
        assert (tmp_path / "dashboard.png").stat().st_size > 10_000
    finally:
        server.stop()
