"""Simulation jobs through the HTTP API (in-process, real SQLite file, the tiny trained model): each
method's parameters, batches, the worker cycle (claim, heartbeat, outcome), roles, outcome summaries."""

from __future__ import annotations

UNITS = {"Parallel_Jaw_Gripper": "N", "Soft_Gripper": "MPa", "Hard_Suction_Cup": "MPa", "Soft_Suction_Cup": "MPa",
         "Electric_Screwdriver": "Nm"}
SCREWDRIVER = {"class": "Screwdriver", "name": "Flexible_Screwdriver", "components": [
    {"category": "Handle", "material": "Plastic", "component_class": "Screwdriver_Handle"},
    {"category": "Head", "material": "Metal", "component_class": "Screwdriver_Head"}]}
LIFT_SCREWDRIVER = {"task": "Lift", "object": SCREWDRIVER, "method": "rule", "tag": "eval-1", "seed": 4}
EXPLICIT_SAW = {"task_instance": "Grasp_Cross_Saw", "method": "explicit",
                "parameters": {"gripper": "Parallel_Jaw_Gripper", "force": "Strong", "component": "Saw_Handle"}}


def submit(api, body):
    r = api.post("/v1/jobs", json=body, headers=api.key("client"))
    assert r.status_code == 201, r.text
    return r.json()


def claim(api, worker="host-1", **extra):
    return api.post("/v1/jobs/claim", json={"worker": worker, **extra}, headers=api.key("worker"))


def finish(api, success: bool, failure_reason=None):
    got = claim(api).json()
    r = api.post(f"/v1/jobs/{got['job']['id']}/outcome", headers=api.key("worker"), json={
        "lease_token": got["lease_token"], "success": success, "failure_reason": failure_reason})
    assert r.status_code == 201, r.text
    return r.json()


def test_an_irmkg_job_carries_the_active_models_parameters_and_the_graphs_object(api):
    r = api.post("/v1/jobs", json={"task_instance": "Grasp_Cross_Saw", "method": "irmkg"}, headers=api.key("client"))
    assert r.status_code == 201, r.text
    job = r.json()
    assert r.headers["location"] == f"/v1/jobs/{job['id']}"
    assert job["state"] == "queued" and job["method"] == "irmkg" and job["model_version"] == 1 and job["outcome"] is None
    assert (job["task_category"], job["task_instance"], job["object_instance"], job["object_class"]) == \
        ("Grasp", "Grasp_Cross_Saw", "Cross_Saw", "Saw")
    assert sorted(job["components"], key=lambda c: c["class"]) == [
        {"category": "Blade", "material": "Metal", "class": "Saw_Blade"},
        {"category": "Handle", "material": "Wood", "class": "Saw_Handle"}]
    predicted = api.post("/v1/predictions", json={"task_instance": "Grasp_Cross_Saw"}, headers=api.key("client")).json()
    p = job["parameters"]
    assert (p["gripper"], p["force"], p["component"]) == (
        predicted["gripper"]["name"], predicted["force"]["name"], predicted["component"]["name"])
    assert p["setpoint"] == predicted["force"]["setpoint"] and p["setpoint"]["unit"] == UNITS[p["gripper"]]
    assert p["component_category"] == predicted["component"]["category"]
    assert p["probabilities"] == {"gripper": predicted["gripper"]["probability"], "force": predicted["force"]["probability"],
                                  "component": predicted["component"]["probability"]}
    assert (job["attempts"], job["max_attempts"], job["seed"], job["tag"]) == (0, 3, 0, None)


def test_an_irmkg_job_on_an_object_the_graph_never_saw_is_folded_in(api):
    job = submit(api, {**LIFT_SCREWDRIVER, "method": "irmkg", "object": {**SCREWDRIVER, "name": "Screwdriver_Q"}})
    assert job["task_instance"] == "Lift_Screwdriver_Q" and job["object_instance"] == "Screwdriver_Q"
    assert job["parameters"]["component"] in ("Screwdriver_Handle", "Screwdriver_Head")
    assert job["parameters"]["component_category"] in ("Handle", "Head") and job["model_version"] == 1


def test_irmkg_needs_an_active_model_but_rule_and_explicit_do_not(api):
    api.app.state.models.current = lambda: None  # as before the first model finished training
    r = api.post("/v1/jobs", json={"task_instance": "Grasp_Cross_Saw"}, headers=api.key("client"))
    assert r.status_code == 503 and r.json()["code"] == "no_active_model" and r.headers["retry-after"] == "30"
    assert r.json()["detail"] == api.post("/v1/predictions", json={"task_instance": "Grasp_Cross_Saw"},
                                          headers=api.key("client")).json()["detail"]
    submit(api, LIFT_SCREWDRIVER)
    submit(api, EXPLICIT_SAW)


def test_a_rule_job_applies_the_rule_baseline_to_the_description(api):
    job = submit(api, LIFT_SCREWDRIVER)
    assert job["parameters"] == {"gripper": "Parallel_Jaw_Gripper", "force": "Medium", "setpoint": {"value": 25.0, "unit": "N"},
                                 "component": "Screwdriver_Handle", "component_category": "Handle", "probabilities": None}
    assert (job["task_instance"], job["object_instance"], job["model_version"], job["tag"], job["seed"]) == \
        ("Lift_Flexible_Screwdriver", "Flexible_Screwdriver", None, "eval-1", 4)
    assert job["components"][0] == {"category": "Handle", "material": "Plastic", "class": "Screwdriver_Handle"}
    saw = submit(api, {"task_instance": "Grasp_Cross_Saw", "method": "rule"})
    assert saw["object_instance"] == "Cross_Saw" and saw["parameters"]["gripper"] == "Parallel_Jaw_Gripper"
    assert saw["parameters"]["force"] == "Medium" and saw["parameters"]["component"] in ("Saw_Handle", "Saw_Blade")


def test_explicit_parameters_are_kept_and_bad_ones_refused_naming_the_field(api):
    job = submit(api, EXPLICIT_SAW)
    assert job["parameters"] == {"gripper": "Parallel_Jaw_Gripper", "force": "Strong", "setpoint": {"value": 35.0, "unit": "N"},
                                 "component": "Saw_Handle", "component_category": "Handle", "probabilities": None}
    by_category = submit(api, {**EXPLICIT_SAW, "parameters": {
        "gripper": "Electric_Screwdriver", "force": "Weak", "component": "Blade"}})
    assert by_category["parameters"]["component_category"] == "Blade"
    assert by_category["parameters"]["setpoint"] == {"value": 3.0, "unit": "Nm"}
    bad = {**EXPLICIT_SAW, "parameters": {"gripper": "Vacuum_Hand", "force": "Hard", "component": "Motor_Body"}}
    r = api.post("/v1/jobs", json=bad, headers=api.key("client"))
    assert r.status_code == 422 and r.headers["content-type"] == "application/problem+json"
    body = r.json()
    assert body["code"] == "invalid_parameters"
    assert [e.split(":")[0] for e in body["errors"]] == ["parameters.gripper", "parameters.force", "parameters.component"]
    assert "'Vacuum_Hand' is not a Gripper_Type" in body["errors"][0]
    for wrong in ({"task_instance": "Grasp_Cross_Saw", "method": "explicit"},
                  {**LIFT_SCREWDRIVER, "parameters": EXPLICIT_SAW["parameters"]}):
        r = api.post("/v1/jobs", json=wrong, headers=api.key("client"))
        assert r.status_code == 422 and r.json()["code"] == "invalid_request" and "parameters" in r.json()["errors"][0]
    r = api.post("/v1/jobs", json={**LIFT_SCREWDRIVER, "object": {**SCREWDRIVER, "components": [
        {"category": "Handle", "material": "Steel"}]}}, headers=api.key("client"))
    assert r.status_code == 422 and r.json()["errors"][0].startswith("object.components[0].material:")
    assert api.get("/v1/jobs", headers=api.key("client")).json()["total"] == 2  # the refused ones wrote nothing


def test_a_batch_accepts_or_refuses_each_item_on_its_own(api):
    items = [{"task_instance": "Grasp_Cross_Saw", "tag": "b"}, {"task_instance": "Grasp_Unicorn", "tag": "b"},
             {**EXPLICIT_SAW, "tag": "b", "parameters": {**EXPLICIT_SAW["parameters"], "force": "Hard"}},
             {**LIFT_SCREWDRIVER, "tag": "b"}]
    r = api.post("/v1/jobs:batch", json={"items": items}, headers=api.key("client"))
    assert r.status_code == 200, r.text
    body = r.json()
    assert (body["accepted"], body["failed"]) == (2, 2)
    assert [i["ok"] for i in body["items"]] == [True, False, False, True]
    assert body["items"][1]["error"]["code"] == "unknown_task_instance" and body["items"][1]["error"]["status"] == 404
    assert body["items"][2]["error"]["code"] == "invalid_parameters"
    assert body["items"][2]["error"]["errors"][0].startswith("parameters.force")
    first, last = body["items"][0]["job"], body["items"][3]["job"]
    assert first["method"] == "irmkg" and last["method"] == "rule"
    listed = api.get("/v1/jobs", params={"tag": "b"}, headers=api.key("client")).json()
    assert listed["total"] == 2 and [j["id"] for j in listed["items"]] == [last["id"], first["id"]]  # newest first
    r = api.post("/v1/jobs:batch", json={"items": [LIFT_SCREWDRIVER] * 501}, headers=api.key("client"))
    assert r.status_code == 413 and r.json()["code"] == "payload_too_large"


def test_a_tag_that_no_filter_could_match_is_refused_with_what_is_wrong_and_writes_nothing(api):
    """Tags are matched exactly (?tag=, cancelling a work order, the dashboards' filter), so one with white space
    at an end or a control character is refused rather than stored out of reach; free text is still free."""
    for tag, problem in ((" WO-4711", "begins or ends with white space"), ("WO-4711\t", "begins or ends with white space"),
                         ("WO\n4711", "holds a control character"), ("WO\x7f4711", "holds a control character"),
                         ("", "is empty"), ("W" * 201, "at most 200 characters")):
        r = api.post("/v1/jobs", json={**LIFT_SCREWDRIVER, "tag": tag}, headers=api.key("client"))
        assert r.status_code == 422 and r.json()["code"] == "invalid_request", (tag, r.text)
        assert r.json()["errors"][0].startswith("body.tag: ") and problem in r.json()["errors"][0], (tag, r.json())
        assert "Value error" not in r.text  # the validator's own words, not pydantic's wrapping
        r = api.post("/v1/jobs:batch", json={"items": [{**LIFT_SCREWDRIVER, "tag": tag}]}, headers=api.key("client"))
        assert r.status_code == 200 and (r.json()["accepted"], r.json()["failed"]) == (0, 1), (tag, r.text)
        assert r.json()["items"][0]["error"]["errors"][0].startswith("body.items.0.tag:"), (tag, r.text)
        r = api.post("/v1/jobs:cancel", json={"tag": tag}, headers=api.key("client"))
        assert r.status_code == 422 and r.json()["errors"][0].startswith("body.tag:"), (tag, r.text)
    assert api.get("/v1/jobs", headers=api.key("client")).json()["total"] == 0
    job = submit(api, {**LIFT_SCREWDRIVER, "tag": "line 3/WO 47.11 & Ü"})
    assert api.get("/v1/jobs", params={"tag": "line 3/WO 47.11 & Ü"}, headers=api.key("client")).json()["items"][0]["id"] == job["id"]


PLIERS = {"class": "Plier", "components": [{"category": "Handle", "material": "Plastic"},
                                         {"category": "Head", "material": "Metal"}]}
GLUE = {"class": "Thread_Locker_Glue", "components": [{"category": "Body", "material": "Plastic"},
                                                     {"category": "Lid", "material": "Plastic"}]}


def test_a_job_planned_from_a_prediction_carries_the_predictions_warnings(api):
    screw, glue = {"task": "Screw", "object": PLIERS}, {"task": "Grasp", "object": GLUE}
    predicted = [api.post("/v1/predictions", json=b, headers=api.key("client")).json()["warnings"] for b in (screw, glue)]
    assert all(len(w) == 1 for w in predicted)  # a Screw no plier has; a class the graph does not know
    single = submit(api, {**screw, "method": "irmkg"})
    assert single["warnings"] == predicted[0]
    assert api.get(f"/v1/jobs/{single['id']}", headers=api.key("client")).json()["warnings"] == predicted[0]
    r = api.post("/v1/jobs:batch", json={"items": [{**glue, "method": "irmkg"}, {"task_instance": "Lift_Plier_1"},
                                                   {**screw, "method": "rule"}]}, headers=api.key("client"))
    assert r.status_code == 200, r.text
    assert [i["job"]["warnings"] for i in r.json()["items"]] == [predicted[1], [], []]  # rule: no prediction
    listed = api.get("/v1/jobs", headers=api.key("client")).json()["items"]
    assert [j["warnings"] for j in listed] == [[], [], predicted[1], predicted[0]]  # newest first


def test_jobs_are_listed_by_task_instance_like_outcomes(api):
    saw, plier = submit(api, {"task_instance": "Grasp_Cross_Saw"}), submit(api, {"task_instance": "Lift_Plier_1"})
    described = submit(api, {**LIFT_SCREWDRIVER, "tag": None})
    get = lambda name: api.get("/v1/jobs", params={"task_instance": name}, headers=api.key("client")).json()  # noqa: E731
    assert [j["id"] for j in get("Lift_Plier_1")["items"]] == [plier["id"]] and get("Lift_Plier_1")["total"] == 1
    assert [j["id"] for j in get(described["task_instance"])["items"]] == [described["id"]]
    assert get("lift_plier_1") == {"items": [], "total": 0} and saw["id"] not in [j["id"] for j in get("Lift_Plier_1")["items"]]
    r = api.get("/v1/jobs", params={"task_instance": "x" * 201}, headers=api.key("client"))
    assert r.status_code == 422 and r.json()["errors"][0].startswith("query.task_instance")


def test_a_worker_claims_heartbeats_and_records_the_outcome_once(api):
    job = submit(api, LIFT_SCREWDRIVER)
    r = claim(api, lease_seconds=30)
    assert r.status_code == 200, r.text
    got = r.json()
    assert set(got) == {"job", "lease_token", "lease_expires_at"}
    assert got["job"]["id"] == job["id"] and got["job"]["state"] == "leased" and got["job"]["attempts"] == 1
    assert got["job"]["parameters"] == job["parameters"] and got["job"]["worker"] == "host-1"
    assert got["lease_expires_at"] == got["job"]["lease_expires_at"] and "lease_token" not in got["job"]
    url, token = f"/v1/jobs/{job['id']}", got["lease_token"]
    r = api.post(f"{url}/heartbeat", json={"lease_token": token, "lease_seconds": 120}, headers=api.key("worker"))
    assert r.status_code == 200 and r.json()["lease_expires_at"] > got["lease_expires_at"]
    r = api.post(f"{url}/heartbeat", json={"lease_token": "not-mine"}, headers=api.key("worker"))
    assert r.status_code == 409 and r.json()["code"] == "stale_lease"
    outcome = {"lease_token": token, "success": True, "failure_reason": None, "message": "lifted 0.12 m",
               "evidence": {"lift_height_m": 0.12, "peak_force_N": {"Screwdriver_Handle": 24.8}}}
    r = api.post(f"{url}/outcome", json={**outcome, "lease_token": "not-mine"}, headers=api.key("worker"))
    assert r.status_code == 409 and r.json()["code"] == "stale_lease"
    first = api.post(f"{url}/outcome", json=outcome, headers=api.key("worker"))
    assert first.status_code == 201, first.text
    replay = api.post(f"{url}/outcome", json=outcome, headers=api.key("worker"))
    assert replay.status_code == 200 and replay.json() == first.json()
    done = api.get(url, headers=api.key("client")).json()
    assert done["state"] == "completed" and done["finished_at"] and done["lease_expires_at"] is None
    assert done["outcome"] == first.json() and done["outcome"]["evidence"]["lift_height_m"] == 0.12
    assert done["outcome"]["worker"] == "host-1" and done["outcome"]["attempt"] == 1
    r = api.post(f"{url}/heartbeat", json={"lease_token": token}, headers=api.key("worker"))
    assert r.status_code == 409
    assert api.get("/v1/outcomes", headers=api.key("client")).json()["total"] == 1


def test_an_empty_queue_answers_204_and_lease_lengths_are_bounded(api):
    r = claim(api)
    assert r.status_code == 204 and r.content == b""
    assert claim(api, lease_seconds=3).status_code == 422
    assert claim(api, lease_seconds=601).status_code == 422


def test_roles_clients_submit_and_read_workers_claim_and_report(api):
    submit(api, LIFT_SCREWDRIVER)
    r = api.post("/v1/jobs/claim", json={"worker": "x"}, headers=api.key("client"))
    assert r.status_code == 403 and r.json()["code"] == "forbidden"
    assert api.post("/v1/jobs/claim", json={"worker": "x"}, headers=api.key("admin")).status_code == 403
    r = api.post("/v1/jobs", json=LIFT_SCREWDRIVER, headers=api.key("worker"))
    assert r.status_code == 403
    assert api.get("/v1/jobs", headers=api.key("worker")).status_code == 403
    assert api.post("/v1/jobs", json=LIFT_SCREWDRIVER, headers=api.key("admin")).status_code == 201  # admin ⊇ client
    assert api.post("/v1/jobs/claim", json={"worker": "x"}).status_code == 401
    got = claim(api).json()
    r = api.post(f"/v1/jobs/{got['job']['id']}/outcome", json={"lease_token": got["lease_token"], "success": True},
                 headers=api.key("client"))
    assert r.status_code == 403


def test_unknown_jobs_and_task_instances_are_404(api):
    r = api.get("/v1/jobs/999", headers=api.key("client"))
    assert r.status_code == 404 and r.json()["code"] == "job_not_found"
    r = api.post("/v1/jobs/999/heartbeat", json={"lease_token": "x"}, headers=api.key("worker"))
    assert r.status_code == 404 and r.json()["code"] == "job_not_found"
    r = api.post("/v1/jobs/999/outcome", json={"lease_token": "x", "success": True}, headers=api.key("worker"))
    assert r.status_code == 404 and r.json()["code"] == "job_not_found"
    r = api.post("/v1/jobs", json={"task_instance": "Grasp_Unicorn", "method": "rule"}, headers=api.key("client"))
    assert r.status_code == 404 and r.json()["code"] == "unknown_task_instance"


def test_outcomes_are_listed_with_filters_and_summarised_by_group(api):
    for body in (LIFT_SCREWDRIVER, LIFT_SCREWDRIVER, {**EXPLICIT_SAW, "tag": "eval-1"}, {**LIFT_SCREWDRIVER, "tag": "other"}):
        submit(api, body)
    finish(api, True)
    finish(api, False, "slip")
    finish(api, True)
    finish(api, True)
    r = api.get("/v1/outcomes/summary", params={"group_by": "task_category,method", "tag": "eval-1"}, headers=api.key("client"))
    assert r.status_code == 200, r.text
    assert r.json() == {"group_by": ["task_category", "method"], "groups": [
        {"key": {"task_category": "Grasp", "method": "explicit"}, "success": 1, "total": 1, "rate": 1.0, "not_run": 0},
        {"key": {"task_category": "Lift", "method": "rule"}, "success": 1, "total": 2, "rate": 0.5, "not_run": 0}],
        "overall": {"success": 2, "total": 3, "rate": 0.6667, "not_run": 0}}
    r = api.get("/v1/outcomes/summary", params={"group_by": "failure_reason,model_version"}, headers=api.key("client")).json()
    assert [(g["key"], g["total"]) for g in r["groups"]] == [
        ({"failure_reason": None, "model_version": None}, 3), ({"failure_reason": "slip", "model_version": None}, 1)]
    assert r["overall"] == {"success": 3, "total": 4, "rate": 0.75, "not_run": 0}
    failed = api.get("/v1/outcomes", params={"success": "false"}, headers=api.key("client")).json()
    assert failed["total"] == 1 and failed["items"][0]["failure_reason"] == "slip"
    assert failed["items"][0]["object_class"] == "Screwdriver" and failed["items"][0]["tag"] == "eval-1"
    newest = api.get("/v1/outcomes", params={"limit": 2}, headers=api.key("client")).json()
    assert newest["total"] == 4 and newest["items"][0]["id"] > newest["items"][1]["id"]
    assert api.get("/v1/outcomes", params={"since": "2999-01-01T00:00:00Z"}, headers=api.key("client")).json()["total"] == 0
    assert api.get("/v1/outcomes", params={"until": "2999-01-01T00:00:00Z"}, headers=api.key("client")).json()["total"] == 4
    r = api.get("/v1/outcomes/summary", params={"group_by": "method,colour"}, headers=api.key("client"))
    assert r.status_code == 422 and r.json()["code"] == "invalid_request" and "'colour'" in r.json()["errors"][0]
    none = api.get("/v1/outcomes/summary", params={"tag": "nothing"}, headers=api.key("client")).json()
    assert none == {"group_by": [], "groups": [], "overall": {"success": 0, "total": 0, "rate": None, "not_run": 0}}
    completed = api.get("/v1/jobs", params={"state": "completed", "method": "rule"}, headers=api.key("client")).json()
    assert completed["total"] == 3 and all(j["outcome"] for j in completed["items"])


def test_a_described_known_object_is_checked_against_the_graph_and_executed_as_the_graph_has_it(api):
    agreeing = {"task": "Lift", "object": {"class": "Plier", "name": "Plier_1", "components": [
        {"category": "Handle", "material": "Plastic"}]}}
    for method in ("irmkg", "rule"):
        job = submit(api, {**agreeing, "method": method})
        assert job["task_instance"] == "Lift_Plier_1" and job["object_class"] == "Plier"
        assert sorted(c["class"] for c in job["components"]) == ["Plier_Handle", "Plier_Head"]
        assert job["parameters"]["component"] in ("Plier_Handle", "Plier_Head", "Handle", "Head")
    contradicting = {"task": "Lift", "object": {"class": "Stepper_Motor", "name": "Plier_1", "components": [
        {"category": "Body", "material": "Glass"}]}}
    for method in ("irmkg", "rule"):
        r = api.post("/v1/jobs", json={**contradicting, "method": method}, headers=api.key("client"))
        assert r.status_code == 409 and r.json()["code"] == "description_conflicts_with_graph"
        assert [e.split(":")[0] for e in r.json()["errors"]] == ["object.class", "object.components[0]"]
    assert api.get("/v1/jobs", headers=api.key("client")).json()["total"] == 2


def test_names_of_another_entity_type_are_refused_before_a_job_is_stored(api):
    for method in ("irmkg", "rule"):
        r = api.post("/v1/jobs", json={"task": "Lift", "method": method, "object": {
            "class": "Plier", "name": "Metal", "components": [{"category": "Body", "material": "Metal"}]}},
            headers=api.key("client"))
        assert r.status_code == 422 and r.json()["code"] == "invalid_description", r.text
        assert r.json()["errors"] == ["object.name: 'Metal' is a Material_Class in the graph, not an Object_Instance"]
    assert api.get("/v1/jobs", headers=api.key("client")).json()["total"] == 0


def test_an_invalid_batch_item_fails_alone_with_the_problem_a_single_submission_gets(api):
    items = [{"task_instance": "Grasp_Cross_Saw", "tag": "v"}, {"task_instance": "", "tag": "v"},
             {**LIFT_SCREWDRIVER, "method": "telepathy"}, {**LIFT_SCREWDRIVER, "tag": "v"}]
    r = api.post("/v1/jobs:batch", json={"items": items}, headers=api.key("client"))
    assert r.status_code == 200, r.text
    body = r.json()
    assert [i["ok"] for i in body["items"]] == [True, False, False, True] and (body["accepted"], body["failed"]) == (2, 2)
    single = api.post("/v1/jobs", json=items[1], headers=api.key("client")).json()
    error = body["items"][1]["error"]
    assert {k: error[k] for k in ("type", "title", "status", "code", "detail")} == \
        {k: single[k] for k in ("type", "title", "status", "code", "detail")}
    assert error["errors"] == [e.replace("body.", "body.items.1.", 1) for e in single["errors"]]
    assert body["items"][2]["error"]["errors"][0].startswith("body.items.2.method: ")
    assert api.get("/v1/jobs", params={"tag": "v"}, headers=api.key("client")).json()["total"] == 2


def test_a_job_names_a_task_instance_alone_or_a_task_and_an_object(api):
    for extra in ({"task": "Lift"}, {"task": "Lift", "object": SCREWDRIVER}):
        r = api.post("/v1/jobs", json={"task_instance": "Grasp_Cross_Saw", "method": "rule", **extra}, headers=api.key("client"))
        assert r.status_code == 422 and "give either task_instance, or task and object" in r.json()["errors"][0]
    assert api.get("/v1/jobs", headers=api.key("client")).json()["total"] == 0
