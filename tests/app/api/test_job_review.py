"""Jobs held for review: a method-irmkg job whose probability that all three choices are right is under its
threshold waits, `held`, for a person; no worker takes it until it is released, as planned or with the
person's parameters (then it counts as theirs, with the model's plan kept beside). Held jobs can be cancelled,
and the service's default threshold applies to jobs that give none."""

from __future__ import annotations

import json
import math
import re
import time
from datetime import datetime, timedelta
from html import unescape

import pytest

from app.jobs import service

NEW_SCREW = {"task": "Screw", "object": {"class": "Machine_Screw", "components": [
    {"category": "Head", "material": "Metal"}, {"category": "Body", "material": "Metal"}]}}


def joint_probability(api, task: dict) -> float:
    """What the model gives the task: the product of its gripper's, force's and component's probabilities."""
    r = api.post("/v1/predictions", json=task, headers=api.key("client"))
    assert r.status_code == 200, r.text
    p = r.json()
    return math.prod(p[k]["probability"] for k in ("gripper", "force", "component"))


def submit(api, body: dict, status: int = 201) -> dict:
    r = api.post("/v1/jobs", json=body, headers=api.key("client"))
    assert r.status_code == status, r.text
    return r.json()


def claim(api):
    return api.post("/v1/jobs/claim", json={"worker": "cell-1"}, headers=api.key("worker"))


def release(api, job_id: int, body: dict | None = None):
    return api.post(f"/v1/jobs/{job_id}/release", json=body, headers=api.key("client"))


@pytest.fixture
def unsure(api):
    """A task the model is less than certain of, and a threshold just above its joint probability."""
    p = joint_probability(api, NEW_SCREW)
    assert p < 0.999, p
    return {**NEW_SCREW, "method": "irmkg", "review_below": round(p + 0.0005, 4)}, p


def test_a_job_the_model_is_less_sure_of_than_asked_is_held_and_no_worker_takes_it(api, unsure):
    task, p = unsure
    held = submit(api, {**task, "tag": "WO-1"})
    assert held["state"] == "held" and held["review_below"] == task["review_below"]
    shown = math.floor(p * 100) / 100  # rounded down, so it never reads as the threshold itself
    assert held["held_reason"].startswith(f"the model's probability that all three choices are right is {shown:.2f}, "
                                          f"under the review threshold {task['review_below']:g}; least sure of the ")
    assert held["released_at"] is None and held["model_parameters"] is None
    queued = submit(api, {**task, "review_below": round(p - 0.0005, 4)})  # the same job, a threshold under it
    assert (queued["state"], queued["held_reason"]) == ("queued", None)
    assert claim(api).json()["job"]["id"] == queued["id"]
    assert claim(api).status_code == 204  # the held one waits
    listed = api.get("/v1/jobs", params={"state": "held"}, headers=api.key("client")).json()
    assert [j["id"] for j in listed["items"]] == [held["id"]]
    metrics = api.get("/metrics", headers=api.key("client")).text
    assert 'irmkg_jobs{state="held"} 1.0' in metrics
    html = api.get("/dashboard", headers=api.key("client")).text
    assert re.search(r"<b>1</b><span>jobs held</span>", html)
    row = re.search(rf'<tr data-job="{held["id"]}">.*?</tr>', html, re.DOTALL).group(0)
    assert '<span class="held">held for review</span>' in row and held["held_reason"] in unescape(row)
    # The review panel: the held job alone, its reason, and the two release requests, ready to copy.
    assert re.findall(r'<tr data-held="(\d+)">', html) == [str(held["id"])]
    panel = unescape(re.search(r'<section class="panel wide" id="panel-review">.*?</section>', html, re.DOTALL).group(0))
    assert "<h2>Held for review (1)</h2>" in panel and held["held_reason"] in panel
    review_by = datetime.fromisoformat(held["review_by"])  # the service's default: 8 h after it was held
    assert re.search(re.escape(f'cancelled at <time datetime="{review_by.isoformat()}">{review_by:%Y-%m-%d %H:%M}</time> '
                               'UTC unless released (in ') + r"7 h 5\d min\)", panel)
    # The earliest review deadline, for an alert before held work orders start being cancelled.
    earliest = re.search(r"^irmkg_job_review_deadline_earliest_timestamp_seconds (\S+)$", metrics, re.MULTILINE)
    assert earliest and float(earliest.group(1)) == pytest.approx(review_by.timestamp(), abs=1e-3), metrics[-2000:]
    release = f"curl -s -X POST 'testserver/v1/jobs/{held['id']}/release' -H \"Authorization: Bearer $KEY\""
    plan = {k: held["parameters"][k] for k in ("gripper", "force", "component")}
    assert f'<code id="release-{held["id"]}">{release}</code>' in panel
    assert (f'<code id="release-with-{held["id"]}">{release} -H \'Content-Type: application/json\' -d '
            f'\'{json.dumps({"parameters": plan})}\'</code>') in panel


def test_a_released_job_runs_as_the_model_planned_it_and_is_released_once(api, unsure):
    task, _ = unsure
    held = submit(api, task)
    r = release(api, held["id"])
    assert r.status_code == 200, r.text
    out = r.json()
    assert (out["state"], out["method"], out["parameters"]) == ("queued", "irmkg", held["parameters"])
    assert out["released_at"] is not None and out["released_by"].startswith("test client (key ")
    assert out["held_reason"] == held["held_reason"]  # why it was held stays on the record
    assert claim(api).json()["job"]["id"] == held["id"]
    again = release(api, held["id"])
    assert again.status_code == 409 and again.json()["code"] == "job_not_held", again.text
    assert "is leased: only a held job can be released" in again.json()["detail"]
    assert release(api, 9999).status_code == 404


def test_a_job_released_with_a_persons_parameters_counts_as_theirs_and_keeps_the_models_plan(api, unsure):
    task, _ = unsure
    held = submit(api, {**task, "retries": 2})
    bad = release(api, held["id"], {"parameters": {"gripper": "Electric_Screwdriver", "force": "Firm",
                                                   "component": "Blade"}})
    assert bad.status_code == 422 and bad.json()["code"] == "invalid_parameters", bad.text
    assert sorted(e.split(":")[0] for e in bad.json()["errors"]) == ["parameters.component", "parameters.force"]
    assert api.get(f"/v1/jobs/{held['id']}", headers=api.key("client")).json()["state"] == "held"  # nothing changed
    # The part as the model named it on the held job (the description gave only categories), or by its category.
    part = held["parameters"]["component"]
    assert part not in ("Head", "Body") and held["parameters"]["component_category"] == "Head"
    chosen = {"gripper": "Electric_Screwdriver", "force": "Medium", "component": part}
    out = release(api, held["id"], {"parameters": chosen}).json()
    assert (out["state"], out["method"], out["model_version"], out["retries"]) == ("queued", "explicit", None, 0)
    assert {k: out["parameters"][k] for k in chosen} == chosen and out["parameters"]["component_category"] == "Head"
    assert out["parameters"]["setpoint"] == {"value": 5.0, "unit": "Nm"} and out["parameters"]["probabilities"] is None
    plan = out["model_parameters"]
    assert plan["model_version"] == held["model_version"] == 1
    assert {k: plan[k] for k in ("gripper", "force", "component")} == \
        {k: held["parameters"][k] for k in ("gripper", "force", "component")}
    detail = api.get(f"/v1/jobs/{held['id']}", headers=api.key("client")).json()
    assert detail["alternatives_left"] == []  # the model's alternatives went with its plan
    html = api.get("/dashboard", headers=api.key("client")).text
    row = unescape(re.search(rf'<tr data-job="{held["id"]}">.*?</tr>', html, re.DOTALL).group(0))
    assert (f"released by {out['released_by']}, replacing the model's {plan['gripper']}, {plan['force']}, "
            f"{plan['component']} (v1)") in row


def test_any_part_of_a_described_object_can_be_chosen_by_the_models_name_for_it_or_by_its_category(api, unsure):
    task, _ = unsure
    first, second = submit(api, task), submit(api, task)
    parts = api.post("/v1/predictions", json=NEW_SCREW, headers=api.key("client")).json()["component"]["alternatives"]
    [shank] = [a["name"] for a in parts if a["name"] != first["parameters"]["component"]]  # the part not planned
    out = release(api, first["id"], {"parameters": {"gripper": "Parallel_Jaw_Gripper", "force": "Weak",
                                                    "component": shank}}).json()
    assert (out["parameters"]["component"], out["parameters"]["component_category"]) == (shank, "Body"), out
    out = release(api, second["id"], {"parameters": {"gripper": "Parallel_Jaw_Gripper", "force": "Weak",
                                                     "component": "Body"}}).json()
    assert {k: out["parameters"][k] for k in ("gripper", "force", "component", "component_category")} == \
        {"gripper": "Parallel_Jaw_Gripper", "force": "Weak", "component": "Body", "component_category": "Body"}
    assert out["parameters"]["setpoint"] == {"value": 15.0, "unit": "N"}


def test_held_jobs_can_be_cancelled_one_by_one_or_by_their_tag(api, unsure):
    task, _ = unsure
    one, two = (submit(api, {**task, "tag": "WO-9"}) for _ in range(2))
    r = api.post(f"/v1/jobs/{one['id']}/cancel", headers=api.key("client"))
    assert r.status_code == 200 and r.json()["state"] == "cancelled"
    r = api.post("/v1/jobs:cancel", json={"tag": "WO-9"}, headers=api.key("client"))
    assert r.json()["cancelled"] == [two["id"]]
    assert release(api, two["id"]).json()["code"] == "job_not_held"


def test_review_below_is_a_probability_for_method_irmkg_only(api):
    for body, field in [({"task_instance": "Lift_Plier_1", "method": "rule", "review_below": 0.9}, "review_below"),
                        ({"task_instance": "Lift_Plier_1", "review_below": 1.5}, "review_below")]:
        r = api.post("/v1/jobs", json=body, headers=api.key("client"))
        assert r.status_code == 422, r.text
        assert any(field in e for e in r.json()["errors"]) or field in r.json()["detail"], r.json()
    assert api.get("/v1/jobs", params={"limit": 1}, headers=api.key("client")).json()["total"] == 0


def test_the_services_default_threshold_holds_jobs_that_give_none_and_a_batch_holds_each_on_its_own(service_with):
    (probe,) = service_with({})
    p = joint_probability(probe, NEW_SCREW)
    (api,) = service_with({"IRMKG_JOB_REVIEW_BELOW": str(round(p + 0.0005, 4))})
    items = [{**NEW_SCREW, "method": "irmkg"}, {**NEW_SCREW, "method": "irmkg", "review_below": 0},
             {**NEW_SCREW, "method": "rule"}]
    r = api.post("/v1/jobs:batch", json={"items": items}, headers=api.key("client"))
    assert r.status_code == 200, r.text
    states = [(i["job"]["state"], i["job"]["review_below"]) for i in r.json()["items"]]
    assert states == [("held", round(p + 0.0005, 4)), ("queued", None), ("queued", None)]


def test_a_held_job_nobody_releases_by_its_review_by_is_cancelled_saying_so(api, unsure):
    task, _ = unsure
    db = api.app.state.db
    held = submit(api, {**task, "review_within_s": 600, "tag": "WO-5"})
    waits = submit(api, {**task, "review_within_s": 0})  # waits until released
    review_by = service.as_utc(service.get_job(db, held["id"]).review_by)
    created = service.as_utc(service.get_job(db, held["id"]).created_at)
    assert review_by - created == timedelta(seconds=600) and waits["review_by"] is None
    assert held["review_by"].startswith(review_by.strftime("%Y-%m-%dT%H:%M:%S"))
    # Not yet: a sweep a second before the deadline leaves it held, and no worker takes it.
    assert service.expire_reviews(db, now=review_by - timedelta(seconds=1)) == []
    assert service.claim(db, "cell-1", 60, now=review_by - timedelta(seconds=1)) is None
    assert service.get_job(db, held["id"]).state == "held"
    # Past it, the review clock's sweep ends the job.
    later = review_by + timedelta(seconds=1)
    assert service.expire_reviews(db, now=later) == [held["id"]]
    ended = api.get(f"/v1/jobs/{held['id']}", headers=api.key("client")).json()
    assert (ended["state"], ended["outcome"], ended["attempts"]) == ("cancelled", None, 0)
    assert ended["last_error"] == "not released from review by its review_by; cancelled"
    assert ended["finished_at"].startswith(later.strftime("%Y-%m-%dT%H:%M:%S"))
    r = release(api, held["id"])
    assert r.status_code == 409 and r.json()["code"] == "job_not_held"
    assert r.json()["detail"].startswith(f"job {held['id']} is cancelled, not released from review by its review_by ")
    assert service.expire_reviews(db, now=later + timedelta(days=29)) == []  # the one waiting for ever still waits
    assert service.get_job(db, waits["id"]).state == "held"
    html = unescape(api.get("/dashboard?tag=WO-5", headers=api.key("client")).text)
    assert re.findall(r'<tr data-decision="([^"]+)">', html) == ["not reviewed in time"]


def test_a_held_job_still_waiting_is_reminded_of_once_an_hour_before_its_review_by(api, unsure):
    task, _ = unsure
    db = api.app.state.db
    reminded, released, short, waits = (submit(api, {**task, "review_within_s": s}) for s in (7200, 7200, 3600, 0))
    review_by = service.as_utc(service.get_job(db, reminded["id"]).review_by)
    hour = timedelta(hours=1)  # the service's default IRMKG_JOB_REVIEW_REMIND_S
    service.release(db, api.app.state.schema, released["id"], by="shift lead", now=review_by - hour - timedelta(seconds=1))
    assert service.remind_reviews(db, now=review_by - hour - timedelta(seconds=1)) == []
    assert service.remind_reviews(db, now=review_by - hour) == [reminded["id"]]
    assert service.remind_reviews(db, now=review_by - timedelta(seconds=1)) == []  # once
    # A wait no longer than the reminder time, one without a deadline, and a released job get none.
    assert service.remind_reviews(db, now=review_by + timedelta(days=29)) == []
    assert service.get_job(db, reminded["id"]).state == "held"
    assert [service.get_job(db, j["id"]).state for j in (released, short, waits)] == ["queued", "held", "held"]


def test_a_release_before_the_review_by_keeps_the_job_and_a_release_after_it_is_refused(api, unsure):
    task, _ = unsure
    db = api.app.state.db
    early, late, rejected = (submit(api, {**task, "review_within_s": 60}) for _ in range(3))
    review_by = service.as_utc(service.get_job(db, early["id"]).review_by)
    service.release(db, api.app.state.schema, early["id"], by="shift lead", now=review_by - timedelta(seconds=1))
    with pytest.raises(service.NotHeld):
        service.release(db, api.app.state.schema, late["id"], by="shift lead", now=review_by + timedelta(seconds=1))
    with pytest.raises(service.NotHeld):  # the review panel's cancel, a moment too late: the deadline got there first
        service.cancel_held(db, rejected["id"], now=review_by + timedelta(seconds=1))
    assert service.expire_reviews(db, now=review_by + timedelta(hours=1)) == []  # the refusals kept what they found
    assert [service.get_job(db, j["id"]).state for j in (early, late, rejected)] == ["queued", "cancelled", "cancelled"]
    assert service.get_job(db, rejected["id"]).last_error == service.REVIEW_EXPIRED


def test_the_review_clock_cancels_a_held_job_past_the_services_default_while_nothing_else_happens(service_with):
    (probe,) = service_with({})
    p = joint_probability(probe, NEW_SCREW)
    (api,) = service_with({"IRMKG_JOB_REVIEW_BELOW": str(round(p + 0.0005, 4)), "IRMKG_JOB_REVIEW_WITHIN_S": "0.5",
                           "IRMKG_JOB_REVIEW_POLL_S": "0.1"})
    held = submit(api, {**NEW_SCREW, "method": "irmkg"})
    assert held["state"] == "held" and held["review_by"] is not None
    deadline = time.monotonic() + 30
    while (state := api.get(f"/v1/jobs/{held['id']}", headers=api.key("client")).json()["state"]) == "held":
        assert time.monotonic() < deadline, "the review clock did not cancel the job"
        time.sleep(0.1)
    assert state == "cancelled"


def test_the_review_clock_sends_the_reminder_of_a_held_job_while_nothing_else_happens(service_with):
    (api,) = service_with({"IRMKG_JOB_REVIEW_WITHIN_S": "60", "IRMKG_JOB_REVIEW_REMIND_S": "59.5",
                           "IRMKG_JOB_REVIEW_POLL_S": "0.1"})
    held = submit(api, {**NEW_SCREW, "method": "irmkg", "review_below": 1})
    db = api.app.state.db
    assert service.get_job(db, held["id"]).review_remind_at is not None
    deadline = time.monotonic() + 30
    while service.get_job(db, held["id"]).review_remind_at is not None:  # cleared as the reminder goes out
        assert time.monotonic() < deadline, "the review clock sent no reminder"
        time.sleep(0.1)
    assert service.get_job(db, held["id"]).state == "held"


def test_review_within_s_is_for_method_irmkg_and_at_most_30_days(api):
    for body in [{"task_instance": "Lift_Plier_1", "method": "rule", "review_within_s": 60},
                 {"task_instance": "Lift_Plier_1", "review_within_s": -1},
                 {"task_instance": "Lift_Plier_1", "review_within_s": 30 * 24 * 3600 + 1}]:
        r = api.post("/v1/jobs", json=body, headers=api.key("client"))
        assert r.status_code == 422, r.text
        assert "review_within_s" in json.dumps(r.json()), r.json()
    assert api.get("/v1/jobs", params={"limit": 1}, headers=api.key("client")).json()["total"] == 0


def signed_in(api) -> str:
    """Log the test client in on the dashboard form with the client key: the form token its pages carry."""
    r = api.post("/dashboard/login", data={"api_key": api.tokens["client"]}, follow_redirects=False)
    assert r.status_code == 303, r.text
    page = api.get("/dashboard").text
    return re.search(r'name="csrf" value="([0-9a-f]{64})"', page).group(1)


def decide(api, job_id: int, action: str, token: str, **fields):
    return api.post(f"/dashboard/jobs/{job_id}/{action}", data={"csrf": token, "next": "/dashboard?tag=WO-D", **fields},
                    follow_redirects=False)


def test_a_person_releases_or_cancels_a_held_job_on_the_review_panel(api, unsure):
    task, _ = unsure
    planned, chosen, rejected = (submit(api, {**task, "tag": "WO-D"}) for _ in range(3))
    token = signed_in(api)
    html = api.get("/dashboard?tag=WO-D").text
    form = unescape(re.search(rf'<form class="decide" method="post" action="/dashboard/jobs/{planned["id"]}/release".*?</form>',
                              html, re.DOTALL).group(0))
    plan = {k: planned["parameters"][k] for k in ("gripper", "force", "component")}
    for field, value in plan.items():  # the model's choice comes selected, among every gripper and force level
        assert re.search(rf'<select name="{field}">.*?<option value="{value}" selected>{value} \(the model\'s\)</option>',
                         form, re.DOTALL), field
    assert form.count("<option") >= 5 + 3 + 2 and 'value="/dashboard?tag=WO-D"' in form
    # As planned: the job stays the model's (method irmkg), released by the signed-in key.
    r = decide(api, planned["id"], "release", token, **plan)
    assert r.status_code == 303 and r.headers["location"] == f"/dashboard?tag=WO-D&reviewed={planned['id']}"
    job = api.get(f"/v1/jobs/{planned['id']}", headers=api.key("client")).json()
    assert (job["state"], job["method"], job["model_parameters"]) == ("queued", "irmkg", None)
    assert re.fullmatch(r".+ \(key \d+\)", job["released_by"])
    notice = unescape(re.search(r'<p class="notice" role="status" id="review-notice">(.*?)</p>',
                                api.get(r.headers["location"]).text, re.DOTALL).group(1))
    assert notice.startswith(f"Job {planned['id']} ({planned['task_instance']}) was released by {job['released_by']} at ")
    assert notice.endswith("UTC and is queued: " + f"{plan['gripper']}, {plan['force']} "
                           f"({planned['parameters']['setpoint']['value']:g} {planned['parameters']['setpoint']['unit']}), "
                           f"{plan['component']}, as the model planned it.")
    # Another force: the person's choice, with the model's plan kept beside it.
    other = next(level for level in ("Weak", "Medium", "Strong") if level != plan["force"])
    r = decide(api, chosen["id"], "release", token, **{**plan, "force": other})
    assert r.status_code == 303
    job = api.get(f"/v1/jobs/{chosen['id']}", headers=api.key("client")).json()
    assert (job["method"], job["parameters"]["force"], job["model_parameters"]["force"]) == ("explicit", other, plan["force"])
    assert "replacing the model's" in api.get(r.headers["location"]).text
    # Cancel: it never runs.
    r = decide(api, rejected["id"], "cancel", token)
    assert r.status_code == 303
    assert api.get(f"/v1/jobs/{rejected['id']}", headers=api.key("client")).json()["state"] == "cancelled"
    assert "is cancelled: it will not run (cancelled)." in api.get(r.headers["location"]).text
    # A decision on a job that is no longer held changes nothing and says why, on the page, with the API's status.
    r = decide(api, planned["id"], "release", token, **plan)
    assert r.status_code == 409 and "only a held job can be released" in unescape(r.text)
    assert 'role="alert"' in r.text and "Held for review" not in r.text  # nothing is left held under the filter
    r = decide(api, planned["id"], "cancel", token)
    assert r.status_code == 409 and "no longer held: nothing changed" in unescape(r.text)
    assert api.get(f"/v1/jobs/{planned['id']}", headers=api.key("client")).json()["state"] == "queued"
    # What became of them, with the outcomes of those that ran: the planned one runs and succeeds.
    lease = claim(api).json()
    assert lease["job"]["id"] == planned["id"]
    assert api.post(f"/v1/jobs/{planned['id']}/outcome", headers=api.key("worker"), json={
        "lease_token": lease["lease_token"], "success": True, "message": "seated"}).status_code == 201
    rows = re.findall(r'<tr data-decision="([^"]+)"><td>[^<]+</td><td class="num">(\d+)</td><td class="num">([^<]+)</td></tr>',
                      unescape(api.get("/dashboard?tag=WO-D").text))
    assert rows == [("released as planned", "1", "1.000 (1/1)"), ("released with a person's parameters", "1", "—"),
                    ("cancelled", "1", "—")]


def test_review_decisions_need_this_dashboards_form_and_parameters_that_fit(api, unsure):
    task, _ = unsure
    held = submit(api, task)
    plan = {k: held["parameters"][k] for k in ("gripper", "force", "component")}
    r = api.post(f"/dashboard/jobs/{held['id']}/release", data=plan, follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/dashboard/login?next=%2Fdashboard"  # not signed in
    token = signed_in(api)
    for problem, answer in [("did not come from this dashboard session", decide(api, held["id"], "release", "0" * 64, **plan)),
                            ("did not come from this dashboard session", decide(api, held["id"], "cancel", "")),
                            ("sent from another site", api.post(f"/dashboard/jobs/{held['id']}/cancel",
                                                                data={"csrf": token}, follow_redirects=False,
                                                                headers={"Origin": "https://evil.example"}))]:
        assert answer.status_code == 403 and problem in unescape(answer.text), answer.text[:300]
    r = decide(api, held["id"], "release", token, **{**plan, "component": "Saw_Handle"})  # not a part of this object
    assert r.status_code == 422 and "parameters.component: 'Saw_Handle' is neither a class nor a category" in unescape(r.text)
    r = decide(api, held["id"], "release", token, **{**plan, "gripper": "Laser"})
    assert r.status_code == 422 and "parameters.gripper: 'Laser' is not" in unescape(r.text)
    assert api.get(f"/v1/jobs/{held['id']}", headers=api.key("client")).json()["state"] == "held"  # nothing changed
