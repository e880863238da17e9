"""A real `irmkg serve` on loopback with a seeded outcome history, driven by a real headless Chromium
(Debian's /usr/bin/chromium) through Playwright. Without Chromium or Playwright the tests skip, except
under CI=true, where they fail: CI must run them."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.e2e.conftest import Service

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]
ARTIFACTS = Path(__file__).with_name("artifacts")
VIEWPORTS = {"laptop": {"width": 1366, "height": 768}, "tablet": {"width": 768, "height": 1024}}
XSS = "</script><script>alert(1)</script>"
WORK_ORDERS = ("WO-4711", "WO 47/12")  # tags as an MES writes them: the second holds a space and a slash
MOTOR = {"task": "Lift", "object": {"class": "Stepper_Motor", "name": "Stepper_Motor_NEMA23_76", "components": [
    {"category": "Body", "material": "Metal", "component_class": "Stepper_Motor_Body"},
    {"category": "Head", "material": "Metal", "component_class": "Motor_Shaft"}]}}

NEMA34_LIFT = {"task": "Lift", "object": {"class": "Stepper_Motor", "name": "Stepper_Motor_NEMA34", "components": [
    {"category": "Body", "material": "Metal"}, {"category": "Head", "material": "Metal"}]}}


def _unavailable(reason: str) -> None:
    if os.environ.get("CI") == "true":
        pytest.fail(f"browser tests must run in CI: {reason}", pytrace=False)
    pytest.skip(reason)


@pytest.fixture(scope="session")
def playwright_api():
    if not CHROMIUM.exists():
        _unavailable(f"{CHROMIUM} is missing (Debian: apt-get install chromium; `make test` does it as root)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("Playwright for Python is not installed (pip install -e '.[test]')")
    with sync_playwright() as p:
        yield p


@pytest.fixture(scope="session")
def browser(playwright_api):
    browser = playwright_api.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
    yield browser
    browser.close()


class Dashboard:
    """The running service, its keys and what the seeded history holds."""

    def __init__(self, service: Service, keys: dict[str, str], chain: list[int]) -> None:
        self.service, self.url, self.keys = service, service.url, keys
        self.chain = chain  # the jobs of the chain of retries, first try first

    def api(self, path: str, role: str = "client", **params) -> dict:
        r = httpx.get(self.url + path, params=params, headers={"Authorization": f"Bearer {self.keys[role]}"}, timeout=30)
        r.raise_for_status()
        return r.json()


def wait_completed(http: httpx.Client, headers: dict, ids: list[int], timeout: float = 180) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        states = [http.get(f"/v1/jobs/{i}", headers=headers).json()["state"] for i in ids]
        if all(s in ("completed", "dead") for s in states):
            return
        time.sleep(0.3)
    raise AssertionError(f"jobs not finished: {states}")


@pytest.fixture(scope="session")
def dashboard(tmp_path_factory, playwright_api) -> Dashboard:
    """`irmkg serve --no-trainer --no-worker`, then an outcome history: three rule jobs on the saw whose
    outcomes are written through the worker API (two of work order WO-4711; the third's tag and one failure's
    message try a script injection), a rule Rotate of work order "WO 47/12" written the same way, a chain
    of retries on a NEMA 34 Lift written the same way (the first choice slips, the first alternative lifts),
    and irmkg, rule and explicit jobs that a real sim worker runs in MuJoCo."""
    service = Service(tmp_path_factory.mktemp("browser"))
    service.start("serve", "--no-trainer", "--no-worker", "--port", str(service.port))
    try:
        service.wait_ready()
        keys = {role: service.cli("keys", "create", "--role", role).stdout.strip() for role in ("client", "admin", "worker")}
        client, worker = ({"Authorization": f"Bearer {keys[r]}"} for r in ("client", "worker"))
        with httpx.Client(base_url=service.url, timeout=60) as http:
            def record(success: bool, reason, message: str = "", evidence: dict | None = None) -> int:
                """The next job's outcome, as a worker writes it; the job's id."""
                got = http.post("/v1/jobs/claim", json={"worker": "browser-test"}, headers=worker).json()
                r = http.post(f"/v1/jobs/{got['job']['id']}/outcome", headers=worker, json={
                    "lease_token": got["lease_token"], "success": success, "failure_reason": reason, "message": message,
                    "evidence": evidence or {}})
                assert r.status_code == 201, r.text
                return got["job"]["id"]

            def write(task_instance: str, tag: str, success: bool, reason, message: str, evidence: dict) -> None:
                r = http.post("/v1/jobs", json={"task_instance": task_instance, "method": "rule", "tag": tag}, headers=client)
                assert r.status_code == 201, r.text
                record(success, reason, message, evidence)

            for tag, success, reason, message in [(WORK_ORDERS[0], True, None, "lifted cleanly"),
                                                  (WORK_ORDERS[0], False, "slip", "slipped out"), (XSS, False, "damage", XSS)]:
                write("Grasp_Cross_Saw", tag, success, reason, message, {
                    "lift_height_m": 0.12 if success else 0.01, "tilt_deg": 1.5,
                    "peak_contact_force_N": {"Saw_Handle": 24.8, XSS: 0.0}})
            # a worker's evidence as the simulator writes it for a Rotate, with long component names in it
            write("Rotate_Flathead_Screwdriver", WORK_ORDERS[1], True, None, "rotated 45°", {
                "finger_force_N": 25.0, "component": "Screwdriver_Handle_Wood", "turn_deg": 45.1,
                "displacement_m": 0.0006, "peak_contact_force_N": {"Screwdriver_Handle_Wood": 26.33, "Screwdriver_Head": 0.0},
                "sim_time_s": 5.005, "steps": 5005, "wall_time_s": 0.227, "real_time_factor": 22.1,
                "setpoint": {"value": 25.0, "unit": "N"}})
            # a chain of retries: the model's first choice for a NEMA 34 Lift slips, its first alternative lifts it
            r = http.post("/v1/jobs", json={**NEMA34_LIFT, "method": "irmkg", "retries": 1}, headers=client)
            assert r.status_code == 201, r.text
            chain = [record(False, "slip", "slipped 2 cm"), record(True, None, "lifted cleanly")]
            simulated = [{"task_instance": "Lift_Plier_1", "method": "irmkg"}, {"task_instance": "Lift_Plier_1", "method": "rule"},
                         {**MOTOR, "method": "irmkg"}, {**MOTOR, "method": "rule"},
                         *({**MOTOR, "method": "explicit", "parameters": {
                             "gripper": "Parallel_Jaw_Gripper", "force": force, "component": "Stepper_Motor_Body"}}
                           for force in ("Weak", "Strong"))]
            r = http.post("/v1/jobs:batch", json={"items": simulated}, headers=client)
            assert r.status_code == 200 and r.json()["accepted"] == len(simulated), r.text
            env = {**service.env, "IRMKG_SIM_API_KEY": keys["worker"]}
            service.procs.append(subprocess.Popen([sys.executable, "-m", "sim_worker", "work", "--server", service.url],
                                                  env=env, stdout=service.log, stderr=subprocess.STDOUT))
            wait_completed(http, client, [i["job"]["id"] for i in r.json()["items"]])
        yield Dashboard(service, keys, chain)
    finally:
        service.stop()


class Watch:
    """Everything a page did wrong: console errors, uncaught exceptions, failed or 4xx/5xx requests,
    requests that left the service, dialogs (an injected alert would open one).

    A request Chromium cancels itself (net::ERR_ABORTED) is not a failure: it aborts a page's in-flight
    requests, the favicon above all, when the page navigates away. A failing service shows as a status
    (the response hook) or as another net:: error (refused, reset, empty response)."""

    def __init__(self, page, origin: str) -> None:
        self.problems: list[str] = []
        page.on("console", lambda m: m.type == "error" and self.problems.append(f"console: {m.text}"))
        page.on("pageerror", lambda e: self.problems.append(f"page error: {e}"))
        page.on("requestfailed", lambda r: r.failure == "net::ERR_ABORTED"
                or self.problems.append(f"failed: {r.url} {r.failure}"))
        page.on("response", lambda r: r.status >= 400 and self.problems.append(f"HTTP {r.status}: {r.url}"))
        page.on("request", lambda r: r.url.startswith(origin) or r.url.startswith("data:")
                or self.problems.append(f"left the service: {r.url}"))
        page.on("dialog", lambda d: (self.problems.append(f"dialog: {d.message}"), d.dismiss()))


@pytest.fixture
def context(browser):
    """A fresh browser context (no cookies, no storage) per test, laptop-sized."""
    ctx = browser.new_context(viewport=VIEWPORTS["laptop"])
    yield ctx
    ctx.close()


def login(page, dashboard: Dashboard, role: str = "client", path: str = "/dashboard") -> None:
    page.goto(dashboard.url + path)
    page.fill("input[name=api_key]", dashboard.keys[role])
    page.click("button[type=submit]")
    page.wait_for_load_state("load")


def draw(page) -> None:
    """Wait until plotly drew every figure the page embeds."""
    page.wait_for_function("""() => {
        const wanted = document.querySelectorAll('script[data-figure]').length;
        return typeof Plotly !== 'undefined' && document.querySelectorAll('.js-plotly-plot .main-svg').length >= wanted
            && document.querySelectorAll('.js-plotly-plot').length === wanted;
    }""", timeout=30_000)


def screenshot(page, name: str) -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path), full_page=True)
    return path
