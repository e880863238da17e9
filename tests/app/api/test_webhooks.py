"""Webhooks through the HTTP API with the dispatcher thread of the running app and a real receiver on
loopback: signed deliveries, a retry after a failed attempt, the delivery log, giving up, registration
rules and roles."""

from __future__ import annotations

import time
from datetime import timedelta

import pytest
from sqlalchemy import update

from app.db.models import Job, WebhookSubscription
from app.jobs import service as jobs
from app.webhooks import service, signing
from tests.webhook_receiver import Receiver

JOB = {"task_instance": "Grasp_Cross_Saw", "method": "explicit",
       "parameters": {"gripper": "Parallel_Jaw_Gripper", "force": "Strong", "component": "Saw_Handle"}}


@pytest.fixture
def fast_retries(monkeypatch):
    monkeypatch.setenv("IRMKG_WEBHOOK_POLL_S", "0.05")
    monkeypatch.setenv("IRMKG_WEBHOOK_RETRY_SCHEDULE_S", "[0.2, 0.4]")
    monkeypatch.setenv("IRMKG_WEBHOOK_MAX_ATTEMPTS", "3")
    monkeypatch.setenv("IRMKG_WEBHOOK_ALLOW_NETWORKS", '["127.0.0.0/8"]')  # the test receivers are on loopback


@pytest.fixture
def hooks(fast_retries, api):
    return api


def register(api, url: str, events: list[str]) -> dict:
    r = api.post("/v1/webhooks", json={"url": url, "events": events, "description": "test receiver"},
                 headers=api.key("admin"))
    assert r.status_code == 201, r.text
    assert r.headers["cache-control"] == "no-store"  # the answer carries the signing secret
    return r.json()


def complete_a_job(api, success: bool = True, job: dict = JOB) -> int:
    job_id = api.post("/v1/jobs", json=job, headers=api.key("client")).json()["id"]
    lease = api.post("/v1/jobs/claim", json={"worker": "w"}, headers=api.key("worker")).json()
    assert lease["job"]["id"] == job_id
    r = api.post(f"/v1/jobs/{job_id}/outcome", headers=api.key("worker"), json={
        "lease_token": lease["lease_token"], "success": success, "failure_reason": None if success else "slip",
        "message": "held", "evidence": {"lift_height_m": 0.12}})
    assert r.status_code == 201
    return job_id


def deliveries(api, webhook_id: int) -> dict:
    return api.get(f"/v1/webhooks/{webhook_id}/deliveries", headers=api.key("admin")).json()


def wait_delivery_state(api, webhook_id: int, state: str, receiver: Receiver) -> dict:
    receiver.wait_for(lambda _: deliveries(api, webhook_id)["items"][:1] and
                      deliveries(api, webhook_id)["items"][0]["state"] == state)
    return deliveries(api, webhook_id)["items"][0]


def test_a_completed_job_is_signed_and_a_failed_attempt_is_retried_and_logged(hooks):
    with Receiver(statuses=[500]) as receiver:
        hook = register(hooks, receiver.url, ["job.completed"])
        assert hook["secret"].startswith("whsec_") and hook["events"] == ["job.completed"]
        receiver.secret = hook["secret"]
        job_id = complete_a_job(hooks)
        got = receiver.wait_for(lambda r: len(r) >= 2)
        delivery = wait_delivery_state(hooks, hook["id"], "succeeded", receiver)
    first, second = got[:2]
    assert first["invalid"] is None and second["invalid"] is None  # both verify with the secret
    assert (first["status"], second["status"]) == (500, 200)
    assert first["headers"]["webhook-id"] == second["headers"]["webhook-id"] == delivery["event_id"]
    assert first["body"] == second["body"]
    event = second["event"]
    assert event["type"] == "job.completed" and event["timestamp"].endswith("Z")
    assert event["data"]["job_id"] == job_id and event["data"]["outcome"]["success"] is True
    assert event["data"]["outcome"]["evidence"] == {"lift_height_m": 0.12}
    with pytest.raises(signing.InvalidSignature):  # the secret matters
        signing.verify(signing.new_secret(), second["headers"], second["body"])
    assert delivery["event_type"] == "job.completed" and delivery["attempts"] == 2 and delivery["next_attempt_at"] is None
    one, two = delivery["log"]
    assert (one["attempt"], one["status_code"], two["attempt"], two["status_code"]) == (1, 500, 2, 200)
    assert "500" in one["error"] and one["next_attempt_at"] is not None and two["error"] is None
    assert delivery["last_status_code"] == 200 and delivery["finished_at"] is not None


def test_a_completed_job_planned_from_a_prediction_carries_its_warnings(hooks):
    screw = {"task": "Screw", "object": {"class": "Plier", "components": [
        {"category": "Handle", "material": "Plastic"}, {"category": "Head", "material": "Metal"}]}}
    warnings = hooks.post("/v1/predictions", json=screw, headers=hooks.key("client")).json()["warnings"]
    assert len(warnings) == 1  # no plier is screwed in the graph
    with Receiver() as receiver:
        receiver.secret = register(hooks, receiver.url, ["job.completed"])["secret"]
        complete_a_job(hooks, job={**screw, "method": "irmkg"})
        complete_a_job(hooks)  # explicit parameters: no prediction, no warnings
        got = receiver.wait_for(lambda r: len(r) == 2)
    assert sorted((g["event"]["data"]["method"], g["event"]["data"]["warnings"]) for g in got) == \
        [("explicit", []), ("irmkg", warnings)]


def test_a_job_held_for_review_is_announced_and_so_is_its_cancel_when_nobody_released_it_in_time(hooks):
    task = {"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "review_below": 1, "review_within_s": 0.5,
            "tag": "WO-3"}
    with Receiver() as receiver:
        receiver.secret = register(hooks, receiver.url, ["job.held", "job.cancelled"])["secret"]
        job = hooks.post("/v1/jobs", json=task, headers=hooks.key("client")).json()
        hooks.post("/v1/jobs", json={**task, "review_below": 0}, headers=hooks.key("client"))  # queued: no event
        [held] = receiver.wait_for(lambda r: len(r) == 1)
        time.sleep(0.6)
        jobs.expire_reviews(hooks.app.state.db)  # unless the review clock was there first
        [_, cancelled] = receiver.wait_for(lambda r: len(r) == 2)
    assert job["state"] == "held", job
    assert held["invalid"] is None and held["event"]["type"] == "job.held"
    assert held["event"]["data"] == {
        "job_id": job["id"], "task_instance": "Grasp_Cross_Saw", "object_class": "Saw", "tag": "WO-3",
        "review_below": 1.0, "held_reason": job["held_reason"], "review_by": job["review_by"], "model_version": 1,
        "parameters": {k: job["parameters"][k] for k in ("gripper", "force", "setpoint", "component", "probabilities")}}
    assert cancelled["invalid"] is None and cancelled["event"]["type"] == "job.cancelled"
    assert cancelled["event"]["data"] == {"job_id": job["id"], "task_instance": "Grasp_Cross_Saw", "method": "irmkg",
                                          "tag": "WO-3", "reason": "review_expired", "cancel_requested_at": None,
                                          "review_by": job["review_by"]}


def test_a_held_job_nobody_has_released_an_hour_before_its_review_by_is_announced_again(hooks):
    task = {"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "review_below": 1, "tag": "WO-4"}
    with Receiver() as receiver:
        receiver.secret = register(hooks, receiver.url, ["job.review_due"])["secret"]
        job = hooks.post("/v1/jobs", json={**task, "review_within_s": 7200}, headers=hooks.key("client")).json()
        hooks.post("/v1/jobs", json={**task, "review_within_s": 600}, headers=hooks.key("client"))  # too short a wait
        db = hooks.app.state.db
        review_by = jobs.as_utc(jobs.get_job(db, job["id"]).review_by) - timedelta(hours=1)
        with db.write() as session:  # an hour has passed: the reminder is due (and the events are stamped now)
            session.execute(update(Job).where(Job.id == job["id"])
                            .values(review_by=review_by, review_remind_at=review_by - timedelta(hours=1)))
        for _ in range(2):  # unless the review clock was there first; the second sweep finds it sent
            jobs.remind_reviews(db)
        [due] = receiver.wait_for(lambda r: len(r) == 1)
        time.sleep(0.3)  # a second delivery, if there were one, would be here by now (poll 0.05 s)
    assert len(receiver.received) == 1 and due["invalid"] is None and due["event"]["type"] == "job.review_due"
    assert due["event"]["data"] == {
        "job_id": job["id"], "task_instance": "Grasp_Cross_Saw", "object_class": "Saw", "tag": "WO-4",
        "review_below": 1.0, "held_reason": job["held_reason"], "review_by": review_by.isoformat().replace("+00:00", "Z"), "model_version": 1,
        "parameters": {k: job["parameters"][k] for k in ("gripper", "force", "setpoint", "component", "probabilities")}}


def test_a_receiver_that_keeps_failing_is_given_up_after_the_last_attempt(hooks):
    with Receiver(statuses=[503, 503, 503, 503]) as receiver:
        hook = register(hooks, receiver.url, ["job.completed"])
        complete_a_job(hooks, success=False)
        delivery = wait_delivery_state(hooks, hook["id"], "failed", receiver)
    assert delivery["attempts"] == 3 and [a["status_code"] for a in delivery["log"]] == [503, 503, 503]
    assert delivery["log"][-1]["next_attempt_at"] is None and len(receiver.received) == 3


def test_activating_a_model_notifies_its_subscribers_only(hooks):
    with Receiver() as models, Receiver() as jobs_only:
        models.secret = register(hooks, models.url, ["model.activated"])["secret"]
        register(hooks, jobs_only.url, ["job.dead"])
        assert hooks.post("/v1/models/1/activate", headers=hooks.key("admin")).status_code == 200
        [got] = models.wait_for(lambda r: len(r) == 1)
    assert got["invalid"] is None and got["event"]["type"] == "model.activated"
    assert got["event"]["data"] == {"version": 1, "previous_version": 1, "session_id": None}
    assert jobs_only.received == []


def test_registration_rules_listing_and_deletion(hooks):
    admin = hooks.key("admin")
    for body, code in [({"url": "http://mes.example.com/hooks", "events": ["job.completed"]}, "invalid_webhook"),
                       ({"url": "ftp://mes.example.com/hooks", "events": ["job.completed"]}, "invalid_webhook"),
                       ({"url": "https://mes.example.com/hooks", "events": ["job.exploded"]}, "invalid_request"),
                       ({"url": "https://mes.example.com/hooks", "events": []}, "invalid_request")]:
        r = hooks.post("/v1/webhooks", json=body, headers=admin)
        assert r.status_code == 422 and r.json()["code"] == code, (body, r.text)
    assert hooks.post("/v1/webhooks", json={"url": "https://mes.example.com/h", "events": ["job.dead"]},
                      headers=hooks.key("client")).status_code == 403
    created = register(hooks, "https://mes.example.com/hooks", ["job.dead", "session.failed"])
    listed = hooks.get("/v1/webhooks", headers=admin).json()
    assert listed["total"] == 1 and "secret" not in listed["items"][0]
    assert hooks.get(f"/v1/webhooks/{created['id']}", headers=admin).json()["url"] == "https://mes.example.com/hooks"
    assert hooks.delete(f"/v1/webhooks/{created['id']}", headers=admin).status_code == 204
    for path in (f"/v1/webhooks/{created['id']}", f"/v1/webhooks/{created['id']}/deliveries"):
        r = hooks.get(path, headers=admin)
        assert r.status_code == 404 and r.json()["code"] == "webhook_not_found"
    assert hooks.delete(f"/v1/webhooks/{created['id']}", headers=admin).status_code == 404
    assert hooks.get("/v1/webhooks", headers=admin).json()["total"] == 0


@pytest.mark.parametrize(("url", "named"), [
    ("http://127.0.0.1:abc/x", "port"), ("http://127.0.0.1:99999/x", "port"), ("https://mes.example.com:0/x", "port"),
    ("https://mes example.com/x", "whitespace"), ("https://mes.example.com/x\r\nX-Injected: 1", "control"),
    ("https://mes.exa$mple.com/x", "host"), ("https://[not-an-ip]/x", "address"), ("https:///x", "absolute"),
    ("mailto:ops@example.com", "absolute"), ("file:///etc/passwd", "absolute"),
])
def test_a_url_the_sender_could_not_use_is_refused_at_registration_naming_why(hooks, url, named):
    r = hooks.post("/v1/webhooks", json={"url": url, "events": ["job.completed"]}, headers=hooks.key("admin"))
    assert r.status_code == 422 and r.headers["content-type"] == "application/problem+json", r.text
    assert r.json()["code"] == "invalid_webhook" and named in (r.json()["detail"] + " ".join(r.json()["errors"]))
    assert hooks.get("/v1/webhooks", headers=hooks.key("admin")).json()["total"] == 0


def test_one_webhook_whose_url_cannot_be_sent_to_does_not_hold_up_the_others(hooks):
    with Receiver() as receiver:
        broken = register(hooks, "https://mes.example.com/hooks", ["job.completed"])
        with hooks.app.state.db.write() as session:  # registered before URLs were checked
            session.execute(update(WebhookSubscription).where(WebhookSubscription.id == broken["id"])
                            .values(url="http://127.0.0.1:abc/x"))
        good = register(hooks, receiver.url, ["job.completed"])
        receiver.secret = good["secret"]
        job_id = complete_a_job(hooks)
        [got] = receiver.wait_for(lambda r: len(r) == 1)
        delivered = wait_delivery_state(hooks, good["id"], "succeeded", receiver)
        receiver.wait_for(lambda _: len(deliveries(hooks, broken["id"])["items"][0]["log"]) >= 1)
    assert got["invalid"] is None and got["event"]["data"]["job_id"] == job_id and delivered["attempts"] == 1
    failed = deliveries(hooks, broken["id"])["items"][0]
    first = failed["log"][0]
    assert first["status_code"] is None and first["error"].startswith("InvalidURL") and first["next_attempt_at"]
    assert failed["state"] in ("pending", "sending", "failed") and "InvalidURL" in failed["last_error"]


# ------------------------------------------------------------------------------------------ where receivers may be

@pytest.mark.parametrize(("url", "named"), [
    ("https://169.254.169.254/latest/meta-data/", "cloud metadata"), ("https://[::ffff:169.254.169.254]/x", "link-local"),
    ("https://2852039166/x", "cloud metadata"), ("https://0xa9fea9fe/x", "cloud metadata"),  # 169.254.169.254 spelt as one number
    ("https://[::ffff:a9fe:a9fe]/x", "link-local"), ("https://[fe80::1]/x", "link-local"),
    ("https://10.1.2.3/x", "private"), ("https://192.168.0.10:8443/x", "private"), ("https://[fd00::1]/x", "private"),
    ("https://0.0.0.0:8443/x", "unspecified"), ("https://100.64.0.1/x", "non-public"), ("https://224.0.0.1/x", "multicast"),
])
def test_a_receiver_off_the_public_internet_is_refused_unless_its_network_is_allowed(hooks, url, named):
    r = hooks.post("/v1/webhooks", json={"url": url, "events": ["job.completed"]}, headers=hooks.key("admin"))
    assert r.status_code == 422 and r.json()["code"] == "invalid_webhook", r.text
    assert named in r.json()["detail"] and "IRMKG_WEBHOOK_ALLOW_NETWORKS" in r.json()["detail"]
    assert hooks.get("/v1/webhooks", headers=hooks.key("admin")).json()["total"] == 0


def test_a_host_name_is_judged_by_the_addresses_it_resolves_to(hooks, monkeypatch):
    monkeypatch.setattr(service, "resolve", lambda host, port: ["93.184.215.14", "169.254.169.254"])
    r = hooks.post("/v1/webhooks", json={"url": "https://metadata.example.com/x", "events": ["job.completed"]},
                   headers=hooks.key("admin"))
    assert r.status_code == 422 and "169.254.169.254" in r.json()["detail"] and "metadata.example.com" in r.json()["detail"]
    monkeypatch.setattr(service, "resolve", lambda host, port: ["93.184.215.14"])
    register(hooks, "https://mes.example.com/x", ["job.completed"])


def test_loopback_receivers_are_refused_by_default(api):
    """Without IRMKG_WEBHOOK_ALLOW_NETWORKS a receiver on this host is refused (127.0.0.0/8 allows it, above)."""
    for url in ("http://127.0.0.1:9000/hooks", "http://localhost:9000/hooks", "https://[::1]:9000/hooks",
                "http://127.1.2.3:9000/hooks"):
        r = api.post("/v1/webhooks", json={"url": url, "events": ["job.completed"]}, headers=api.key("admin"))
        assert r.status_code == 422 and "loopback" in r.json()["detail"], (url, r.text)
    assert api.get("/v1/webhooks", headers=api.key("admin")).json()["total"] == 0


def test_every_attempt_checks_the_address_again_and_connects_only_to_the_checked_one(hooks, monkeypatch):
    with Receiver() as receiver:
        port = receiver.server.server_address[1]
        monkeypatch.setattr(hooks.app.state.settings, "webhook_allow_http", True)
        # the name does not resolve at registration; on the attempts it does (as a DNS answer may change)
        rebound = register(hooks, "https://mes.example.com/hooks", ["job.completed"])
        pinned = register(hooks, f"http://receiver.test:{port}/hooks", ["job.completed"])
        receiver.secret = pinned["secret"]
        monkeypatch.setattr(service, "resolve", lambda host, port: {"mes.example.com": ["169.254.169.254"],
                                                                     "receiver.test": ["127.0.0.1"]}[host])
        complete_a_job(hooks)
        [got] = receiver.wait_for(lambda r: len(r) == 1)
        receiver.wait_for(lambda _: len(deliveries(hooks, rebound["id"])["items"][0]["log"]) >= 1)
    assert got["invalid"] is None and got["headers"]["host"] == f"receiver.test:{port}"
    first = deliveries(hooks, rebound["id"])["items"][0]["log"][0]
    assert first["status_code"] is None and first["error"].startswith("ReceiverNotAllowed")
    assert "169.254.169.254" in first["error"] and "cloud metadata" in first["error"]


def test_the_database_keeps_the_signing_secret_sealed_and_old_plain_rows_still_deliver(hooks):
    with Receiver() as receiver, Receiver() as legacy:
        hook = register(hooks, receiver.url, ["job.completed"])
        receiver.secret = hook["secret"]
        old = register(hooks, legacy.url, ["job.completed"])
        legacy.secret = old["secret"]
        with hooks.app.state.db.write() as session:  # a row written before secrets were sealed
            session.execute(update(WebhookSubscription).where(WebhookSubscription.id == old["id"])
                            .values(secret=old["secret"]))
            stored = session.get(WebhookSubscription, hook["id"]).secret
        assert stored.startswith("sealed1:") and hook["secret"] not in stored and hook["secret"][6:] not in stored
        complete_a_job(hooks)
        [got] = receiver.wait_for(lambda r: len(r) == 1)
        [got_legacy] = legacy.wait_for(lambda r: len(r) == 1)
    assert got["invalid"] is None and got_legacy["invalid"] is None


def test_the_completed_event_of_a_failed_job_with_retries_names_its_follow_up(hooks):
    with Receiver() as receiver:
        receiver.secret = register(hooks, receiver.url, ["job.completed"])["secret"]
        job_id = complete_a_job(hooks, success=False, job={"task_instance": "Grasp_Cross_Saw", "method": "irmkg",
                                                            "retries": 1})
        got = receiver.wait_for(lambda r: len(r) >= 1)
    follow_up = hooks.get(f"/v1/jobs/{job_id}", headers=hooks.key("client")).json()["retried_as"]
    data = got[0]["event"]["data"]
    assert follow_up is not None and got[0]["invalid"] is None
    assert (data["job_id"], data["alternative"], data["retry_of"], data["retried_as"]) == (job_id, 0, None, follow_up)


def test_a_cancelled_job_is_announced(hooks):
    with Receiver() as receiver:
        receiver.secret = register(hooks, receiver.url, ["job.cancelled"])["secret"]
        job_id = hooks.post("/v1/jobs", json={**JOB, "tag": "WO-9"}, headers=hooks.key("client")).json()["id"]
        assert hooks.post(f"/v1/jobs/{job_id}/cancel", headers=hooks.key("client")).status_code == 200
        got = receiver.wait_for(lambda r: len(r) >= 1)
    assert got[0]["invalid"] is None and got[0]["event"]["type"] == "job.cancelled"
    assert got[0]["event"]["data"] == {"job_id": job_id, "task_instance": "Grasp_Cross_Saw", "method": "explicit",
                                       "tag": "WO-9", "reason": "requested", "cancel_requested_at": None}


def test_a_job_stopped_by_its_worker_after_a_cancel_is_announced_cancelled_with_its_outcome(hooks):
    with Receiver() as receiver:
        receiver.secret = register(hooks, receiver.url, ["job.cancelled", "job.completed"])["secret"]
        job_id = hooks.post("/v1/jobs", json={**JOB, "tag": "WO-9"}, headers=hooks.key("client")).json()["id"]
        lease = hooks.post("/v1/jobs/claim", json={"worker": "w"}, headers=hooks.key("worker")).json()
        asked = hooks.post(f"/v1/jobs/{job_id}/cancel", headers=hooks.key("client"))
        assert asked.status_code == 202
        assert hooks.post(f"/v1/jobs/{job_id}/outcome", headers=hooks.key("worker"), json={
            "lease_token": lease["lease_token"], "success": False, "failure_reason": "cancelled",
            "message": "stopped"}).status_code == 201
        [got] = receiver.wait_for(lambda r: len(r) >= 1)
    data = got["event"]["data"]
    assert got["invalid"] is None and got["event"]["type"] == "job.cancelled"
    assert (data["job_id"], data["tag"], data["reason"], data["outcome"]["failure_reason"]) == (
        job_id, "WO-9", "stopped", "cancelled")
    assert data["cancel_requested_at"].startswith(asked.json()["cancel_requested_at"][:19])
