"""The outcomes page through HTTP in-process (real SQLite file, the tiny trained model): the model-version and
failure-reason filters from the URL, and a note for every filter value that is unknown or not used."""

from __future__ import annotations

import json
import re
from html import unescape

import pytest

from tests.app.api.conftest import api, service_dir  # noqa: F401 - the in-process service fixtures

SAW = "Grasp_Cross_Saw"


def run(client, body: dict, success: bool, reason: str | None = None) -> int:
    """Submit a job, claim it and record its outcome as a worker would; returns the job id."""
    assert client.post("/v1/jobs", json=body, headers=client.key("client")).status_code == 201
    got = client.post("/v1/jobs/claim", json={"worker": "w1"}, headers=client.key("worker")).json()
    r = client.post(f"/v1/jobs/{got['job']['id']}/outcome", headers=client.key("worker"), json={
        "lease_token": got["lease_token"], "success": success, "failure_reason": reason, "message": reason or "ok",
        "evidence": {}})
    assert r.status_code == 201, r.text
    return got["job"]["id"]


@pytest.fixture
def history(api):  # noqa: F811
    """Saw Grasp by irmkg (model v1): a success and a slip; by rule: a slip and a damage."""
    run(api, {"task_instance": SAW, "method": "irmkg"}, True)
    run(api, {"task_instance": SAW, "method": "irmkg"}, False, "slip")
    run(api, {"task_instance": SAW, "method": "rule"}, False, "slip")
    run(api, {"task_instance": SAW, "method": "rule"}, False, "damage")
    return api


def page(client, path: str = "/dashboard", **params) -> str:
    r = client.get(path, params=params, headers=client.key("client"))
    assert r.status_code == 200, r.text[:2000]
    return r.text


def table4(html: str) -> dict[str, dict[str, list[int]]]:
    body = re.search(r'<script type="application/json" data-figure="fig-table4">(.*?)</script>', html, re.DOTALL)
    return {t["name"]: dict(zip(t["x"], t["customdata"], strict=True)) for t in json.loads(body.group(1))["data"]}


def notes(html: str) -> list[str]:
    box = re.search(r'<div class="notes" role="status">(.*?)</div>\n', html, re.DOTALL)
    return [unescape(n) for n in re.findall(r"<div>(.*?)</div>", box.group(1))] if box else []


def jobs(html: str) -> int:
    return html.count('<tr data-job="')


def test_the_failure_reason_in_the_url_filters_every_panel_like_the_summary_api(history):
    html = page(history, failure_reason="slip")
    api_view = history.get("/v1/outcomes/summary", params={"group_by": "method", "failure_reason": "slip"},
                           headers=history.key("client")).json()
    assert {m: cells["Total"] for m, cells in table4(html).items()} == \
        {g["key"]["method"]: [g["success"], g["total"]] for g in api_view["groups"]} == {"irmkg": [0, 1], "rule": [0, 1]}
    assert jobs(html) == 2 and notes(html) == []
    assert '<option value="slip" selected>slip</option>' in html


def test_the_model_version_in_the_url_filters_to_the_outcomes_of_that_versions_answers(history):
    for value in ("1", "v1"):  # as the API takes it, and as the charts label it
        html = page(history, model_version=value)
        assert table4(html) == {"irmkg": {"Grasp": [1, 2], "Total": [1, 2]}} and jobs(html) == 2
        assert '<option value="1" selected>v1</option>' in html and notes(html) == []
    unknown = page(history, model_version="7")
    assert "No outcomes match the filters yet." in unknown
    assert notes(unknown) == ["model_version: '7' is not a model version the graph or the job history knows; nothing matches"]


@pytest.mark.parametrize(("field", "value", "what"), [
    ("object_class", "Nope", "an object class"), ("task_category", "Fly", "a task category"),
    ("failure_reason", "melted", "a failure reason of any outcome")])
def test_an_unknown_value_keeps_filtering_shows_itself_in_the_form_and_says_nothing_matches(history, field, value, what):
    html = page(history, **{field: value})
    assert notes(html) == [f"{field}: {value!r} is not {what} the graph or the job history knows; nothing matches"]
    assert f'<option value="{value}" selected>{value} (unknown)</option>' in html  # not "all"
    assert "No outcomes match the filters yet." in html and jobs(html) == 0


def test_the_task_instance_in_the_url_filters_every_panel_like_the_outcomes_api(history):
    run(history, {"task_instance": "Lift_Plier_1", "method": "rule"}, True)
    html = page(history, task_instance="Lift_Plier_1")
    api_view = history.get("/v1/outcomes/summary", params={"group_by": "method", "task_instance": "Lift_Plier_1"},
                           headers=history.key("client")).json()
    assert {m: cells["Total"] for m, cells in table4(html).items()} == \
        {g["key"]["method"]: [g["success"], g["total"]] for g in api_view["groups"]} == {"rule": [1, 1]}
    assert jobs(html) == 1 and notes(html) == []
    assert 'name="task_instance" value="Lift_Plier_1"' in html
    all_jobs = page(history, method="irmkg")  # each job's task instance links to its own view, other filters kept
    assert f'<a href="/dashboard?method=irmkg&amp;task_instance={SAW}"' in all_jobs
    assert table4(page(history, task_instance=SAW)) == {"irmkg": {"Grasp": [1, 2], "Total": [1, 2]},
                                                          "rule": {"Grasp": [0, 2], "Total": [0, 2]}}
    unknown = page(history, task_instance="Lift_Unicorn_1")
    assert notes(unknown) == ["task_instance: 'Lift_Unicorn_1' is not a task instance the graph or the job history "
                              "knows; nothing matches"]
    assert 'value="Lift_Unicorn_1"' in unknown and "No outcomes match the filters yet." in unknown and jobs(unknown) == 0
    graph = page(history, "/dashboard/graph", task_instance=SAW)
    assert notes(graph) == [f"task_instance {SAW!r}: not used on this page; the outcomes page applies it"]


def test_a_value_that_does_not_parse_or_that_the_page_does_not_use_is_noted(history):
    html = page(history, model_version="latest", failure_reason="slip")
    assert notes(html) == ["model_version: 'latest' is not a model version (1, 2, … or v1, v2, …); ignored"]
    assert table4(html)["rule"]["Total"] == [0, 1]  # the rest of the filter still applies
    learning = page(history, "/dashboard/learning", failure_reason="slip", method="rule")
    assert notes(learning) == ["method 'rule', failure_reason 'slip': not used on this page; the outcomes page applies it"]
