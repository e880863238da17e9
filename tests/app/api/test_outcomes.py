"""What a worker's outcome may say, through the HTTP API: the failure-reason vocabulary, finite evidence,
a replay under the same lease that says something else, and outcomes of tasks never tried kept out of the
success rates."""

from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path

import pytest
from sqlalchemy import update

from app.db.models import Outcome
from app.jobs.outcomes import FAILURE_REASONS, NOT_RUN
from tests import pg

JOB = {"task_instance": "Grasp_Cross_Saw", "method": "explicit",
       "parameters": {"gripper": "Parallel_Jaw_Gripper", "force": "Strong", "component": "Saw_Handle"}}
SIM_WORKER = Path(__file__).resolve().parents[3] / "sim_worker"


def lease(api, body=None) -> tuple[int, str]:
    assert api.post("/v1/jobs", json=body or JOB, headers=api.key("client")).status_code == 201
    got = api.post("/v1/jobs/claim", json={"worker": "w1"}, headers=api.key("worker")).json()
    return got["job"]["id"], got["lease_token"]


def post(api, job_id: int, token: str, **outcome):
    return api.post(f"/v1/jobs/{job_id}/outcome", json={"lease_token": token, **outcome}, headers=api.key("worker"))


def post_raw(api, job_id: int, token: str, text: str):
    """A body as a worker's JSON encoder may write it, NaN and Infinity included."""
    return api.post(f"/v1/jobs/{job_id}/outcome", content=text.replace("TOKEN", token).encode(),
                    headers={**api.key("worker"), "Content-Type": "application/json"})


def refused(r, status: int, code: str) -> list[str]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == "application/problem+json" and r.json()["code"] == code
    return r.json()["errors"]


def nothing_recorded(api, job_id: int) -> None:
    job = api.get(f"/v1/jobs/{job_id}", headers=api.key("client")).json()
    assert job["state"] == "leased" and job["outcome"] is None
    assert api.get("/v1/outcomes", headers=api.key("client")).json()["total"] == 0


@pytest.mark.parametrize(("outcome", "named"), [
    ({"success": True, "failure_reason": "banana", "evidence": {"lift_height": "lots"}}, "failure_reason"),
    ({"success": True, "failure_reason": "slip"}, "failure_reason"),
    ({"success": False, "failure_reason": "banana"}, "'banana'"),
    ({"success": False}, "failure_reason: required"),
    ({"success": True, "evidence": {"lift_height_m": "lots"}}, "evidence.lift_height_m"),
    ({"success": True, "evidence": {"peak_contact_force_N": {"Saw_Handle": "high"}}}, "evidence.peak_contact_force_N.Saw_Handle"),
    ({"success": True, "evidence": {"a": {"b": {"c": {"d": 1}}}}}, "nested deeper"),
])
def test_an_outcome_that_does_not_fit_the_vocabulary_or_evidence_rules_is_refused_naming_it(api, outcome, named):
    job_id, token = lease(api)
    errors = refused(post(api, job_id, token, **outcome), 422, "invalid_outcome")
    assert any(named in e for e in errors), errors
    nothing_recorded(api, job_id)
    assert post(api, job_id, token, success=True).status_code == 201  # the lease still holds


@pytest.mark.parametrize("number", ["NaN", "Infinity", "-Infinity"])
def test_evidence_that_is_not_a_finite_number_is_refused(api, number):
    job_id, token = lease(api)
    r = post_raw(api, job_id, token, '{"lease_token": "TOKEN", "success": true, "evidence": {"tilt_deg": %s}}' % number)
    assert any("evidence.tilt_deg" in e and "finite" in e for e in refused(r, 422, "invalid_outcome"))
    r = post_raw(api, job_id, token, '{"lease_token": "TOKEN", "success": true, "evidence": {"note": [1, %s]}}' % number)
    assert any("evidence.note[1]" in e for e in refused(r, 422, "invalid_outcome"))
    nothing_recorded(api, job_id)


def test_what_the_simulator_writes_is_accepted(api):
    job_id, token = lease(api)
    evidence = {"component": "Saw_Handle", "finger_force_N": 35.0, "lift_height_m": 0.0012, "slip_m": 0.03, "tilt_deg": -1.5,
                "seal": None, "peak_contact_force_N": {"Saw_Handle": 35.2, "Saw_Blade": 0.0}, "steps": 1200,
                "sim_time_s": 2.4, "setpoint": {"value": 35.0, "unit": "N"}, "real_time_factor": 22.1}
    r = post(api, job_id, token, success=False, failure_reason="slip", message="slipped", evidence=evidence)
    assert r.status_code == 201, r.text
    assert r.json()["evidence"] == evidence and r.json()["failure_reason"] == "slip"


def test_every_failure_reason_the_sim_worker_reports_is_in_the_services_vocabulary():
    source = "\n".join(p.read_text() for p in SIM_WORKER.rglob("*.py"))
    reported = set(re.findall(r'Result\(False, "([a-z_]+)"', source))
    drop = re.search(r"def _drop_reason.*?\n\n", source, re.DOTALL).group(0)
    reported |= set(re.findall(r'"([a-z_]+)"', drop)) - {"cup", "driver"}  # tool kinds, not reasons
    assert {"slip", "no_seal", "suction_lost", "wrong_tool", "object_not_in_cell", "damage"} <= reported
    assert reported <= set(FAILURE_REASONS), reported - set(FAILURE_REASONS)


def test_a_different_outcome_under_the_same_lease_is_a_conflict_and_the_same_one_a_replay(api):
    job_id, token = lease(api)
    outcome = {"success": False, "failure_reason": "slip", "message": "slid 3 cm", "evidence": {"slip_m": 0.03}}
    first = post(api, job_id, token, **outcome)
    assert first.status_code == 201
    same = post(api, job_id, token, **outcome)
    assert same.status_code == 200 and same.json() == first.json()
    for change in ({"success": True, "failure_reason": None}, {"failure_reason": "damage"}, {"message": "other"},
                   {"evidence": {"slip_m": 0.04}}, {"worker": "someone-else"}):
        errors = refused(post(api, job_id, token, **{**outcome, **change}), 409, "outcome_conflict")
        assert {e.split(":")[0] for e in errors} == set(change), errors  # names what differs
    assert api.get(f"/v1/jobs/{job_id}", headers=api.key("client")).json()["outcome"] == first.json()
    assert api.get("/v1/outcomes", headers=api.key("client")).json()["total"] == 1


def summary(api, **params) -> dict:
    r = api.get("/v1/outcomes/summary", params=params, headers=api.key("client"))
    assert r.status_code == 200, r.text
    return r.json()


def test_outcomes_of_tasks_never_tried_are_counted_apart_from_the_success_rates(api):
    for reason in (None, "slip", "object_not_in_cell", "simulator_error"):
        job_id, token = lease(api)
        assert post(api, job_id, token, success=reason is None, failure_reason=reason).status_code == 201
    assert set(NOT_RUN) == {"object_not_in_cell", "simulator_error", "unknown_task"}
    assert summary(api)["overall"] == {"success": 1, "total": 2, "rate": 0.5, "not_run": 2}
    by_reason = summary(api, group_by="failure_reason")["groups"]
    assert [(g["key"]["failure_reason"], g["total"], g["not_run"], g["rate"]) for g in by_reason] == [
        (None, 1, 0, 1.0), ("object_not_in_cell", 0, 1, None), ("simulator_error", 0, 1, None), ("slip", 1, 0, 0.0)]
    [group] = summary(api, group_by="task_category,method")["groups"]
    assert (group["success"], group["total"], group["rate"], group["not_run"]) == (1, 2, 0.5, 2)
    html = api.get("/dashboard", headers=api.key("client")).text
    assert "0.500 (1/2)" in html  # Table 4 on the dashboard reads the same tallies
    figures = re.findall(r'<script type="application/json" data-figure="fig-failures">(.*?)</script>', html, re.DOTALL)
    assert [t["y"] for t in json.loads(figures[0])["data"]] == [["slip"]]
    [timeline] = re.findall(r'<script type="application/json" data-figure="fig-timeline">(.*?)</script>', html, re.DOTALL)
    [trace] = json.loads(timeline)["data"]  # the success over time counts the tried tasks only, as the rates do
    assert [tuple(c) for c in trace["customdata"]] == [(1, 2)] and trace["y"] == [50.0]


def test_outcomes_filter_by_task_instance(api):
    for task_instance, ok in (("Grasp_Cross_Saw", True), ("Lift_Plier_1", False), ("Lift_Plier_1", True)):
        job_id, token = lease(api, {**JOB, "task_instance": task_instance,
                                    "parameters": {**JOB["parameters"], "component": "Plier_Handle"}
                                    if task_instance == "Lift_Plier_1" else JOB["parameters"]})
        assert post(api, job_id, token, success=ok, failure_reason=None if ok else "slip").status_code == 201
    listed = api.get("/v1/outcomes", params={"task_instance": "Lift_Plier_1"}, headers=api.key("client")).json()
    assert listed["total"] == 2
    assert summary(api, task_instance="Lift_Plier_1")["overall"] == {"success": 1, "total": 2, "rate": 0.5, "not_run": 0}
    assert summary(api, task_instance="Lift_Nothing_1")["overall"]["total"] == 0


def test_a_task_on_an_object_the_cell_does_not_stock_is_not_a_failure_of_the_method(api):
    described = {"task": "Lift", "method": "rule", "object": {"class": "Screwdriver", "name": "Never_Seen_Driver", "components": [
        {"category": "Handle", "material": "Plastic", "component_class": "Screwdriver_Handle"},
        {"category": "Head", "material": "Metal", "component_class": "Screwdriver_Head"}]}}
    job_id, token = lease(api, described)
    r = post(api, job_id, token, success=False, failure_reason="object_not_in_cell",
             message="the simulated cell has no object 'Never_Seen_Driver'")
    assert r.status_code == 201
    assert summary(api, method="rule")["overall"] == {"success": 0, "total": 0, "rate": None, "not_run": 1}


@pytest.mark.skipif(bool(pg.SERVER), reason="PostgreSQL's JSON type never held NaN; older versions stored it only in SQLite")
def test_the_export_writes_no_nan_even_for_outcomes_stored_before_it_was_refused(api):
    job_id, token = lease(api)
    assert post(api, job_id, token, success=True, evidence={"tilt_deg": 1.5, "peak_contact_force_N": {"Saw_Handle": 2.0}}).status_code == 201
    with api.app.state.db.write() as session:  # as an older version stored it
        session.execute(update(Outcome).where(Outcome.job_id == job_id).values(evidence={
            "tilt_deg": float("nan"), "lift_height_m": float("inf"), "peak_contact_force_N": {"Saw_Handle": float("nan")}}))
    r = api.get("/v1/outcomes/export", params={"format": "csv"}, headers=api.key("client"))
    [row] = list(csv.DictReader(io.StringIO(r.text, newline="")))
    assert (row["tilt_deg"], row["lift_height_m"], row["peak_force_N"]) == ("", "", "")
    assert not re.search(r"\b(nan|inf|infinity)\b", r.text, re.IGNORECASE)
    assert json.loads(row["evidence_json"]) == {"tilt_deg": None, "lift_height_m": None,
                                                "peak_contact_force_N": {"Saw_Handle": None}}


@pytest.mark.parametrize(("path", "parameter", "wrong", "right", "detail"), [
    ("/v1/outcomes", "task_category", "lift", "Lift", "'lift' is not a task category (did you mean Lift?)"),
    ("/v1/outcomes/summary", "failure_reason", "slipped", "slip", "'slipped' is not a failure reason (did you mean slip?)"),
    ("/v1/outcomes/export", "task_category", "Fly", "Pour", "'Fly' is not a task category (allowed: Grasp, Lift, Open, "
                                                            "Pour, Push, Pull, Rotate, Squeeze, Screw)"),
    ("/v1/jobs", "task_category", "grasp", "Grasp", "'grasp' is not a task category (did you mean Grasp?)"),
])
def test_a_filter_over_a_closed_vocabulary_names_the_value_meant_rather_than_answering_an_empty_page(
        api, path, parameter, wrong, right, detail):
    r = api.get(path, params={parameter: wrong}, headers=api.key("client"))
    assert r.status_code == 422 and r.json()["code"] == "invalid_request" and r.json()["detail"] == detail, r.text
    assert api.get(path, params={parameter: right}, headers=api.key("client")).status_code == 200


def test_the_demonstrations_filter_takes_a_task_category_too(api):
    r = api.get("/v1/demonstrations", params={"task_category": "pour"}, headers=api.key("admin"))
    assert r.status_code == 422 and "did you mean Pour?" in r.json()["detail"]
