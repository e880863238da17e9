"""CSV export of the outcome history: RFC 4180 that round-trips through csv.reader, units in the column
names, the same filters as listing, and cells a spreadsheet would run as formulas defused."""

from __future__ import annotations

import csv
import io

from app.jobs.export import COLUMNS, safe_cell

JOB = {"task_instance": "Grasp_Cross_Saw", "method": "explicit",
       "parameters": {"gripper": "Parallel_Jaw_Gripper", "force": "Strong", "component": "Saw_Handle"}}
EVIDENCE = {"lift_height_m": 0.1234, "tilt_deg": -1.5, "peak_contact_force_N": {"Saw_Handle": 35.2, "Saw_Blade": 0.0},
            "sim_time_s": 2.4, "steps": 1200, "seal": None}


def run_job(api, *, tag: str, success: bool, message: str, failure_reason=None, evidence=None) -> int:
    job_id = api.post("/v1/jobs", json={**JOB, "tag": tag}, headers=api.key("client")).json()["id"]
    lease = api.post("/v1/jobs/claim", json={"worker": "w"}, headers=api.key("worker")).json()
    r = api.post(f"/v1/jobs/{job_id}/outcome", headers=api.key("worker"), json={
        "lease_token": lease["lease_token"], "success": success, "failure_reason": failure_reason, "message": message,
        "evidence": evidence or {}})
    assert r.status_code == 201
    return job_id


def export(api, **params) -> list[dict]:
    r = api.get("/v1/outcomes/export", params={"format": "csv", **params}, headers=api.key("client"))
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert "attachment" in r.headers["content-disposition"]
    rows = list(csv.reader(io.StringIO(r.text, newline="")))
    assert tuple(rows[0]) == COLUMNS
    return [dict(zip(rows[0], row, strict=True)) for row in rows[1:]]


def test_the_export_round_trips_with_units_and_quoting(api):
    message = 'held, "firmly"\nthen lifted'
    job_id = run_job(api, tag="line-4", success=True, message=message, evidence=EVIDENCE)
    [row] = export(api)
    assert row["job_id"] == str(job_id) and row["task_instance"] == "Grasp_Cross_Saw" and row["success"] == "true"
    assert row["message"] == message  # comma, quotes and a line break survive
    assert (row["gripper"], row["force_level"], row["setpoint_N"], row["setpoint_MPa"]) == (
        "Parallel_Jaw_Gripper", "Strong", "35.0", "")
    assert (row["lift_height_m"], row["tilt_deg"], row["sim_time_s"], row["steps"]) == ("0.1234", "-1.5", "2.4", "1200")
    assert (row["peak_force_N"], row["peak_force_component"]) == ("35.2", "Saw_Handle")
    assert row["recorded_at_utc"].endswith("Z") and '"lift_height_m":0.1234' in row["evidence_json"]
    assert {"lift_height_m", "peak_force_N", "sim_time_s", "setpoint_Nm", "torque_limit_Nm"} <= set(COLUMNS)


def test_cells_that_would_run_as_formulas_are_defused(api):
    run_job(api, tag="=HYPERLINK(\"http://x\")", success=False, failure_reason="no_seal",
            message="+cmd|' /C calc'!A0", evidence={"seal": "-leak"})
    [row] = export(api)
    assert row["tag"] == "'=HYPERLINK(\"http://x\")"  # a failure reason is from the vocabulary, never a formula
    assert row["message"] == "'+cmd|' /C calc'!A0" and row["seal"] == "'-leak"
    assert [safe_cell(v) for v in ("=1", "+1", "-1", "@x", "\tx", "ok", -1.5, 0, None, True)] == [
        "'=1", "'+1", "'-1", "'@x", "'\tx", "ok", -1.5, 0, "", "true"]


def test_the_export_takes_the_listing_filters(api):
    run_job(api, tag="a", success=True, message="ok")
    run_job(api, tag="b", success=False, failure_reason="slip", message="slipped")
    run_job(api, tag="b", success=True, message="ok")
    assert [r["tag"] for r in export(api)] == ["a", "b", "b"]  # oldest first
    assert [r["failure_reason"] for r in export(api, success="false")] == ["slip"]
    assert len(export(api, tag="b")) == 2
    bad = api.get("/v1/outcomes/export", params={"format": "xlsx"}, headers=api.key("client"))
    assert bad.status_code == 422
    assert api.get("/v1/outcomes/export").status_code == 401


def test_a_filter_number_the_database_cannot_hold_is_refused_before_the_stream_starts(api):
    """Found by the fuzz test: past 64 bits the database driver fails inside the streamed body, which the
    client saw as a broken chunked response."""
    for params in ({"model_version": 2**63}, {"alternative": 2**63}):
        for path in ("/v1/outcomes/export", "/v1/outcomes", "/v1/outcomes/summary"):
            r = api.get(path, params=params, headers=api.key("client"))
            assert r.status_code == 422 and next(iter(params)) in r.text, (path, r.text)
