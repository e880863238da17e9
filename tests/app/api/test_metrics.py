"""/metrics through the HTTP API: the scrape parses with the Prometheus client's parser and holds the
request, prediction, job, outcome, session and model families with the values the requests produced."""

from __future__ import annotations

import json
import logging

from fastapi.testclient import TestClient
from prometheus_client.parser import text_string_to_metric_families

from app.api.app import create_app
from app.config import get_settings
from app.kg.triples_io import SourcedTriple
from app.sessions import service as sessions

MOTOR = {"class": "Stepper_Motor", "name": "Stepper_Motor_Q", "components": [
    {"category": "Body", "material": "Metal", "component_class": "Stepper_Motor_Body"},
    {"category": "Head", "material": "Metal", "component_class": "Motor_Shaft"}]}


def scrape(api) -> dict:
    r = api.get("/metrics")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain")
    return {f.name: f for f in text_string_to_metric_families(r.text)}


def value(family, name: str, **labels) -> float:
    found = [s.value for s in family.samples if s.name == name and all(s.labels.get(k) == v for k, v in labels.items())]
    assert len(found) == 1, (name, labels, family.samples)
    return found[0]


def test_a_scrape_parses_and_counts_what_happened(api):
    client = api.key("client")
    assert api.post("/v1/predictions", json={"task_instance": "Grasp_Cross_Saw"}, headers=client).status_code == 200
    assert api.post("/v1/predictions", json={"task": "Lift", "object": MOTOR}, headers=client).status_code == 200
    batch = {"items": [{"task_instance": "Grasp_Cross_Saw"}, {"task_instance": "Lift_Plier_1"}, {"task_instance": "Nope_1"}]}
    assert api.post("/v1/predictions:batch", json=batch, headers=client).status_code == 200
    job = {"task_instance": "Grasp_Cross_Saw", "method": "rule"}
    ids = [api.post("/v1/jobs", json=job, headers=client).json()["id"] for _ in range(2)]
    lease = api.post("/v1/jobs/claim", json={"worker": "w"}, headers=api.key("worker")).json()
    api.post(f"/v1/jobs/{lease['job']['id']}/outcome", headers=api.key("worker"),
             json={"lease_token": lease["lease_token"], "success": True})
    assert api.get(f"/v1/jobs/{ids[1]}", headers=client).status_code == 200
    sid = _finished_session(api)

    families = scrape(api)
    latency = families["irmkg_http_request_duration_seconds"]
    assert value(latency, "irmkg_http_request_duration_seconds_count", route="/v1/predictions", status="200", method="POST") == 2
    assert value(latency, "irmkg_http_request_duration_seconds_count", route="/v1/jobs/{job_id}", status="200", method="GET") == 1
    assert not any(str(ids[1]) in s.labels.get("route", "") for s in latency.samples)  # templates, never raw ids
    predictions = families["irmkg_predictions"]
    assert [value(predictions, "irmkg_predictions_total", kind=k) for k in ("known", "folded_in", "batch")] == [1, 1, 2]
    jobs = families["irmkg_jobs"]
    assert value(jobs, "irmkg_jobs", state="completed") == 1 and value(jobs, "irmkg_jobs", state="queued") == 1
    assert value(families["irmkg_job_queue_depth"], "irmkg_job_queue_depth") == 1
    assert value(families["irmkg_outcomes"], "irmkg_outcomes_total", method="rule", success="true") == 1
    assert value(families["irmkg_active_model_version"], "irmkg_active_model_version") == 1
    assert value(families["irmkg_loaded_model_version"], "irmkg_loaded_model_version") == 1
    durations = families["irmkg_learning_session_duration_seconds"]
    assert value(durations, "irmkg_learning_session_duration_seconds_count", status="failed") == 1
    assert value(families["irmkg_learning_sessions"], "irmkg_learning_sessions", status="failed") == 1
    assert value(families["irmkg_webhook_deliveries"], "irmkg_webhook_deliveries", state="pending") == 0
    assert value(families["irmkg_metrics_database_up"], "irmkg_metrics_database_up") == 1
    assert sid


def test_a_scrape_reports_the_database_size_and_on_sqlite_the_free_disk(api):
    import shutil
    from pathlib import Path

    db = api.app.state.db
    families = scrape(api)
    size = value(families["irmkg_database_size_bytes"], "irmkg_database_size_bytes")
    if not db.is_sqlite:
        assert size > 1_000_000 and "irmkg_database_disk_free_bytes" not in families  # the seed and a model
        return
    path = Path(db.url.database)
    files = sum(p.stat().st_size for p in (path, path.with_name(path.name + "-wal")) if p.exists())
    assert size > 1_000_000 and abs(size - files) <= files * 0.1  # the file and its -wal, a write or two apart
    free = value(families["irmkg_database_disk_free_bytes"], "irmkg_database_disk_free_bytes")
    assert abs(free - shutil.disk_usage(path.parent).free) < 500_000_000


def _finished_session(api) -> int:
    db = api.app.state.db
    row = sessions.submit_upload(db, api.app.state.schema,
                                 [SourcedTriple("Plier", "Instantiate_Object", "Plier_99", line=None)])
    assert sessions.claim_next(db) == row.id
    sessions.finish(db, row.id, status="failed", error="test")
    return row.id


def test_scrapes_stay_out_of_the_request_log(api, caplog):
    with caplog.at_level(logging.INFO, logger="irmkg.access"):
        api.get("/metrics")
        api.get("/healthz")
    paths = [r.getMessage() for r in caplog.records if r.name == "irmkg.access"]
    assert len(paths) == 1 and '"/healthz"' in paths[0]


def test_idle_job_polls_are_logged_at_debug_and_claims_at_info(api, caplog):
    with caplog.at_level(logging.DEBUG, logger="irmkg.access"):
        assert api.post("/v1/jobs/claim", json={"worker": "w1"}, headers=api.key("worker")).status_code == 204
        job = api.post("/v1/jobs", json={"task_instance": "Lift_Plier_1", "method": "rule"}, headers=api.key("client"))
        assert api.post("/v1/jobs/claim", json={"worker": "w1"}, headers=api.key("worker")).status_code == 200
    lines = [(r.levelno, json.loads(r.getMessage())) for r in caplog.records if r.name == "irmkg.access"]
    assert [(level, line["path"], line["status"]) for level, line in lines] == [
        (logging.DEBUG, "/v1/jobs/claim", 204), (logging.INFO, "/v1/jobs", job.status_code),
        (logging.INFO, "/v1/jobs/claim", 200)]


def test_metrics_can_be_restricted_by_network_or_turned_off(api, monkeypatch):
    monkeypatch.setenv("IRMKG_METRICS_ALLOW_FROM", '["10.0.0.0/8"]')
    get_settings.cache_clear()
    with TestClient(create_app(get_settings())) as restricted:  # the test client is not on 10/8
        assert restricted.get("/metrics").status_code == 403
    monkeypatch.setenv("IRMKG_METRICS_ALLOW_FROM", '["0.0.0.0/0"]')
    monkeypatch.setenv("IRMKG_METRICS_ENABLED", "false")
    get_settings.cache_clear()
    with TestClient(create_app(get_settings())) as off:
        assert off.get("/metrics").status_code == 404
