"""The dashboard through HTTP in-process (real SQLite file, the tiny trained model): who may look, what
each page shows for the data in the database, filters from the URL, escaping, local assets only."""

from __future__ import annotations

import json
import re
import time
from datetime import UTC, datetime, timedelta
from html import unescape
from pathlib import Path
from urllib.parse import urlencode

import plotly
import pytest
from sqlalchemy import update

from app.auth import keys
from app.dashboard import auth, queries
from app.dashboard.filters import API_FILTERS, DashboardFilter
from app.db.models import Job, LearningSession, Outcome
from app.kg.service import graph_stats
from tests.app.dashboard.test_pages import notes

XSS = "</script><script>alert(1)</script>"
PAGES = ("/dashboard", "/dashboard/learning", "/dashboard/graph")
SAW_RULE = {"task_instance": "Grasp_Cross_Saw", "method": "rule"}
PLIER_EXPLICIT = {"task_instance": "Lift_Plier_1", "method": "explicit",
                  "parameters": {"gripper": "Parallel_Jaw_Gripper", "force": "Strong", "component": "Plier_Handle"}}


def run(api, body: dict, success: bool, reason: str | None = None, message: str = "", evidence: dict | None = None) -> int:
    """Submit a job, claim it and record its outcome as a worker would; returns the job id."""
    assert api.post("/v1/jobs", json=body, headers=api.key("client")).status_code == 201
    got = api.post("/v1/jobs/claim", json={"worker": "w1"}, headers=api.key("worker")).json()
    r = api.post(f"/v1/jobs/{got['job']['id']}/outcome", headers=api.key("worker"), json={
        "lease_token": got["lease_token"], "success": success, "failure_reason": reason, "message": message,
        "evidence": evidence or {}})
    assert r.status_code == 201, r.text
    return got["job"]["id"]


def chain(api, body: dict, *results: tuple[bool, str | None]) -> list[int]:
    """A method-irmkg job with as many retries as it takes, whose tries end as `results` ((success, failure
    reason), in order); the tries' job ids."""
    ids = [run(api, {**body, "method": "irmkg", "retries": len(results) - 1}, *results[0])]
    for success, reason in results[1:]:
        follow_up = api.get(f"/v1/jobs/{ids[-1]}", headers=api.key("client")).json()["retried_as"]
        got = api.post("/v1/jobs/claim", json={"worker": "w1"}, headers=api.key("worker")).json()
        assert got["job"]["id"] == follow_up  # a retry goes first
        r = api.post(f"/v1/jobs/{follow_up}/outcome", headers=api.key("worker"), json={
            "lease_token": got["lease_token"], "success": success, "failure_reason": reason})
        assert r.status_code == 201, r.text
        ids.append(follow_up)
    return ids


def command_path(html: str, command: str) -> str:
    """The API path and query of a page's copyable curl command."""
    return re.search(rf"<code id=\"{command}\">curl -s 'testserver(/v1/[^']*)'", unescape(html)).group(1)


@pytest.fixture
def history(api):
    """Saw/rule: 2 of 3 succeed (one failure's reason and message try a script injection); plier/explicit: 1 of 2."""
    run(api, SAW_RULE, True, evidence={"lift_height_m": 0.1234, "tilt_deg": 1.5, "peak_contact_force_N": {"Saw_Handle": 24.8},
                                       "setpoint": {"value": 25.0, "unit": "N"}, "torque_limit_Nm": 5})
    run(api, SAW_RULE, True)
    injected = run(api, SAW_RULE, False, "damage", XSS, {XSS: 1.0})
    with api.app.state.db.write() as session:  # a reason stored before reasons had to be from the vocabulary
        session.execute(update(Outcome).where(Outcome.job_id == injected).values(failure_reason=XSS))
    run(api, PLIER_EXPLICIT, True)
    run(api, PLIER_EXPLICIT, False, "slip", "slipped 3 cm")
    return api


def page(api, path: str, role: str = "client", **params):
    r = api.get(path, params=params, headers=api.key(role), follow_redirects=False)
    assert r.status_code == 200, r.text[:2000]
    return r.text


def figures(html: str) -> dict[str, dict]:
    """The figures a page embeds, by id, decoded as the browser's JSON.parse would."""
    found = re.findall(r'<script type="application/json" data-figure="fig-([\w-]+)">(.*?)</script>', html, re.DOTALL)
    return {name: json.loads(body) for name, body in found}


def bars(figure: dict) -> dict[str, dict[str, list[int]]]:
    """{trace name: {x: [successes, total]}} of a success-rate bar chart."""
    return {t["name"]: dict(zip(t["x"], t["customdata"], strict=True)) for t in figure["data"]}


# ------------------------------------------------------------------------------------------ access

def test_without_a_key_a_page_sends_the_browser_to_the_login_form_and_remembers_the_view(api):
    r = api.get("/dashboard?method=rule", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/dashboard/login?next=%2Fdashboard%3Fmethod%3Drule"
    form = api.get(r.headers["location"])
    assert form.status_code == 200 and 'name="api_key"' in form.text and 'value="/dashboard?method=rule"' in form.text


def test_a_client_key_logs_in_once_and_the_browser_keeps_only_a_signed_http_only_strict_cookie(api):
    r = api.post("/dashboard/login", data={"api_key": api.tokens["client"], "next": "/dashboard/graph?object_class=Plier"},
                 follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/dashboard/graph?object_class=Plier"
    cookie = r.headers["set-cookie"]
    assert cookie.startswith(f"{auth.COOKIE}=") and "HttpOnly" in cookie and "SameSite=strict" in cookie
    assert "Path=/dashboard" in cookie and f"Max-Age={auth.SESSION_S}" in cookie
    assert api.tokens["client"] not in cookie
    assert api.get("/dashboard/graph", follow_redirects=False).status_code == 200  # the client's jar sends it
    r = api.post("/dashboard/logout", follow_redirects=False)
    assert r.status_code == 303 and 'Max-Age=0' in r.headers["set-cookie"]
    assert api.get("/dashboard", follow_redirects=False).status_code == 303


def test_admin_keys_may_look_and_bearer_headers_work_for_scripts(api):
    page(api, "/dashboard", role="admin")
    page(api, "/dashboard", role="client")


def test_a_worker_key_is_refused_on_the_form_and_as_a_bearer(api):
    r = api.post("/dashboard/login", data={"api_key": api.tokens["worker"]}, follow_redirects=False)
    assert r.status_code == 403 and "worker key cannot open the dashboard" in r.text and "set-cookie" not in r.headers
    r = api.get("/dashboard", headers=api.key("worker"), follow_redirects=False)
    assert r.status_code == 403 and "worker key cannot open the dashboard" in r.text


def test_a_wrong_key_gets_the_form_again_with_401(api):
    r = api.post("/dashboard/login", data={"api_key": "irmkg_c_not-a-key"}, follow_redirects=False)
    assert r.status_code == 401 and "not valid" in r.text and "set-cookie" not in r.headers


def test_a_forged_expired_or_revoked_session_is_sent_back_to_the_login_form(api):
    secret = api.app.state.secret
    key_id = next(k["id"] for k in api.get("/v1/keys", headers=api.key("admin")).json()["items"] if k["role"] == "client")
    good = auth.session_cookie(secret, key_id)
    forged = auth.session_cookie(b"another secret", key_id)
    expired = auth.session_cookie(secret, key_id, now=datetime.now(UTC).timestamp() - auth.SESSION_S - 1)
    other = good.replace(f"{key_id}.", f"{key_id + 1}.", 1)
    for value in (forged, expired, other, "garbage"):
        api.cookies.set(auth.COOKIE, value)
        r = api.get("/dashboard", follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"].startswith("/dashboard/login"), value
        api.cookies.clear()
    api.cookies.set(auth.COOKIE, good)
    assert api.get("/dashboard", follow_redirects=False).status_code == 200
    keys.revoke(api.app.state.db, key_id)
    assert api.get("/dashboard", follow_redirects=False).status_code == 303


def test_signing_out_ends_the_keys_sessions_a_copied_cookie_too_and_a_new_sign_in_works(api):
    def sign_in() -> str:
        r = api.post("/dashboard/login", data={"api_key": api.tokens["client"]}, follow_redirects=False)
        assert r.status_code == 303
        return r.cookies[auth.COOKIE]

    copied = sign_in()  # e.g. lifted from another browser
    mine = sign_in()
    api.cookies.clear()
    api.cookies.set(auth.COOKIE, mine)
    assert api.get("/dashboard", follow_redirects=False).status_code == 200
    assert api.post("/dashboard/logout", follow_redirects=False).status_code == 303
    for cookie in (mine, copied):
        api.cookies.clear()
        api.cookies.set(auth.COOKIE, cookie)
        r = api.get("/dashboard", follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"].startswith("/dashboard/login")
    api.cookies.clear()
    time.sleep(0.01)
    api.cookies.set(auth.COOKIE, sign_in())
    assert api.get("/dashboard", follow_redirects=False).status_code == 200
    assert api.get("/dashboard", headers=api.key("admin"), follow_redirects=False).status_code == 200  # another key


def test_login_never_redirects_off_the_dashboard_and_refuses_forms_from_other_sites(api):
    for target in ("https://evil.example/dashboard", "//evil.example/dashboard", "/v1/keys", "/\\evil.example"):
        r = api.post("/dashboard/login", data={"api_key": api.tokens["client"], "next": target}, follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"] == "/dashboard", target
    r = api.post("/dashboard/login", data={"api_key": api.tokens["client"]}, headers={"Origin": "https://evil.example"},
                 follow_redirects=False)
    assert r.status_code == 403 and "set-cookie" not in r.headers


def test_a_login_form_stuffed_with_fields_is_a_400_not_a_crash(api):
    r = api.post("/dashboard/login", data={f"f{i}": "x" for i in range(50)} | {"api_key": api.tokens["client"]},
                 follow_redirects=False)
    assert r.status_code == 400 and "more fields" in r.text and "set-cookie" not in r.headers


def test_pages_forbid_framing_and_foreign_scripts_and_are_not_cached(api):
    r = api.get("/dashboard", headers=api.key("client"))
    assert "script-src 'self'" in r.headers["content-security-policy"] and "frame-ancestors 'none'" in r.headers["content-security-policy"]
    assert r.headers["cache-control"] == "no-store" and r.headers["x-content-type-options"] == "nosniff"


def test_the_pages_are_not_part_of_the_openapi_document(api):
    assert not [p for p in api.get("/openapi.json").json()["paths"] if p.startswith("/dashboard")]


# ------------------------------------------------------------------------------------------ assets

def test_plotly_js_is_served_from_the_installed_plotly_package(api):
    r = api.get("/dashboard/static/plotly.min.js")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/javascript")
    assert r.content == (Path(plotly.__file__).parent / "package_data" / "plotly.min.js").read_bytes()
    assert api.get("/dashboard/static/dashboard.js").status_code == 200
    assert api.get("/dashboard/static/..%2Fauth.py").status_code == 404


def test_no_page_references_anything_outside_the_service(history):
    for path, role in (*((p, "client") for p in PAGES), ("/dashboard/demonstrations", "admin")):
        html = page(history, path, role)
        assert not re.search(r"https?://|//[a-z0-9.-]+\.[a-z]{2,}", html, re.IGNORECASE), path
        links = re.findall(r'(?:src|href|action)="([^"]*)"', html)
        assert links and all(u.startswith("/dashboard") for u in links), (path, links)
    for asset in ("dashboard.js", "dashboard.css"):
        assert not re.search(r"https?://", history.get(f"/dashboard/static/{asset}").text)


# ------------------------------------------------------------------------------------------ escaping

def test_text_from_workers_is_escaped_in_html_and_inert_inside_the_embedded_json(history):
    html = page(history, "/dashboard")
    assert XSS not in html and "<script>alert" not in html
    assert "&lt;/script&gt;&lt;script&gt;alert(1)&lt;/script&gt;" in html  # the message and reason, shown as text
    failures = figures(html)["failures"]
    assert XSS in [reason for t in failures["data"] for reason in t["y"]]  # the JSON still holds the exact text


# ------------------------------------------------------------------------------------------ what pages show

def test_table4_shows_the_outcome_history_by_task_category_and_method(history):
    html = page(history, "/dashboard")
    assert bars(figures(html)["table4"]) == {"rule": {"Grasp": [2, 3], "Total": [2, 3]},
                                              "explicit": {"Lift": [1, 2], "Total": [1, 2]}}
    table = unescape(re.search(r'<table id="table4">.*?</table>', html, re.DOTALL).group(0))
    assert re.search(r"Grasp</td>\s*<td[^>]*>0\.667 \(2/3\)</td>\s*<td[^>]*>—</td>", table)
    assert re.search(r"Total</td>\s*<td[^>]*>0\.667 \(2/3\)</td>\s*<td[^>]*>0\.500 \(1/2\)</td>", table)


def test_every_outcome_panel_honours_the_filters_in_the_url(history):
    html = page(history, "/dashboard", method="explicit")
    figs = figures(html)
    assert bars(figs["table4"]) == {"explicit": {"Lift": [1, 2], "Total": [1, 2]}}
    assert [t["name"] for t in figs["timeline"]["data"]] == ["explicit"]
    assert bars(figs["versions"]) == {"explicit": {"no model": [1, 2]}}
    assert [(t["name"], t["y"], t["x"]) for t in figs["failures"]["data"]] == [("explicit", ["slip"], [1])]
    assert "Grasp_Cross_Saw" not in html and html.count('<tr data-job="') == 2
    assert 'option value="explicit" selected' in html
    by_class = page(history, "/dashboard", object_class="Saw", task_category="Grasp")
    assert bars(figures(by_class)["table4"]) == {"rule": {"Grasp": [2, 3], "Total": [2, 3]}}
    tomorrow = (datetime.now(UTC) + timedelta(days=1)).strftime("%Y-%m-%d")
    later = page(history, "/dashboard", since=tomorrow)
    assert "No outcomes match the filters yet." in later and "table4" not in figures(later)
    assert 'data-job="' not in later


def test_each_outcome_panel_names_every_filter_the_page_applies(history):
    html = page(history, "/dashboard")
    lines = re.findall(r'<p class="honours">filtered by (.*?)(?: · .*?)?</p>', html)
    assert len(lines) == html.count("<h2>") - 1  # every panel but the export command's
    applied = {"time range", "method", "task category", "object class", "model version", "failure reason",
               "task instance", "tag"}
    for line in lines:
        assert {re.sub(r" \(.*\)$", "", name) for name in line.split(", ")} == applied, line


def test_the_confidence_panel_bands_the_models_jobs_by_the_product_of_their_probabilities(history):
    # a known task (the tiny model's answer is sure) and a new object's task (folded in: less sure)
    sure = run(history, {"task_instance": "Grasp_Cross_Saw", "method": "irmkg"}, True)
    new_mug = {"task": "Grasp", "object": {"object_class": "Mug", "name": "Mug_Test", "components": [
        {"category": "Body", "material": "Ceramic"}, {"category": "Handle", "material": "Ceramic"}]}, "method": "irmkg"}
    unsure = [run(history, new_mug, ok, None if ok else "slip") for ok in (True, False)]
    product = {}
    for job in (sure, *unsure):
        probabilities = history.get(f"/v1/jobs/{job}", headers=history.key("client")).json()["parameters"]["probabilities"]
        product[job] = probabilities["gripper"] * probabilities["force"] * probabilities["component"]
    expected: dict[str, list[int]] = {}
    members: dict[str, list[float]] = {}
    for job, ok in ((sure, True), (unsure[0], True), (unsure[1], False)):
        band = queries.band_of(product[job])
        expected[band] = [expected.get(band, [0, 0])[0] + ok, expected.get(band, [0, 0])[1] + 1]
        members.setdefault(band, []).append(product[job])
    html = page(history, "/dashboard")
    assert bars(figures(html)["confidence"]) == {"irmkg": expected}  # the rule and explicit jobs have no probabilities
    table = unescape(re.search(r'<table id="confidence">.*?</table>', html, re.DOTALL).group(0))
    rows = re.findall(r"<tr><td>(.*?)</td><td[^>]*>(\d+)</td><td[^>]*>.*?</td><td[^>]*>([\d.]+)</td></tr>", table)
    assert {band: (int(n), float(mean)) for band, n, mean in rows} == {
        band: (len(ps), pytest.approx(sum(ps) / len(ps), abs=5e-4)) for band, ps in members.items()}
    assert "No outcomes of model-answered jobs" in page(history, "/dashboard", method="rule")
    assert [queries.band_of(p) for p in (0.0, 0.5, 0.89, 0.9, 0.995, 1.0)] == ["0–0.5", "0.5–0.7", "0.7–0.9", "0.9–0.99", "0.99–1", "0.99–1"]


def test_the_timeline_counts_each_outcome_in_the_utc_hour_it_was_recorded(api):
    at = [datetime(2026, 3, 1, 8, 59, 59, 900000, tzinfo=UTC), datetime(2026, 3, 1, 9, tzinfo=UTC),
          datetime(2026, 3, 1, 9, 30, tzinfo=UTC), datetime(2026, 3, 2, 23, 59, 59, tzinfo=UTC)]
    ids = [run(api, SAW_RULE, ok, None if ok else "slip") for ok in (True, False, True, True)]
    with api.app.state.db.write() as session:
        for job_id, moment in zip(ids, at, strict=True):
            session.execute(update(Outcome).where(Outcome.job_id == job_id).values(created_at=moment))
    hours = queries.hourly_outcomes(api.app.state.db, DashboardFilter())
    assert [(h.start, h.method, h.success, h.total) for h in hours] == [
        (datetime(2026, 3, 1, 8, tzinfo=UTC), "rule", 1, 1), (datetime(2026, 3, 1, 9, tzinfo=UTC), "rule", 1, 2),
        (datetime(2026, 3, 2, 23, tzinfo=UTC), "rule", 1, 1)]
    [trace] = figures(page(api, "/dashboard", since="2026-03-01T09:00"))["timeline"]["data"]  # the filter applies
    assert trace["x"] == ["2026-03-01T09:00:00+00:00", "2026-03-02T23:00:00+00:00"] and trace["customdata"] == [[1, 2], [1, 1]]


def test_the_database_bands_the_joint_probability_as_band_of_does_at_every_edge(api):
    edges = (0.0, 0.4999, 0.5, 0.7, 0.89, 0.9, 0.99, 0.995, 1.0)
    ids = [run(api, {"task_instance": "Grasp_Cross_Saw", "method": "irmkg"}, i % 2 == 0, None if i % 2 == 0 else "slip")
           for i in range(len(edges))]
    with api.app.state.db.write() as session:
        for job_id, p in zip(ids, edges, strict=True):
            session.execute(update(Job).where(Job.id == job_id).values(joint_probability=p))
    want: dict[str, list] = {}
    for i, p in enumerate(edges):
        t = want.setdefault(queries.band_of(p), [0, 0, []])
        t[0], t[1] = t[0] + (i % 2 == 0), t[1] + 1
        t[2].append(p)
    got = queries.confidence_bands(api.app.state.db, DashboardFilter())
    assert [b["band"] for b in got] == list(want)  # in the bands' order
    assert {b["band"]: (b["success"], b["total"], pytest.approx(b["mean_probability"])) for b in got} == \
        {band: (ok, n, sum(ps) / n) for band, (ok, n, ps) in want.items()}


def test_values_that_do_not_parse_are_ignored_with_a_note(history):
    html = page(history, "/dashboard", since="yesterday", method="magic", object_class="<b>")
    assert "since: &#39;yesterday&#39; is not a date or time" in html
    assert "method: &#39;magic&#39; is not one of irmkg, rule, explicit" in html and "&lt;b&gt;" in html
    assert bars(figures(html)["table4"])["rule"]["Total"] == [2, 3]  # nothing was filtered
    reversed_range = page(history, "/dashboard", since="2026-02-01", until="2026-01-01")
    assert "until is not after since" in reversed_range


def test_recent_jobs_show_their_parameters_and_evidence_with_units(history):
    html = unescape(page(history, "/dashboard"))
    row = re.search(r'<tr data-job="1">.*?</tr>', html, re.DOTALL).group(0)
    for text in ("Grasp_Cross_Saw", "rule", "Parallel_Jaw_Gripper", "Medium (25 N)", "Saw_Handle", "success",
                 "<dt>lift height</dt><dd>0.1234 m</dd>", "<dt>tilt</dt><dd>1.5°</dd>",
                 "<dt>peak contact force</dt><dd>Saw_Handle 24.8 N</dd>", "<dt>setpoint</dt><dd>25 N</dd>",
                 "<dt>torque limit</dt><dd>5 Nm</dd>"):
        assert text in row, text


def test_the_learning_page_shows_loss_curves_and_continual_metrics(api):
    with api.app.state.db.write() as s:
        s.add(LearningSession(kind="upload", status="succeeded", note="new pliers", triple_count=12, model_version=1,
                              loss_curve=[[10, 0.9], [20, 0.7], [30, 0.5]],
                              metrics={"rem": 0.97, "heldout_accuracy": 0.8125, "heldout_accuracy_parent": 0.75,
                                       "earlier_accuracy_after": 0.9, "activated": False,
                                       "not_activated_because": "forgets: REM 0.970 < 0.98"}))
    html = page(api, "/dashboard/learning")
    loss = figures(html)["loss"]["data"]
    session = next(t for t in loss if t["name"].endswith("(upload)"))
    assert session["x"] == [10, 20, 30] and session["y"] == [0.9, 0.7, 0.5]
    assert any(t["name"].startswith("initial training (v1)") for t in loss)  # the first model's own curve
    assert figures(html)["loss"]["layout"]["showlegend"] is True  # each run named, even a lone one
    row = unescape(re.search(r'<tr data-session="2">.*?</tr>', html, re.DOTALL).group(0))
    for text in ("upload", "succeeded", "0.970", "0.812", "0.750", "0.900", "forgets: REM 0.970 < 0.98"):
        assert text in row, text
    assert '<tr data-version="1">' in html and "(active)" in html
    earlier = page(api, "/dashboard/learning", until="2000-01-01")
    assert "No learning sessions in the time range." in earlier and "loss" not in figures(earlier)


def test_a_running_session_shows_how_long_it_has_left_at_its_pace(api):
    now = datetime.now(UTC)  # a quarter done after 100 s: 300 s to go
    with api.app.state.db.write() as s:
        s.add(LearningSession(kind="upload", status="running", note="", triple_count=9, progress=0.25,
                              started_at=now - timedelta(seconds=100), heartbeat_at=now))
    row = unescape(re.search(r'<tr data-session="2">.*?</tr>', page(api, "/dashboard/learning"), re.DOTALL).group(0))
    assert "running 25%" in row and "4 min left" in row  # 299.x s by the time the page is drawn


def test_the_graph_page_shows_tables_1_and_2_and_the_embeddings_of_the_chosen_entities(api):
    figs = figures(page(api, "/dashboard/graph"))
    counts = graph_stats(api.app.state.db)
    entities = figs["entities"]["data"][0]
    assert dict(zip(entities["x"], entities["y"], strict=True)) == {t: counts["entities"].get(t, 0) for t in entities["x"]}
    triples = figs["triples"]["data"][0]
    assert dict(zip(triples["x"], triples["y"], strict=True)) == counts["triples"]
    saw = figs["fig3-object"]["data"]
    assert saw[0]["text"] == ["Saw"] and sorted(saw[1]["text"]) == ["Cross_Saw", "Forest_Saw"]
    assert figs["fig3-task"]["data"][0]["text"] == ["Grasp_Cross_Saw"]
    plier = figures(page(api, "/dashboard/graph", object_class="Plier", task_category="Lift"))
    assert plier["fig3-object"]["data"][0]["text"] == ["Plier"]
    assert plier["fig3-task"]["data"][0]["text"][0].startswith("Lift_Plier")
    assert plier["fig3-task_category"]["data"][0]["text"] == ["Lift"]
    dims = figures(page(api, "/dashboard/graph", view="dimensions"))["fig3-object"]["data"]
    assert len(dims[0]["r"]) == 16 and dims[0]["name"].startswith("Saw ")  # one point per dimension (d = 16 here)
    window = page(api, "/dashboard/graph", since="2000-01-01")
    assert "added in the time range" in json.dumps(figures(window)["entities"])


def test_while_the_first_model_trains_the_pages_still_answer(api, monkeypatch):
    monkeypatch.setattr(api.app.state.models, "current", lambda: None)
    assert "No model version is active yet" in page(api, "/dashboard/graph")
    page(api, "/dashboard/learning")
    page(api, "/dashboard")
    page(api, "/dashboard/demonstrations", "admin")


def test_with_no_history_every_page_says_so_whichever_tries_it_counts(api):
    for tries in ("first", "every"):
        html = page(api, "/dashboard", tries=tries)
        assert html.count("No outcomes match the filters yet.") == 3 and 'id="panel-retries"' not in html
        assert "No outcomes of model-answered jobs" in html and "No failures match the filters." in html
        assert "No jobs match the filters." in html
        assert command_path(html, "export-command") == "/v1/outcomes/export" + ("?alternative=0" if tries == "first" else "")
    html = page(api, "/dashboard/demonstrations", "admin")
    assert "No demonstrations match the filters" in html and "No other successes match the filters." in html
    assert re.search(r'id="stat-demonstrations"><b>0</b>', html) and re.search(r'id="stat-triples"><b>0</b>', html)
    assert command_path(html, "fetch-command") == "/v1/demonstrations?format=tsv"


def test_a_retried_job_and_its_follow_up_say_so_in_the_jobs_table(api):
    first = run(api, {"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "retries": 1}, False, "slip")
    follow_up = api.get(f"/v1/jobs/{first}", headers=api.key("client")).json()["retried_as"]
    html = unescape(page(api, "/dashboard"))
    rows = {int(m.group(1)): m.group(0) for m in re.finditer(r'<tr data-job="(\d+)">.*?</tr>', html, re.DOTALL)}
    assert f"retried as job {follow_up}" in rows[first] and "retrying job" not in rows[first]
    assert f"alternative 1, retrying job {first}" in rows[follow_up] and "retried as" not in rows[follow_up]


def test_table4_counts_each_task_by_its_first_choice_and_the_retries_panel_what_they_recovered(api):
    assert 'id="panel-retries"' not in page(api, "/dashboard")  # no retries yet: no panel
    first = run(api, {"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "retries": 2}, False, "slip")
    second = api.get(f"/v1/jobs/{first}", headers=api.key("client")).json()["retried_as"]
    got = api.post("/v1/jobs/claim", json={"worker": "w1"}, headers=api.key("worker")).json()
    assert got["job"]["id"] == second
    api.post(f"/v1/jobs/{second}/outcome", headers=api.key("worker"),
             json={"lease_token": got["lease_token"], "success": True})
    run(api, {"task_instance": "Lift_Plier_1", "method": "irmkg", "retries": 2}, True)
    html = unescape(page(api, "/dashboard"))
    table4 = re.search(r'<table id="table4">.*?</table>', html, re.DOTALL).group(0)
    assert re.search(r'<tr class="total"><td>Total</td>\s*<td class="num" data-method="irmkg">0.500 \(1/2\)</td>', table4)
    retries = re.search(r'<table id="retries">.*?</table>', html, re.DOTALL).group(0)
    cells = lambda category: re.search(rf"<td>{category}</td>(.*?)</tr>", retries, re.DOTALL).group(1)  # noqa: E731
    assert re.findall(r'<td class="num">(.*?)</td>', cells("Grasp")) == ["0.000 (0/1)", "1.000 (1/1)", "2"]
    assert re.findall(r'<td class="num">(.*?)</td>', cells("Total")) == ["0.500 (1/2)", "1.000 (2/2)", "3"]
    assert re.search(r'id="stat-success" data-counts="first"><b>0.500 \(1/2\)</b>', html)  # as Table 4
    every = unescape(page(api, "/dashboard", tries="every"))
    assert re.search(r'id="stat-success" data-counts="every"><b>0.667 \(2/3\)</b>', every)
    assert re.findall(r'<td class="num">(.*?)</td>', re.search(  # the panel is the same whichever tries the rest count
        r"<td>Total</td>(.*?)</tr>", re.search(r'<table id="retries">.*?</table>', every, re.DOTALL).group(0),
        re.DOTALL).group(1)) == ["0.500 (1/2)", "1.000 (2/2)", "3"]
    assert 'id="panel-retries"' not in page(api, "/dashboard", method="rule")
    assert 'id="panel-retries"' in page(api, "/dashboard", method="irmkg")


def test_the_tries_filter_counts_the_first_choices_by_default_or_every_try_in_every_success_rate_panel(api):
    saw = chain(api, {"task_instance": "Grasp_Cross_Saw"}, (False, "slip"), (False, "damage"), (True, None))
    run(api, {"task_instance": "Lift_Plier_1", "method": "irmkg"}, True)
    rates = ("table4", "timeline", "versions", "confidence", "failures")
    for tries, (ok, n), reasons in (("first", (1, 2), {"slip": 1}), ("every", (2, 4), {"slip": 1, "damage": 1})):
        html = page(api, "/dashboard", **({"tries": tries} if tries != "first" else {}))
        figs = figures(html)
        assert bars(figs["table4"])["irmkg"]["Total"] == [ok, n]
        assert bars(figs["versions"]) == {"irmkg": {"v1": [ok, n]}}
        timeline = [c for t in figs["timeline"]["data"] for c in t["customdata"]]
        assert [sum(c[0] for c in timeline), sum(c[1] for c in timeline)] == [ok, n]
        assert sum(tally[1] for tally in bars(figs["confidence"])["irmkg"].values()) == n
        assert {r: x for t in figs["failures"]["data"] for r, x in zip(t["y"], t["x"], strict=True)} == reasons
        for panel in rates:  # each says which it counts
            section = re.search(rf'<section class="panel[^"]*" id="panel-{panel}">.*?</section>', html, re.DOTALL).group(0)
            assert f'data-counts="{tries}"' in section, panel
        assert html.count(f'data-counts="{tries}"') == len(rates) + 1  # and the success rate above them
        assert re.search(rf'id="stat-success" data-counts="{tries}"><b>{ok / n:.3f} \({ok}/{n}\)</b>', html)
        assert set(saw) <= {int(j) for j in re.findall(r'<tr data-job="(\d+)">', html)}  # the jobs table: every try
        export = command_path(html, "export-command")  # the CSV of the same outcomes
        assert ("alternative=0" in export) == (tries == "first")
        csv = api.get(export, headers=api.key("client"))
        assert csv.status_code == 200 and len(csv.text.strip().splitlines()) == 1 + n


def test_the_tries_filter_stays_in_the_links_and_a_value_it_does_not_know_is_noted(api):
    html = page(api, "/dashboard", tries="every", method="irmkg")
    assert 'href="/dashboard/learning?method=irmkg&amp;tries=every"' in html  # the navigation keeps the view
    assert '<option value="every" selected>every try</option>' in html
    presets = re.search(r'<span class="presets">.*?</span>', html, re.DOTALL).group(0)
    assert presets.count("tries=every") == 3
    assert "tries &#39;every&#39;: not used on this page" in page(api, "/dashboard/learning", tries="every")
    first = page(api, "/dashboard", tries="all")
    assert "tries: &#39;all&#39; is not one of first, every; the first choices are counted" in first
    assert '<option value="" selected>first choices</option>' in first
    assert 'data-counts="every"' not in page(api, "/dashboard", tries="first")  # said out loud, the default


def test_only_admin_keys_open_the_demonstrations_as_for_get_v1_demonstrations(api):
    r = api.get("/dashboard/demonstrations", headers=api.key("client"), follow_redirects=False)
    assert r.status_code == 403 and "a client key cannot open the demonstrations; use an admin key" in r.text
    assert 'value="/dashboard/demonstrations"' in r.text  # the form, to sign in with an admin key instead
    assert "/dashboard/demonstrations" not in page(api, "/dashboard")  # not in a client's navigation
    assert 'href="/dashboard/demonstrations"' in page(api, "/dashboard", "admin")
    r = api.get("/dashboard/demonstrations", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"].startswith("/dashboard/login")


def test_the_demonstrations_page_shows_the_apis_answer_with_the_try_each_job_was(api):
    nema34 = {"task": "Lift", "object": {"class": "Stepper_Motor", "name": "Stepper_Motor_NEMA34", "components": [
        {"category": "Body", "material": "Metal"}, {"category": "Head", "material": "Metal"}]}}
    tries = chain(api, nema34, (False, "slip"), (True, None))  # the first alternative did it
    held = {t["relation"]: t["tail"] for t in api.get("/v1/triples", params={"head": "Grasp_Stepper_Motor_NEMA17"},
                                                        headers=api.key("client")).json()["items"]}
    known = run(api, {"task_instance": "Grasp_Stepper_Motor_NEMA17", "method": "explicit", "parameters": {
        "gripper": held["Which_Gripper"], "force": held["Which_Force"], "component": held["Which_Component"]}}, True)
    want = api.get("/v1/demonstrations", headers=api.key("admin")).json()
    [demo] = want["demonstrations"]
    assert demo["jobs"] == [tries[1]]
    html = unescape(page(api, "/dashboard/demonstrations", "admin", tries="every"))
    row = re.search(rf'<tr data-task="{demo["task_instance"]}">.*?</tr>', html, re.DOTALL).group(0)
    for text in (demo["gripper"], demo["force"], demo["component"], "Lift · Stepper_Motor_NEMA34 (Stepper_Motor)",
                 f"job {tries[1]}: alternative 1, retrying job {tries[0]}", f'data-new="{demo["new_triples"]}"'):
        assert text in row, text
    assert re.search(rf'id="stat-triples"><b>{len(want["triples"])}</b>', html)
    confirmed = re.search(r'<tr data-task="Grasp_Stepper_Motor_NEMA17" data-confirmed="yes">.*?</tr>', html, re.DOTALL)
    assert f"job {known}: first choice" in confirmed.group(0) and "in the graph already" in confirmed.group(0)
    assert "tries &#39;every&#39;: not used on this page" in page(api, "/dashboard/demonstrations", "admin", tries="every")
    fetch = command_path(html, "fetch-command")  # every try counts there too, whatever the filter
    tsv = api.get(fetch, headers=api.key("admin"))
    assert tsv.status_code == 200 and tsv.text == api.get("/v1/demonstrations", params={"format": "tsv"},
                                                          headers=api.key("admin")).text
    grasps = page(api, "/dashboard/demonstrations", "admin", task_category="Grasp", failure_reason="slip")
    assert "No demonstrations match the filters" in grasps and 'data-task="Grasp_Stepper_Motor_NEMA17"' in grasps
    assert command_path(grasps, "fetch-command") == "/v1/demonstrations?task_category=Grasp&format=tsv"
    assert "failure_reason &#39;slip&#39;: not used on this page" in grasps


# ------------------------------------------------------------------------------------------ the tag filter

WO_A, WO_B = "WO-4711", "WO 47/12"  # work orders as an MES names them; the second is no name (a space, a slash)


@pytest.fixture
def work_orders(api):
    """WO-4711: a saw Grasp by irmkg whose first choice slips and whose retry succeeds, a saw Grasp by rule
    that succeeds, a job still queued; WO 47/12: a plier Lift by irmkg that damages, two by explicit parameters
    (one succeeds, one slips); an untagged saw Grasp by rule that damages. The job ids by tag (None: untagged)."""
    a = [*chain(api, {"task_instance": "Grasp_Cross_Saw", "tag": WO_A}, (False, "slip"), (True, None)),
         run(api, {**SAW_RULE, "tag": WO_A}, True)]
    b = [run(api, {"task_instance": "Lift_Plier_1", "method": "irmkg", "tag": WO_B}, False, "damage"),
         run(api, {**PLIER_EXPLICIT, "tag": WO_B}, True), run(api, {**PLIER_EXPLICIT, "tag": WO_B}, False, "slip")]
    untagged = [run(api, SAW_RULE, False, "damage")]
    queued = api.post("/v1/jobs", json={**SAW_RULE, "tag": WO_A}, headers=api.key("client"))
    assert queued.status_code == 201
    api.ids = {WO_A: [*a, queued.json()["id"]], WO_B: b, None: untagged}
    return api


@pytest.mark.parametrize(("tag", "table4", "rate", "versions", "failures", "retries", "queued"), [
    (WO_A, {"irmkg": {"Grasp": [0, 1], "Total": [0, 1]}, "rule": {"Grasp": [1, 1], "Total": [1, 1]}}, (1, 2),
     {"irmkg": {"v1": [0, 1]}, "rule": {"no model": [1, 1]}}, {("irmkg", "slip"): 1}, ["0.000 (0/1)", "1.000 (1/1)", "2"], 1),
    (WO_B, {"irmkg": {"Lift": [0, 1], "Total": [0, 1]}, "explicit": {"Lift": [1, 2], "Total": [1, 2]}}, (1, 3),
     {"irmkg": {"v1": [0, 1]}, "explicit": {"no model": [1, 2]}}, {("irmkg", "damage"): 1, ("explicit", "slip"): 1}, None, 0)])
def test_the_tag_in_the_url_shows_only_that_work_orders_counts_in_every_panel(work_orders, tag, table4, rate, versions,
                                                                             failures, retries, queued):
    api = work_orders
    html = page(api, "/dashboard", tag=tag)
    figs = figures(html)
    summary = api.get("/v1/outcomes/summary", params={"group_by": "method", "tag": tag, "alternative": 0},
                      headers=api.key("client")).json()
    assert bars(figs["table4"]) == table4
    assert {m: cells["Total"] for m, cells in table4.items()} == {
        g["key"]["method"]: [g["success"], g["total"]] for g in summary["groups"]}  # as the API counts the tag
    ok, n = rate
    assert re.search(rf'id="stat-success" data-counts="first"><b>{ok / n:.3f} \({ok}/{n}\)</b>', html)
    assert bars(figs["versions"]) == versions
    timeline = {t["name"]: [sum(c[0] for c in t["customdata"]), sum(c[1] for c in t["customdata"])]
                for t in figs["timeline"]["data"]}
    assert timeline == {m: cells["Total"] for m, cells in table4.items()}
    assert sum(tally[1] for tally in bars(figs["confidence"])["irmkg"].values()) == 1  # the first irmkg choice
    assert {(t["name"], r): x for t in figs["failures"]["data"] for r, x in zip(t["y"], t["x"], strict=True)} == failures
    if retries:
        rows = re.search(r'<table id="retries">.*?</table>', html, re.DOTALL).group(0)
        cells = re.search(r"<td>Grasp</td>(.*?)</tr>", rows, re.DOTALL).group(1)
        assert re.findall(r'<td class="num">(.*?)</td>', cells) == retries
    else:
        assert 'id="panel-retries"' not in html  # the other work order's retry is not this one's
    assert {int(j) for j in re.findall(r'<tr data-job="(\d+)">', html)} == set(api.ids[tag])  # every try, queued too
    assert re.search(rf'<b>{queued}</b><span>jobs queued</span>', html)
    assert f'name="tag" value="{tag}"' in html and notes(html) == []
    export = command_path(html, "export-command")
    assert export == f"/v1/outcomes/export?{urlencode({'tag': tag})}&alternative=0"
    assert len(api.get(export, headers=api.key("client")).text.strip().splitlines()) == 1 + n


def test_without_a_tag_every_work_order_counts_and_each_jobs_tag_links_to_its_view(work_orders):
    html = page(work_orders, "/dashboard")
    assert bars(figures(html)["table4"])["rule"] == {"Grasp": [1, 2], "Total": [1, 2]}  # WO-4711's and the untagged
    assert re.search(r'id="stat-success" data-counts="first"><b>0.333 \(2/6\)</b>', html)
    assert f'<option value="{WO_B}"><option value="{WO_A}">' in html  # the datalist of the known tags
    for tag in (WO_A, WO_B):
        link = f'tag <a href="/dashboard?{urlencode({"tag": tag})}" title="only this tag">{tag}</a>'
        assert html.count(link) == len(work_orders.ids[tag])
    unknown = page(work_orders, "/dashboard", tag="WO-9999", method="rule")
    assert notes(unknown) == ["tag: 'WO-9999' is not a tag of any job the graph or the job history knows; nothing matches"]
    assert "No outcomes match the filters yet." in unknown and 'data-job="' not in unknown
    assert 'name="tag" value="WO-9999"' in unknown  # the value stays in the form, to correct it
    learning = page(work_orders, "/dashboard/learning", tag=WO_A)
    assert notes(learning) == [f"tag {WO_A!r}: not used on this page; the outcomes page applies it"]
    assert 'href="/dashboard?tag=WO-4711"' in learning  # the navigation keeps it for the pages that use it


def test_the_work_orders_panel_lists_each_tag_newest_first_with_its_jobs_states_and_success_as_the_api_counts(work_orders):
    api = work_orders

    def rows(html: str) -> list[list[str]]:
        table = re.search(r'<table id="work-orders">.*?</table>', html, re.DOTALL).group(0)
        return [[re.sub(r"<[^>]+>", "", c).strip() for c in re.findall(r"<td[^>]*>(.*?)</td>", row, re.DOTALL)][:7]
                for row in re.findall(r'<tr data-tag=.*?</tr>', unescape(table), re.DOTALL)]

    for tries, field in (("first", {"alternative": 0}), ("every", {})):
        html = page(api, "/dashboard", **({"tries": tries} if tries == "every" else {}))
        by_tag = {g["key"]["tag"]: g for g in api.get("/v1/outcomes/summary", params={"group_by": "tag", **field},
                                                     headers=api.key("client")).json()["groups"]}
        rate = {tag: f"{by_tag[tag]['success'] / by_tag[tag]['total']:.3f} ({by_tag[tag]['success']}/{by_tag[tag]['total']})"
                for tag in (WO_A, WO_B)}
        assert rows(html) == [[WO_A, "4", "0 · 1 · 0", "3", "0", "0", rate[WO_A]],  # its queued job is the newest
                              [WO_B, "3", "0 · 0 · 0", "3", "0", "0", rate[WO_B]]]
        assert rate == ({WO_A: "0.500 (1/2)", WO_B: "0.333 (1/3)"} if tries == "first" else
                        {WO_A: "0.667 (2/3)", WO_B: "0.333 (1/3)"})
    link = f'<td class="tag" data-label="Tag"><a href="/dashboard?{urlencode({"tries": "every", "tag": WO_B})}"'
    assert link in unescape(html)  # to that tag's view, keeping the other filters
    only_rule = page(api, "/dashboard", method="rule")
    assert [r[:2] for r in rows(only_rule)] == [[WO_A, "2"]]  # the filters apply: WO 47/12 has no rule job
    assert 'id="panel-work-orders"' not in page(api, "/dashboard", method="rule", tag="WO-9999")


def test_the_form_offers_the_newest_tags_and_an_older_one_chosen_still_counts_as_known(work_orders, monkeypatch):
    monkeypatch.setattr(queries, "TAG_OPTIONS", 1)
    offered = re.compile(r'<datalist id="tag-options">(.*?)</datalist>')
    html = page(work_orders, "/dashboard")
    assert offered.search(html).group(1) == f'<option value="{WO_A}">'  # its queued job is the newest job
    older = page(work_orders, "/dashboard", tag=WO_B)
    assert offered.search(older).group(1) == f'<option value="{WO_B}"><option value="{WO_A}">'
    assert notes(older) == [] and bars(figures(older)["table4"])["explicit"]["Total"] == [1, 2]


def test_task_instances_of_described_objects_are_known_without_reading_every_one_the_history_holds(api, monkeypatch):
    """The graph's task instances and the newest of the jobs' (objects described on a job) count as known; an
    older one of the jobs too, once chosen, so no page says it matches nothing."""
    motor = {"class": "Stepper_Motor", "components": [{"category": "Body", "material": "Metal"}]}
    for name in ("Stepper_Motor_Line3_A", "Stepper_Motor_Line3_B"):  # A's job first
        run(api, {"task": "Lift", "object": {**motor, "name": name}, "method": "rule"}, True)
    monkeypatch.setattr(queries, "TASK_INSTANCE_OPTIONS", 1)
    known = set(queries.filter_options(api.app.state.db)["task_instance"])
    assert {"Lift_Stepper_Motor_Line3_B", "Grasp_Cross_Saw"} <= known and "Lift_Stepper_Motor_Line3_A" not in known
    assert notes(page(api, "/dashboard", task_instance="Lift_Stepper_Motor_Line3_A")) == []
    html = page(api, "/dashboard", task_instance="Lift_Stepper_Motor_Line3_C")
    assert notes(html) == ["task_instance: 'Lift_Stepper_Motor_Line3_C' is not a task instance the graph or the job "
                           "history knows; nothing matches"]


def test_a_tag_with_control_characters_is_dropped_with_a_note_and_the_rest_still_filters(work_orders):
    html = page(work_orders, "/dashboard", tag="WO-4711\r\nX: 1", method="rule")
    assert notes(html) == ["tag: 'WO-4711\\r\\nX: 1' holds a control character (a newline, a tab, …), so no job has it; ignored"]
    assert bars(figures(html)["table4"]) == {"rule": {"Grasp": [1, 2], "Total": [1, 2]}}  # every tag, rule only
    assert 'name="tag" value=""' in html


def test_the_demonstrations_page_and_its_command_take_the_tag_as_get_v1_demonstrations_does(work_orders):
    api = work_orders
    accepts = {p: {q["name"] for q in api.get("/openapi.json").json()["paths"][p]["get"]["parameters"]} for p in API_FILTERS}
    assert all(set(names) <= accepts[p] for p, names in API_FILTERS.items())  # each command's filters, as its route names them
    for tag, task in ((WO_A, "Grasp_Cross_Saw"), (WO_B, "Lift_Plier_1")):
        html = page(api, "/dashboard/demonstrations", "admin", tag=tag)
        want = api.get("/v1/demonstrations", params={"tag": tag}, headers=api.key("admin")).json()
        shown = set(re.findall(r'<tr data-task="([^"]+)"', html))
        assert shown == {d["task_instance"] for group in ("demonstrations", "confirmed", "unused") for d in want[group]} == {task}
        assert notes(html) == []
        fetch = command_path(html, "fetch-command")
        assert fetch == f"/v1/demonstrations?{urlencode({'tag': tag})}&format=tsv"
        assert api.get(fetch, headers=api.key("admin")).text == api.get(
            "/v1/demonstrations", params={"tag": tag, "format": "tsv"}, headers=api.key("admin")).text


def test_a_tag_is_text_in_the_form_the_list_the_links_and_the_command(api):
    run(api, {**SAW_RULE, "tag": XSS}, False, "slip")
    run(api, SAW_RULE, True)
    html = page(api, "/dashboard", tag=XSS)
    assert XSS not in html and "<script>alert" not in html
    escaped = "&lt;/script&gt;&lt;script&gt;alert(1)&lt;/script&gt;"
    assert f'name="tag" value="{escaped}"' in html and f'<option value="{escaped}">' in html
    assert f'title="only this tag">{escaped}</a>' in html
    assert f'href="/dashboard/learning?{urlencode({"tag": XSS})}"' in html  # URL-encoded in links
    assert command_path(html, "export-command") == f"/v1/outcomes/export?{urlencode({'tag': XSS})}&alternative=0"
    assert bars(figures(html)["table4"]) == {"rule": {"Grasp": [0, 1], "Total": [0, 1]}}  # the tag filters, as text
