"""The dashboard in headless Chromium (Debian's, driven by playwright) against a real server."""

from __future__ import annotations

import io
import re
import shutil
import sqlite3
import time
from contextlib import closing

import pytest
from PIL import Image, ImageSequence

from coopt.services.analysis.statistics import best_designs
from coopt.services.experiment.spec import ALLOW_MODULE_PLUGINS, validate
from coopt.services.server.designs import DesignPictures
from coopt.services.server.record import ExperimentRecord
from coopt.strategies.budget import configuration_label
from tests.gate import Gate
from tests.service_harness import TINY, Server, rows, spec, wait_for

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
# Several configurations x two seeds, whose episodes pass a gate (tests/gate.py): the test
# holds the run at each moment it looks at, so the run is still running then, whatever
# the machine's speed. retrain_end has no curve until its retraining at the end.
CONFIGURATIONS = [
    {"name": "single_phase", "budget_per_design": 1.0},
    {"name": "single_phase", "budget_per_design": 0.5},
    {"name": "retrain_end", "budget_per_design": 0.5},
    {"name": "retrain_every_new_best", "budget_per_design": 0.5},
]
LABELS = sorted(f"{c['name']} @ {c['budget_per_design']:g}" for c in CONFIGURATIONS)
TOTAL_STEPS = 20_000
# Episodes of the whole run (gym-rem 2D charges length + 1 steps per episode): the gate lets
# through fewer than half of them, so a held run cannot end.
EPISODES = len(CONFIGURATIONS) * len(TINY["seeds"]) * TOTAL_STEPS // (TINY["problem_params"]["length"] + 1)


def gated(name: str, gate: Gate, **changes) -> dict:
    """``spec(name, **changes)`` whose episodes pass ``gate``."""
    body = spec(name, problem="tests.gate:GatedRem2D", **changes)
    return {**body, "problem_params": {**body["problem_params"], "gate": str(gate.folder)}}


# The legend's entries: text, swatch colour (r, g, b) and how many points its curve has.
LEGEND = """() => [...document.querySelectorAll('#legend button')].map((entry) => [
  entry.textContent,
  getComputedStyle(entry.querySelector('.swatch')).backgroundColor.match(/\\d+/g).map(Number),
  Number(entry.dataset.points),
])"""

# How many pixels of the chart's canvas carry a colour (r, g, b), opaque.
PIXELS = """([r, g, b]) => {
  const canvas = document.querySelector('#chart canvas');
  const { data } = canvas.getContext('2d').getImageData(0, 0, canvas.width, canvas.height);
  let n = 0;
  for (let i = 0; i < data.length; i += 4) {
    if (Math.abs(data[i] - r) < 24 && Math.abs(data[i + 1] - g) < 24 && Math.abs(data[i + 2] - b) < 24 && data[i + 3] > 200) n++;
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


def record_failures(page) -> list[str]:
    """Every request of the page that failed or was answered with an error status."""
    failures: list[str] = []

    def failed(request) -> None:
        # the page closing an experiment's event stream once it stopped is not a failure
        if not (request.url.endswith("/events") and request.failure == "net::ERR_ABORTED"):
            failures.append(f"{request.url} {request.failure}")

    page.on("requestfailed", failed)
    page.on(
        "response",
        lambda response: failures.append(f"{response.url} {response.status}") if response.status >= 400 else None,
    )
    return failures


def figures_loaded(page) -> int:
    return page.evaluate(
        "() => [...document.querySelectorAll('#figures img')].filter((i) => i.complete && i.naturalWidth > 0).length"
    )


class HeldFigures:
    """The page's requests for the report's drawings, left unanswered until ``release()``: the
    test looks at the figures while they are being drawn."""

    def __init__(self, page) -> None:
        self.page = page
        self.held: list = []
        self.released = False
        page.route(re.compile(r"/figures/\w+\.png\?"), self._hold)

    def wait(self, count: int, timeout_s: float = 30) -> None:
        """Until the page has asked for ``count`` drawings (playwright hands a request to
        ``_hold`` while the test is in one of its calls, so this waits in one)."""
        deadline = time.monotonic() + timeout_s
        while len(self.held) < count:
            assert time.monotonic() < deadline, f"the page asked for {len(self.held)} drawings, not {count}"
            self.page.wait_for_timeout(50)

    def _hold(self, route) -> None:
        if self.released:
            route.continue_()
        else:
            self.held.append(route)

    def release(self) -> None:
        self.released = True
        for route in self.held:
            route.continue_()


def test_dashboard_shows_progress_curves_legend_figures_workers_and_rows_live_and_cancels(page, tmp_path):
    gate = Gate(tmp_path / "gate")
    server = Server(tmp_path / "data", "--workers", "2", ALLOW_MODULE_PLUGINS).start()
    try:
        failures = record_failures(page)
        figures = HeldFigures(page)
        page.goto(server.url + "/")
        page.wait_for_selector("#no-experiments", state="visible")
        page.wait_for_load_state("networkidle")
        assert failures == []  # nothing on the page 404s (the icon included)
        assert (
            server.submit(gated("watched", gate, total_steps=TOTAL_STEPS, strategies=CONFIGURATIONS)).status_code == 201
        )

        def hold_until(reached) -> None:
            gate.hold_until(
                reached, step=2, limit=EPISODES // 2, alive=lambda: server.status("watched")["status"] == "running"
            )

        def legend() -> list:
            return page.evaluate(LEGEND)

        def curves_drawn() -> bool:
            """Every configuration is in the legend, and those with a curve while running have a few points of it."""
            entries = legend()
            return [text for text, _, _ in entries] == LABELS and all(
                points >= 3 for text, _, points in entries if not text.startswith("retrain_end")
            )

        hold_until(curves_drawn)
        progress = page.locator('progress[data-id="watched"]')

        def used() -> int:
            return int(progress.get_attribute("value") or 0)

        first = wait_for(used, 30, "the progress bar to move")
        assert first <= int(progress.get_attribute("max"))
        hold_until(lambda: used() > first)  # the bar advances as the run does

        # One legend entry per configuration, each in its own colour, and nothing else of the
        # chart's series in the page: uPlot's legend (which listed each band's min and max) is
        # off, and a point follows the pointer on the mean lines only.
        entries = legend()
        assert [text for text, _, _ in entries] == LABELS
        assert len({tuple(colour) for _, colour, _ in entries}) == len(LABELS)
        assert page.locator(".u-legend, .u-series").count() == 0
        assert page.locator("#chart .u-cursor-pt").count() == len(LABELS)
        # Each entry's colour is its line's: with the other configurations hidden (a click on
        # their entries), the chart holds that colour and none of the others'.
        buttons = page.locator("#legend button")
        for k, (text, colour, points) in enumerate(entries):
            others = [i for i in range(len(entries)) if i != k]
            for i in others:
                buttons.nth(i).click()
            if text.startswith("retrain_end"):
                assert points == 0  # listed, with no curve yet
            else:
                wait_for(
                    lambda: page.evaluate(PIXELS, colour) > 10, 10, f"{text}'s line drawn in its legend entry's colour"
                )
            assert [page.evaluate(PIXELS, entries[i][1]) for i in others] == [0] * len(others), text
            for i in others:
                buttons.nth(i).click()
        assert buttons.evaluate_all("(all) => all.map((b) => b.getAttribute('aria-pressed'))") == ["true"] * len(LABELS)

        # While the figures are being drawn each shows a placeholder, never a broken image.
        figures.wait(4)
        assert page.locator("#figures .placeholder:visible").count() == 4
        assert page.locator("#figures img").count() == 0
        figures.release()
        wait_for(lambda: figures_loaded(page) == 4, 180, "the four figures to be shown")  # drawn by a child process
        assert page.locator("#figures .placeholder").count() == 0

        wait_for(
            lambda: page.locator("#workers tbody tr.worker").count() == 2, 30, "the two workers to be listed"
        )  # polled
        assert page.locator("#workers tbody tr.node").count() == 1  # actors grouped by their Ray node
        assert page.locator("#latest tbody tr").count() > 0
        assert (
            page.locator(".links a", has_text="parquet").first.get_attribute("href")
            == "/experiments/watched/evaluations.parquet"
        )
        page.screenshot(path=str(tmp_path / "dashboard.png"), full_page=True)
        assert (tmp_path / "dashboard.png").stat().st_size > 10_000
        with page.expect_response(lambda r: r.url.endswith("/watched/cancel")) as cancelled:
            page.locator('button.cancel[data-id="watched"]').click()  # the run is held: still running
        assert cancelled.value.ok
        gate.open()
        server.wait_status("watched", "cancelled", 60)
        assert failures == []
    finally:
        gate.open()
        server.stop()


def test_cancel_on_a_guarded_coordinator_asks_for_the_token_once_and_sends_it(page, tmp_path):
    token = "dashboard-token"
    gate = Gate(tmp_path / "gate")  # shut: the run waits at its first episodes until the test has cancelled it
    server = Server(tmp_path / "data", "--workers", "1", ALLOW_MODULE_PLUGINS, env={"COOPT_TOKEN": token}).start()
    try:
        prompts: list[str] = []
        page.on("dialog", lambda dialog: (prompts.append(dialog.message), dialog.accept(token)))
        failures = record_failures(page)
        page.goto(server.url + "/")
        page.wait_for_selector("#no-experiments", state="visible")
        assert server.submit(gated("guarded", gate), Authorization=f"Bearer {token}").status_code == 201
        button = page.locator('button.cancel[data-id="guarded"]')
        button.wait_for(timeout=60_000)

        def sends_the_token(request) -> bool:
            return (
                request.method == "POST"
                and request.url.endswith("/guarded/cancel")
                and (request.headers.get("authorization") == f"Bearer {token}")
            )

        with page.expect_response(lambda response: sends_the_token(response.request), timeout=30_000):
            button.click()
        gate.open()  # the cancel has been answered: the run cannot finish first
        server.wait_status("guarded", "cancelled", 60)
        assert len(prompts) == 1 and "COOPT_TOKEN" in prompts[0]
        assert page.evaluate("() => sessionStorage.getItem('coopt-token')") == token  # asked once per tab
        # the one refused request is the first, token-less cancel that led to the prompt
        assert [f for f in failures if not f.endswith("/guarded/cancel 401")] == []
    finally:
        gate.open()
        server.stop()


# The images of a section of the page that have loaded.
LOADED = """(selector) => [...document.querySelectorAll(selector)]
  .filter((image) => image.complete && image.naturalWidth > 0).map((image) => image.getAttribute('src'))"""


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A server holding a finished TINY experiment (gym-rem 2D, two configurations x two seeds)."""
    server = Server(tmp_path_factory.mktemp("designs") / "data", "--workers", "1").start()
    try:
        assert server.submit(spec("shown")).status_code == 201
        server.wait_status("shown", "finished", 300)
        yield server
    finally:
        server.stop()


def test_the_dashboard_plays_each_configurations_best_design_and_shows_a_clicked_rows_still(finished, page):
    failures = record_failures(page)
    page.goto(finished.url + "/")
    log = rows(finished.http.get("/experiments/shown/evaluations.parquet").content)
    expected = {
        f"/experiments/shown/designs/{r.run_id}/{r.design_id}.gif": (
            f"{configuration_label(r.strategy, r.budget_per_design)}: {r.run_id} design {r.design_id} ({r.phase})"
        )
        for r in best_designs(log).itertuples()
    }
    # each drawn by `coopt render` in a child process of the coordinator, the first time it is asked for
    wait_for(lambda: sorted(page.evaluate(LOADED, "#designs img")) == sorted(expected), 240, "the best designs")
    for figure in page.locator("#designs figure").all():
        caption = figure.locator("figcaption").text_content()
        assert caption.startswith(expected[figure.locator("img").get_attribute("src")]), caption

    row = page.locator("#latest tbody tr").nth(1)
    run_id, phase, design_id = (row.locator("td").nth(k).text_content() for k in range(3))
    row.click()
    still = f"/experiments/shown/designs/{run_id}/{design_id}.png?phase={phase}"
    wait_for(lambda: page.evaluate(LOADED, "#still img") == [still], 120, "the clicked row's still")
    assert f"{run_id} design {design_id} ({phase})" in page.locator("#still figcaption").text_content()
    assert failures == []


def test_a_design_is_drawn_once_as_coopt_render_draws_it_and_an_unknown_one_is_a_404_naming_it(finished):
    http = finished.http
    first = rows(http.get("/experiments/shown/evaluations.parquet").content).iloc[0]
    url = f"/experiments/shown/designs/{first.run_id}/{first.design_id}.gif"
    response = http.get(url, timeout=120)
    assert response.status_code == 200 and response.headers["content-type"] == "image/gif"
    with Image.open(io.BytesIO(response.content)) as gif:
        frames = [frame.convert("RGB") for frame in ImageSequence.Iterator(gif)]
    assert len(frames) == 51 and frames[0].size == (480, 320)  # 100 steps of 1/50 s at 25 fps, and the first
    drawn = finished.data / "shown" / "renders" / f"{first.run_id}-design{first.design_id}.gif"
    made = drawn.stat().st_mtime_ns
    assert http.get(url).content == response.content and drawn.stat().st_mtime_ns == made  # kept, not drawn again
    still = http.get(url.replace(".gif", ".png"), params={"phase": "search"}, timeout=120)
    assert still.status_code == 200 and still.headers["content-type"] == "image/png"
    with Image.open(io.BytesIO(still.content)) as image:
        assert image.size == (480, 320)

    runs = "single_phase-1-s1, single_phase-1-s2, retrain_every_new_best-0.5-s1, retrain_every_new_best-0.5-s2"
    for path, status, detail in [
        ("nope/0.gif", 404, f"run_id: no run 'nope' in experiment 'shown'; its runs: {runs}"),
        ("single_phase-1-s1/999.gif", 404, "design_id: no design 999 in run 'single_phase-1-s1'"),
        (
            "single_phase-1-s1/0.png?phase=retrain",
            404,
            "design_id: no design 0 with a retrain row in run 'single_phase-1-s1'",
        ),
        ("single_phase-1-s1/0.jpg", 422, "format: "),
        ("single_phase-1-s1/0.png?phase=later", 422, "phase: "),
    ]:
        refused = http.get(f"/experiments/shown/designs/{path}")
        assert refused.status_code == status and refused.json()["detail"].startswith(detail), refused.text
    assert http.get("/experiments/gone/designs/single_phase-1-s1/0.gif").json()["detail"] == "id: no experiment 'gone'"


def test_a_running_experiments_design_is_drawn_again_once_it_has_more_rows(finished, tmp_path):
    folder = tmp_path / "shown"  # as a running experiment's folder is: its store, no exported log yet
    shutil.copytree(
        finished.data / "shown", folder, ignore=shutil.ignore_patterns("*.lock", "evaluations.parquet", "renders")
    )
    record = ExperimentRecord("shown", folder, validate(spec("shown")), "running")
    pictures = DesignPictures()
    path = pictures.picture(record, "single_phase-1-s1", 0, None, "png")
    assert path == folder / "live" / "renders" / "single_phase-1-s1-design0.png"
    drawn = path.stat().st_mtime_ns
    assert pictures.picture(record, "single_phase-1-s1", 0, None, "png") == path and path.stat().st_mtime_ns == drawn
    with closing(sqlite3.connect(folder / "state.sqlite")) as conn, conn:  # the design gets a row more
        columns = [c for (_, c, *_) in conn.execute("PRAGMA table_info(evaluations)") if c not in ("seq", "task_id")]
        conn.execute(
            f"INSERT INTO evaluations (seq, task_id, {', '.join(columns)}) SELECT 1000000, task_id || '-again',"
            f" {', '.join(columns)} FROM evaluations WHERE run_id = 'single_phase-1-s1' AND design_id = 0"
        )
    assert pictures.picture(record, "single_phase-1-s1", 0, None, "png") == path and path.stat().st_mtime_ns > drawn
