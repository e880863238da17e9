"""Cancelling jobs through the HTTP API (in-process, real SQLite file): a queued job never runs, a leased or
ended one is refused and keeps its course, a tag's queued jobs go at once, roles."""

from __future__ import annotations

from tests.app.api.test_job_retries import fail
from tests.app.api.test_jobs import EXPLICIT_SAW, claim, submit


def cancel(api, job_id, role="client"):
    return api.post(f"/v1/jobs/{job_id}/cancel", headers=api.key(role))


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


def test_a_job_being_executed_or_ended_is_not_cancelled_and_keeps_its_course(api):
    job = submit(api, EXPLICIT_SAW)
    lease = claim(api).json()
    r = cancel(api, job["id"])
    assert r.status_code == 409 and r.json()["code"] == "job_not_cancellable" and "executing" in r.json()["detail"]
    posted = api.post(f"/v1/jobs/{job['id']}/outcome", headers=api.key("worker"),
                      json={"lease_token": lease["lease_token"], "success": True})
    assert posted.status_code == 201  # the worker's outcome is still taken
    ended = cancel(api, job["id"])
    assert ended.status_code == 409 and "completed" in ended.json()["detail"]
    assert api.get(f"/v1/jobs/{job['id']}", headers=api.key("client")).json()["state"] == "completed"
    assert cancel(api, 999).status_code == 404


def test_a_queued_retry_can_be_cancelled_which_ends_its_chain(api):
    first = submit(api, {"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "retries": 2})
    follow_up = fail(api, first["id"], "slip")["retried_as"]
    assert cancel(api, follow_up).json()["state"] == "cancelled"
    assert claim(api).status_code == 204


def test_cancelling_a_tag_takes_its_queued_jobs_only(api):
    running = submit(api, {**EXPLICIT_SAW, "tag": "WO-1"})
    lease = claim(api).json()
    assert lease["job"]["id"] == running["id"]
    queued = [submit(api, {**EXPLICIT_SAW, "tag": "WO-1"})["id"] for _ in range(3)]
    other = submit(api, {**EXPLICIT_SAW, "tag": "WO-2"})["id"]
    r = api.post("/v1/jobs:cancel", json={"tag": "WO-1"}, headers=api.key("client"))
    assert r.status_code == 200 and r.json() == {"tag": "WO-1", "cancelled": queued, "count": 3}
    states = {j["id"]: j["state"] for j in api.get("/v1/jobs", headers=api.key("client")).json()["items"]}
    assert states == {running["id"]: "leased", **dict.fromkeys(queued, "cancelled"), other: "queued"}
    assert api.post("/v1/jobs:cancel", json={"tag": "WO-1"}, headers=api.key("client")).json()["count"] == 0
    assert claim(api).json()["job"]["id"] == other


def test_workers_cannot_cancel_and_a_tag_is_required(api):
    job = submit(api, EXPLICIT_SAW)
    assert cancel(api, job["id"], role="worker").status_code == 403
    assert api.post("/v1/jobs:cancel", json={"tag": "WO-1"}, headers=api.key("worker")).status_code == 403
    r = api.post("/v1/jobs:cancel", json={}, headers=api.key("client"))
    assert r.status_code == 422 and "tag" in r.text
    assert api.get(f"/v1/jobs/{job['id']}", headers=api.key("client")).json()["state"] == "queued"
