"""The dashboard in a real browser: headless Chromium from the distribution's packages,
driven by Playwright, against a real ``socm serve`` on the paper model."""

from __future__ import annotations

import io
import json
import os
import shutil
import signal
import subprocess
import sys
import tarfile
import threading
import time
import urllib.request
from pathlib import Path

import httpx
import numpy as np
import pytest
from playwright.sync_api import sync_playwright
from service_helpers import PAPER_ROBOTS, Server

import socm
from socm.io.generate import generate_scenario

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync"]
SHOTS = Path(os.environ.get("SOCM_SCREENSHOTS", "")) if os.environ.get("SOCM_SCREENSHOTS") \
    else None


def quote(name: str) -> str:
    return name.replace("#", "%23")


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None:
        if os.environ.get("CI") or os.environ.get("SOCM_CI"):
            pytest.fail("Chromium is not installed; .ci/run installs it")
        pytest.skip("Chromium is not installed (CI installs it)")
    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS)
        yield chromium
        chromium.close()


@pytest.fixture
def served(tmp_path, paper_file):
    server = Server(paper_file, f"sqlite:///{tmp_path / 'fleet.db'}", tmp_path).start()
    http = httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {server.token}"})
    for name in PAPER_ROBOTS:
        assert http.put(f"/robots/{quote(name)}/state", json={"status": "idle"}).status_code == 200
    yield server, http
    http.close()
    server.kill()


class Page:
    """A signed-in tab, with the console's errors collected."""

    def __init__(self, browser, server, token: str | None = None, **context):
        self.context = browser.new_context(viewport={"width": 1400, "height": 1000}, **context)
        self.page = self.context.new_page()
        self.errors: list[str] = []
        self.page.on("console", lambda m: m.type == "error" and self.errors.append(m.text))
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.goto(server.url + "/")
        self.page.fill("#token", token or server.token)
        self.page.click("#sign-in button[type=submit]")
        self.page.wait_for_selector("#map .unit")
        self.page.wait_for_selector("#connection[data-state=live]")

    def wait(self, selector: str, timeout: float = 1.0) -> float:
        """Seconds until ``selector`` is on the page (fails after ``timeout``)."""
        start = time.monotonic()
        self.page.wait_for_selector(selector, timeout=timeout * 1000)
        return time.monotonic() - start

    def shot(self, name: str, full_page: bool = True) -> None:
        if SHOTS is not None:  # SOCM_SCREENSHOTS=docs/dashboard: the README's pictures
            SHOTS.mkdir(parents=True, exist_ok=True)
            self.page.screenshot(path=SHOTS / f"{name}.png", full_page=full_page)

    def close(self) -> None:
        self.context.close()


@pytest.fixture
def tab(browser, served):
    server, _ = served
    page = Page(browser, server)
    yield page
    page.close()


def subprocess_token(server, role: str) -> str:
    """A token made as an operator would, with ``socm token create``."""
    done = subprocess.run([sys.executable, "-m", "socm", "token", "create", "--db", server.db,
                           "--role", role], capture_output=True, text=True, check=True,
                          cwd=server.cwd)
    return done.stdout.strip().splitlines()[-1]


def test_the_page_draws_the_8x8_map_with_10_labels_and_3_domains(tab):
    page = tab.page
    assert page.locator("#map .unit").count() == 64
    labels = page.locator("#map .task-label").all_text_contents()
    assert sorted(labels) == sorted(["Door", "PU", "PD", "Fire-D", "Stairs", "R-S", "PTR",
                                     "PTW", "Float", "Fire-ex"])
    assert sorted(page.locator("#map .domain").evaluate_all(
        "gs => gs.map(g => g.dataset.robot)")) == list(PAPER_ROBOTS)
    owners = set(page.locator("#map .unit").evaluate_all("us => us.map(u => u.dataset.robot)"))
    assert owners == set(PAPER_ROBOTS)
    assert page.locator("#robots tbody tr").count() == 3
    assert "admin" in page.inner_text("#whoami")
    assert page.inner_text("#planner") == "planner: ranked"
    tab.shot("dashboard-signed-in")
    assert tab.errors == []


def test_the_page_says_which_planner_runs_and_follows_a_change(tab, served):
    _, http = served
    page = tab.page
    assert page.inner_text("#planner") == "planner: ranked"
    assert http.put("/planner", json={"planner": "socm"}).json()["planner"] == "socm"
    assert tab.wait("#planner:text-is('planner: socm')") < 1.0
    assert http.put("/planner", json={"planner": "ranked"}).status_code == 200
    tab.wait("#planner:text-is('planner: ranked')")
    assert tab.errors == []


def test_door_submitted_from_the_page_shows_dispatched_to_robot_2_within_1_s(tab):
    page = tab.page
    page.select_option("#ask-kind", "task")
    page.fill("#ask-text", "Door")
    page.click("#ask button[type=submit]")
    page.wait_for_selector("#ranking")
    page.click("#dispatch")
    seconds = tab.wait("#tasks tr[data-task='task-1']:has(td:text-is('Robot #2'))"
                       ":has(td:text-is('dispatched'))")
    assert seconds < 1.0
    assert "Robot #2" in page.inner_text("#dispatched")
    assert page.inner_text("#robots tr[data-robot='Robot #2'] td:nth-child(4)") == "task-1"
    page.click("#tasks tr[data-task='task-1'] button:text-is('Details')")
    page.wait_for_selector("#task-detail li >> nth=1")
    history = page.locator("#task-detail li").all_inner_texts()
    assert "submitted" in history[0] and "dispatched (Robot #2)" in history[1]
    assert page.inner_text("#robots tr[data-robot='Robot #2'] td:nth-child(2)") == "working"
    assert tab.errors == []


def test_a_viewer_may_look_not_act_and_the_map_redraws_for_a_new_robot(browser, served):
    server, http = served
    viewer = http.post("/tasks", json={"task": "Door"})  # something to (not) cancel
    assert viewer.status_code == 201
    token = subprocess_token(server, "viewer")
    tab = Page(browser, server, token=token)
    try:
        page = tab.page
        assert "viewer" in page.inner_text("#whoami")
        assert page.is_disabled("#tasks tr[data-task='task-1'] button:text-is('Cancel')")
        page.select_option("#ask-kind", "task")
        page.fill("#ask-text", "Stairs")
        page.click("#ask button[type=submit]")
        page.wait_for_selector("#ranking")
        assert page.is_disabled("#dispatch")  # asking is a viewer's; dispatching is not
        r = http.post("/robots", json={"name": "Robot #4", "capabilities": ["Fast", "Aquatic"]})
        assert r.status_code == 201
        page.wait_for_selector("#legend :text('Robot #4')", timeout=2000)
        assert page.locator("#robots tbody tr").count() == 4
        assert tab.errors == []
    finally:
        tab.close()


def test_a_robot_set_offline_through_the_api_turns_offline_and_its_task_moves(tab, served):
    _, http = served
    page = tab.page
    assert http.post("/tasks", json={"task": "Door"}).json()["assigned_to"] == ["Robot #2"]
    tab.wait("#tasks tr[data-task='task-1']:has(td:text-is('Robot #2'))")
    start = time.monotonic()
    http.put("/robots/Robot %232/state", json={"status": "offline"})
    page.wait_for_selector("#robots tr.status-offline[data-robot='Robot #2']", timeout=1000)
    page.wait_for_selector("#tasks tr[data-task='task-1']:not(:has(td:text-is('Robot #2')))",
                           timeout=1000)
    assert time.monotonic() - start < 1.0
    row = page.inner_text("#tasks tr[data-task='task-1']")
    assert "Robot #1" in row or "Robot #3" in row or "queued" in row
    tab.shot("dashboard-robot-offline")
    assert tab.errors == []


def test_asking_the_cue_fast_aquatic_highlights_a_unit_and_lists_a_ranking(tab):
    page = tab.page
    page.select_option("#ask-kind", "cue")
    page.fill("#ask-text", "Fast, Aquatic")
    page.click("#ask button[type=submit]")
    page.wait_for_selector("#map .unit.bmu")
    assert page.locator("#map .unit.bmu").count() == 1
    robots = page.locator("#ranking tbody tr td:first-child").all_inner_texts()
    assert sorted(robots) == list(PAPER_ROBOTS) and robots[0] == "Robot #3"
    assert "Float" in page.inner_text("#answer")  # the likeliest completion
    tab.shot("dashboard-cue")
    assert tab.errors == []


def test_after_a_restart_the_page_reconnects_and_shows_what_happened_meanwhile(tab, served):
    server, http = served
    page, token = tab.page, server.token
    http.post("/tasks", json={"task": "Door"})
    tab.wait("#tasks tr[data-task='task-1']")
    http.close()
    server.kill(signal.SIGTERM)
    page.wait_for_selector("#connection[data-state=disconnected]", timeout=5000)
    server.start()
    with httpx.Client(base_url=server.url,
                      headers={"Authorization": f"Bearer {token}"}) as again:
        assert again.post("/tasks", json={"symbol": "Stairs"}).status_code == 201
    page.wait_for_selector("#connection[data-state=live]", timeout=10_000)
    tab.wait("#tasks tr[data-task='task-2']:has(td:text-is('dispatched'))", timeout=5)
    assert page.locator("#tasks tr[data-task='task-1']").count() == 1  # nothing twice
    assert [e for e in tab.errors if "WebSocket" not in e and "ERR_CONNECTION" not in e] == []


def _axe_source(cache: Path) -> str:
    """axe-core from the npm registry (the package's own tarball), cached."""
    path = cache / "axe.min.js"
    if not path.exists():
        with urllib.request.urlopen("https://registry.npmjs.org/axe-core/latest",
                                    timeout=30) as r:
            tarball = json.load(r)["dist"]["tarball"]
        with urllib.request.urlopen(tarball, timeout=60) as r:
            data = r.read()
        with tarfile.open(fileobj=io.BytesIO(data)) as tar:
            path.write_bytes(tar.extractfile("package/axe.min.js").read())
    return path.read_text()


def test_axe_finds_no_serious_or_critical_violations(browser, served, tmp_path_factory):
    server, _ = served
    axe = _axe_source(tmp_path_factory.getbasetemp())
    tab = Page(browser, server, bypass_csp=True)  # axe comes in as an inline script
    try:
        page = tab.page
        page.select_option("#ask-kind", "cue")
        page.fill("#ask-text", "Fast, Aquatic")
        page.click("#ask button[type=submit]")
        page.wait_for_selector("#ranking")
        page.add_script_tag(content=axe)
        result = page.evaluate("axe.run(document, {resultTypes: ['violations']})")
        bad = [(v["id"], v["impact"], len(v["nodes"])) for v in result["violations"]
               if v["impact"] in ("serious", "critical")]
        assert bad == []
        # every control has a label a keyboard user hears
        unlabeled = page.evaluate("""[...document.querySelectorAll('input, select, button')]
            .filter(e => !e.labels?.length && !e.getAttribute('aria-label')
                         && !e.textContent.trim()).map(e => e.id)""")
        assert unlabeled == []
    finally:
        tab.close()


def test_a_large_fleet_stays_live_and_responsive(browser, tmp_path):
    """1,000 robots, 5,000 tasks, 100 events/s: event-to-screen p95 < 250 ms, measured
    in the page (event time to the screen update that shows it)."""
    scn = generate_scenario(40, 20, 1000, seed=0)
    model = tmp_path / "big.npz"
    socm.SOCM(random_state=0).fit(scn).save(model)
    # robots are set idle once, long before the load: without a long timeout they would
    # all go stale halfway through it (a thousand events at once, not 100 a second)
    server = Server(model, f"sqlite:///{tmp_path / 'fleet.db'}", tmp_path,
                    "--heartbeat-timeout", "3600").start()
    names = [r.name for r in scn.robots]
    try:
        with httpx.Client(base_url=server.url,
                          headers={"Authorization": f"Bearer {server.token}"}) as http:
            for name in names:
                http.put(f"/robots/{quote(name)}/state", json={"status": "idle"})
            for i in range(5000):
                http.post("/tasks", json={"task": scn.tasks[i % len(scn.tasks)].id})
            tab = Page(browser, server)
            page = tab.page
            assert page.locator("#robots tbody tr").count() == 1000
            assert page.inner_text("#task-count") == "(5000)"
            time.sleep(1)  # the first drawing of 1,000 robots and 5,000 tasks settles
            page.evaluate("socm.latencies.length = 0; socm.frameGaps.length = 0")
            stop = threading.Event()

            def events_at_100_per_second():
                rng = np.random.default_rng(0)
                start, k = time.monotonic(), 0
                while not stop.is_set():
                    battery = round(float(rng.uniform(0.2, 1.0)), 3)
                    http.put(f"/robots/{quote(names[k % 1000])}/state",
                             json={"status": "idle", "battery": battery})
                    k += 1
                    time.sleep(max(0.0, start + k / 100 - time.monotonic()))

            sender = threading.Thread(target=events_at_100_per_second)
            sender.start()
            time.sleep(8)
            latencies = page.evaluate("socm.latencies.slice()")
            gaps = page.evaluate("socm.frameGaps.slice()")
            # and under the same load, the page still answers a click at once
            page.select_option("#task-filter", "queued")
            page.wait_for_selector("#tasks tbody tr td.status-queued", timeout=2000)
            stop.set()
            sender.join()
            tab.shot("dashboard-1000-robots", full_page=False)
            tab.close()
        assert len(latencies) >= 600
        assert np.percentile(latencies, 95) < 250, np.percentile(latencies, [50, 95, 99])
        assert np.percentile(gaps, 95) < 100  # frames keep coming: the page is responsive
    finally:
        server.kill()
