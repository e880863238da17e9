"""Cancelling jobs through the HTTP API (in-process, real SQLite file): a queued job never runs; a leased one
is asked to stop, its worker hears it in the heartbeat, its outcome is kept and no retry follows; an ended one
is refused; a tag's jobs go in one call; roles."""

from __future__ import annotations

from datetime import timedelta

from app.jobs import service
from tests.app.api.test_job_retries import fail
from tests.app.api.test_jobs import EXPLICIT_SAW, claim, submit

RETRYING = {"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "retries": 2}


def cancel(api, job_id, role="client"):
    return api.post(f"/v1/jobs/{job_id}/cancel", headers=api.key(role))


def job(api, job_id):
    return api.get(f"/v1/jobs/{job_id}", headers=api.key("client")).json()


def beat(api, job_id, token):
    r = api.post(f"/v1/jobs/{job_id}/heartbeat", json={"lease_token": token}, headers=api.key("worker"))
    assert r.status_code == 200, r.text
    return r.json()


def post(api, job_id, token, reason):
    return api.post(f"/v1/jobs/{job_id}/outcome", headers=api.key("worker"), json={
        "lease_token": token, "success": reason is None, "failure_reason": reason, "message": "stopped at the rack"})


def test_a_cancelled_job_never_runs_and_cancelling_it_again_answers_the_same(api):
    job = submit(api, EXPLICIT_SAW)
    r = cancel(api, job["id"])
    assert r.status_code == 200, r.text
    done = r.json()
    assert (done["state"], done["last_error"], done["outcome"]) == ("cancelled", "cancelled", None)
    assert done["finished_at"] is not None
    assert claim(api).status_code == 204  # no worker ever gets it
    again = cancel(api, job["id"])
    assert again.status_code == 200 and again.json() == done
    listed = api.get("/v1/jobs", params={"state": "cancelled"}, headers=api.key("client")).json()
    assert [j["id"] for j in listed["items"]] == [job["id"]]


def test_a_job_being_executed_is_asked_to_stop_and_its_worker_hears_it_in_the_heartbeat(api):
    submitted = submit(api, EXPLICIT_SAW)
    assert submitted["cancel_requested_at"] is None
    lease = claim(api).json()
    assert beat(api, submitted["id"], lease["lease_token"])["cancel_requested"] is False
    r = cancel(api, submitted["id"])
    assert r.status_code == 202, r.text
    asked = r.json()
    assert (asked["state"], asked["outcome"], asked["finished_at"]) == ("leased", None, None)
    assert asked["cancel_requested_at"] is not None
    assert beat(api, submitted["id"], lease["lease_token"])["cancel_requested"] is True
    again = cancel(api, submitted["id"])  # idempotent: the first request's time is kept
    assert again.status_code == 202 and again.json()["cancel_requested_at"] == asked["cancel_requested_at"]
    assert job(api, submitted["id"])["cancel_requested_at"] == asked["cancel_requested_at"]


def test_an_outcome_posted_after_a_cancel_request_is_kept_and_queues_no_retry(api):
    first = submit(api, {**RETRYING, "tag": "WO-7"})
    lease = claim(api).json()
    assert cancel(api, first["id"]).status_code == 202
    posted = post(api, first["id"], lease["lease_token"], "slip")  # the worker finished anyway, and it failed
    assert posted.status_code == 201, posted.text
    ended = job(api, first["id"])
    assert (ended["state"], ended["retried_as"], ended["outcome"]["failure_reason"]) == ("completed", None, "slip")
    assert claim(api).status_code == 204  # the chain of tries ended with the cancel
    assert api.get("/v1/outcomes", params={"tag": "WO-7"}, headers=api.key("client")).json()["total"] == 1


def test_a_cancelled_outcome_ends_the_job_cancelled_and_stays_out_of_the_success_rate(api):
    done = submit(api, {**EXPLICIT_SAW, "tag": "WO-8"})
    assert post(api, done["id"], claim(api).json()["lease_token"], None).status_code == 201
    stopped = submit(api, {**RETRYING, "tag": "WO-8"})
    lease = claim(api).json()
    assert cancel(api, stopped["id"]).status_code == 202
    assert post(api, stopped["id"], lease["lease_token"], "cancelled").status_code == 201
    ended = job(api, stopped["id"])
    assert (ended["state"], ended["retried_as"], ended["outcome"]["failure_reason"]) == ("cancelled", None, "cancelled")
    assert ended["finished_at"] is not None and claim(api).status_code == 204
    summary = api.get("/v1/outcomes/summary", params={"tag": "WO-8"}, headers=api.key("client")).json()
    assert summary["overall"] == {"success": 1, "total": 1, "rate": 1.0, "not_run": 1}
    assert cancel(api, stopped["id"]).status_code == 200  # asking again answers the ended job


def test_a_cancelled_outcome_for_a_job_nobody_asked_to_stop_is_refused_and_writes_nothing(api):
    running = submit(api, RETRYING)
    lease = claim(api).json()
    r = post(api, running["id"], lease["lease_token"], "cancelled")
    assert r.status_code == 422 and r.json()["code"] == "invalid_outcome", r.text
    assert "not asked to stop" in r.json()["detail"]
    still = job(api, running["id"])
    assert (still["state"], still["outcome"]) == ("leased", None)
    assert post(api, running["id"], lease["lease_token"], "slip").status_code == 201  # the real outcome still goes in


def test_an_ended_job_is_not_cancellable(api):
    ended = submit(api, EXPLICIT_SAW)
    assert post(api, ended["id"], claim(api).json()["lease_token"], None).status_code == 201
    r = cancel(api, ended["id"])
    assert r.status_code == 409 and r.json()["code"] == "job_not_cancellable" and "completed" in r.json()["detail"]
    assert job(api, ended["id"])["state"] == "completed" and job(api, ended["id"])["cancel_requested_at"] is None
    assert cancel(api, 999).status_code == 404


def test_a_lease_that_expires_after_a_cancel_request_ends_the_job_cancelled_not_requeued(api):
    submitted = submit(api, EXPLICIT_SAW)
    lease = claim(api, lease_seconds=5).json()
    assert cancel(api, submitted["id"]).status_code == 202
    db = api.app.state.db
    expired = service.as_utc(service.get_job(db, submitted["id"]).lease_expires_at) + timedelta(seconds=1)
    assert service.claim(db, "host-2", 60, now=expired) is None  # the expiry is handled at the next claim
    ended = job(api, submitted["id"])
    assert (ended["state"], ended["outcome"], ended["attempts"]) == ("cancelled", None, 1)
    assert ended["last_error"] == "lease expired on attempt 1 after a cancel request; cancelled"
    assert post(api, submitted["id"], lease["lease_token"], "cancelled").status_code == 409  # stale_lease


def test_a_queued_retry_can_be_cancelled_which_ends_its_chain(api):
    first = submit(api, {"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "retries": 2})
    follow_up = fail(api, first["id"], "slip")["retried_as"]
    assert cancel(api, follow_up).json()["state"] == "cancelled"
    assert claim(api).status_code == 204


def test_cancelling_a_tag_cancels_a_retry_queued_before_it(api):
    first = submit(api, {**RETRYING, "tag": "WO-3"})
    follow_up = fail(api, first["id"], "slip")["retried_as"]
    r = api.post("/v1/jobs:cancel", json={"tag": "WO-3"}, headers=api.key("client")).json()
    assert (r["cancelled"], r["cancel_requested"]) == ([follow_up], [])
    assert claim(api).status_code == 204


def test_cancelling_a_tag_cancels_its_queued_jobs_and_stops_its_leased_one_in_one_call(api):
    running = submit(api, {**RETRYING, "tag": "WO-1"})
    lease = claim(api).json()
    assert lease["job"]["id"] == running["id"]
    queued = [submit(api, {**EXPLICIT_SAW, "tag": "WO-1"})["id"] for _ in range(2)]
    other = submit(api, {**EXPLICIT_SAW, "tag": "WO-2"})["id"]
    r = api.post("/v1/jobs:cancel", json={"tag": "WO-1"}, headers=api.key("client"))
    assert r.status_code == 200 and r.json() == {"tag": "WO-1", "cancelled": queued, "count": 2,
                                                 "cancel_requested": [running["id"]]}
    states = {j["id"]: j["state"] for j in api.get("/v1/jobs", headers=api.key("client")).json()["items"]}
    assert states == {running["id"]: "leased", **dict.fromkeys(queued, "cancelled"), other: "queued"}
    again = api.post("/v1/jobs:cancel", json={"tag": "WO-1"}, headers=api.key("client")).json()
    assert (again["cancelled"], again["cancel_requested"]) == ([], [running["id"]])  # still running, still asked
    assert beat(api, running["id"], lease["lease_token"])["cancel_requested"] is True
    assert post(api, running["id"], lease["lease_token"], "slip").status_code == 201  # no retry after it
    assert job(api, running["id"])["retried_as"] is None
    ended = api.post("/v1/jobs:cancel", json={"tag": "WO-1"}, headers=api.key("client")).json()
    assert (ended["cancelled"], ended["cancel_requested"]) == ([], [])
    assert claim(api).json()["job"]["id"] == other


def test_workers_cannot_cancel_and_a_tag_is_required(api):
    job = submit(api, EXPLICIT_SAW)
    assert cancel(api, job["id"], role="worker").status_code == 403
    assert api.post("/v1/jobs:cancel", json={"tag": "WO-1"}, headers=api.key("worker")).status_code == 403
    r = api.post("/v1/jobs:cancel", json={}, headers=api.key("client"))
    assert r.status_code == 422 and "tag" in r.text
    assert api.get(f"/v1/jobs/{job['id']}", headers=api.key("client")).json()["state"] == "queued"
