"""Idempotency-Key on submissions through the HTTP API: exact replays, refusals of a reused key, keys
scoped per API key, and concurrent duplicates that have one effect."""

from __future__ import annotations

import json
import threading

import pytest
from sqlalchemy import select, update

from app.auth import keys
from app.auth.ratelimit import RateLimiter
from app.db.models import IdempotencyKey
from app.idempotency import service

JOB = {"task_instance": "Grasp_Cross_Saw", "method": "explicit",
       "parameters": {"gripper": "Parallel_Jaw_Gripper", "force": "Strong", "component": "Saw_Handle"}}


def post_job(api, key: str, body=None, headers=None):
    return api.post("/v1/jobs", json=body or JOB, headers={**(headers or api.key("client")), "Idempotency-Key": key})


def job_count(api) -> int:
    return api.get("/v1/jobs", params={"limit": 1}, headers=api.key("client")).json()["total"]


def test_a_retry_with_the_same_key_and_body_replays_the_response_exactly(api):
    first = post_job(api, "order-4711-task-1")
    again = post_job(api, "order-4711-task-1")
    assert first.status_code == again.status_code == 201
    assert again.content == first.content and again.headers["location"] == first.headers["location"]
    assert again.headers["content-type"] == first.headers["content-type"]
    assert again.headers["idempotent-replayed"] == "true" and "idempotent-replayed" not in first.headers
    assert job_count(api) == 1


def test_the_same_key_with_another_body_is_refused_and_does_nothing(api):
    post_job(api, "k-1")
    other = post_job(api, "k-1", {**JOB, "tag": "different"})
    assert other.status_code == 422 and other.json()["code"] == "idempotency_key_reused"
    assert other.headers["content-type"] == "application/problem+json"
    assert job_count(api) == 1
    assert post_job(api, "k-2", {**JOB, "tag": "different"}).status_code == 201  # a new key is a new request


def test_keys_are_scoped_per_api_key(api):
    _, second_client = keys.create_key(api.app.state.db, api.app.state.secret, "client", "second MES")
    mine = post_job(api, "shared-key")
    theirs = post_job(api, "shared-key", headers={"Authorization": f"Bearer {second_client}"})
    assert mine.status_code == theirs.status_code == 201 and mine.json()["id"] != theirs.json()["id"]
    assert "idempotent-replayed" not in theirs.headers and job_count(api) == 2


def test_concurrent_duplicates_have_one_effect(api):
    barrier = threading.Barrier(6)
    answers = []

    def send():
        barrier.wait()
        answers.append(post_job(api, "burst"))

    threads = [threading.Thread(target=send) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert job_count(api) == 1
    created = [a for a in answers if a.status_code == 201]
    assert created and len({a.content for a in created}) == 1
    assert all(a.status_code in (201, 409) for a in answers)
    assert all(a.json()["code"] == "idempotency_in_progress" for a in answers if a.status_code == 409)
    assert sum("idempotent-replayed" not in a.headers for a in created) == 1  # one ran; the others replayed or waited


def test_batches_and_uploads_replay_too(api):
    batch = {"items": [JOB, {**JOB, "method": "rule", "parameters": None}]}
    headers = {**api.key("client"), "Idempotency-Key": "batch-1"}
    first = api.post("/v1/jobs:batch", json=batch, headers=headers)
    again = api.post("/v1/jobs:batch", json=batch, headers=headers)
    assert first.status_code == 200 and first.json()["accepted"] == 2 and again.content == first.content
    assert job_count(api) == 2
    upload = {"triples": [{"head": "Plier", "relation": "Instantiate_Object", "tail": "Plier_88"}], "note": "idem"}
    admin = {**api.key("admin"), "Idempotency-Key": "upload-1"}
    one = api.post("/v1/sessions", json=upload, headers=admin)
    two = api.post("/v1/sessions", json=upload, headers=admin)
    assert one.status_code == two.status_code == 202 and one.json()["id"] == two.json()["id"]
    assert two.headers["idempotent-replayed"] == "true"
    sessions = api.get("/v1/sessions", params={"status": "queued"}, headers=api.key("admin")).json()
    assert sessions["total"] == 1


def test_requests_without_a_valid_key_are_not_remembered(api):
    anonymous = api.post("/v1/jobs", json=JOB, headers={"Idempotency-Key": "k"})
    assert anonymous.status_code == 401
    assert post_job(api, "k").status_code == 201  # the 401 did not take the key
    too_long = post_job(api, "x" * 256)
    assert too_long.status_code == 422 and job_count(api) == 1


def test_the_same_json_written_differently_is_the_same_request(api):
    first = post_job(api, "respaced")
    compact = json.dumps(JOB, separators=(",", ":"))
    reordered = json.dumps(dict(reversed(list(JOB.items()))), indent=2)
    for text in (compact, reordered):
        again = api.post("/v1/jobs", content=text.encode(), headers={
            **api.key("client"), "Idempotency-Key": "respaced", "Content-Type": "application/json"})
        assert again.status_code == 201 and again.content == first.content, again.text
        assert again.headers["idempotent-replayed"] == "true"
    other = api.post("/v1/jobs", content=compact.replace('"Strong"', '"Weak"').encode(), headers={
        **api.key("client"), "Idempotency-Key": "respaced", "Content-Type": "application/json"})
    assert other.status_code == 422 and other.json()["code"] == "idempotency_key_reused"
    assert job_count(api) == 1


def test_a_key_stored_before_bodies_were_compared_canonically_still_replays(api):
    body = b'{"task_instance": "Grasp_Cross_Saw",  "method": "rule"}'
    headers = {**api.key("client"), "Idempotency-Key": "legacy", "Content-Type": "application/json"}
    first = api.post("/v1/jobs", content=body, headers=headers)
    assert first.status_code == 201
    with api.app.state.db.write() as session:  # as the previous version hashed it: the raw bytes
        row = session.scalars(select(IdempotencyKey).where(IdempotencyKey.key == "legacy")).one()
        session.execute(update(IdempotencyKey).where(IdempotencyKey.id == row.id).values(
            request_sha256=service.request_digest("POST", "/v1/jobs", "", body, row.api_key_id)))
    again = api.post("/v1/jobs", content=body, headers=headers)
    assert again.status_code == 201 and again.headers["idempotent-replayed"] == "true" and job_count(api) == 1


@pytest.fixture
def rate_limited(api):
    """One request a second with a burst of one, on a clock the test moves: a slow machine's pause between two
    requests must not refill the bucket (it did once, on real time)."""
    clock = [1000.0]
    api.app.state.rate_limiter = RateLimiter(1.0, 1, clock=lambda: clock[0])
    return clock


def test_a_rate_limited_answer_is_not_kept_so_the_retry_runs(api, rate_limited):
    assert api.post("/v1/jobs", json=JOB, headers=api.key("client")).status_code == 201  # the burst is spent
    limited = post_job(api, "order-9")
    assert limited.status_code == 429 and limited.json()["code"] == "rate_limited"
    assert "idempotent-replayed" not in limited.headers
    rate_limited[0] += float(limited.headers["retry-after"]) + 0.1
    retried = post_job(api, "order-9")
    assert retried.status_code == 201, retried.text
    assert "idempotent-replayed" not in retried.headers  # it ran
    rate_limited[0] += 1.1
    replayed = post_job(api, "order-9")
    assert replayed.status_code == 201 and replayed.headers["idempotent-replayed"] == "true"
    assert replayed.content == retried.content
    assert api.get("/v1/jobs", params={"limit": 1}, headers=api.key("admin")).json()["total"] == 2
