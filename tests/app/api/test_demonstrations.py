"""Successful outcomes become the triples of an upload (GET /v1/demonstrations), reviewed, then uploaded."""

from __future__ import annotations

NEMA34 = {"class": "Stepper_Motor", "name": "Stepper_Motor_NEMA34",
          "components": [{"category": "Body", "material": "Metal"}, {"category": "Head", "material": "Metal"}]}
JAW_STRONG_BODY = {"gripper": "Parallel_Jaw_Gripper", "force": "Strong", "component": "Body"}


def run(api, job: dict, *, success: bool, reason: str | None = None) -> int:
    """Submit a job, lease it as a worker and record its outcome; the job id."""
    r = api.post("/v1/jobs", json={"method": "explicit", **job}, headers=api.key("client"))
    assert r.status_code == 201, r.text
    claimed = api.post("/v1/jobs/claim", json={"worker": "w1"}, headers=api.key("worker")).json()
    assert claimed["job"]["id"] == r.json()["id"]
    outcome = {"lease_token": claimed["lease_token"], "success": success}
    if not success:
        outcome["failure_reason"] = reason or "slip"
    assert api.post(f"/v1/jobs/{r.json()['id']}/outcome", json=outcome, headers=api.key("worker")).status_code == 201
    return r.json()["id"]


def lift_nema34(parameters: dict, tag: str = "wo-1") -> dict:
    return {"task": "Lift", "object": NEMA34, "parameters": parameters, "tag": tag}


def collect(api, **query):
    r = api.get("/v1/demonstrations", params=query, headers=api.key("admin"))
    assert r.status_code == 200, r.text
    return r


def graph_parameters(api, task: str) -> dict:
    rows = api.get("/v1/triples", params={"head": task}, headers=api.key("client")).json()["items"]
    return {t["relation"]: t["tail"] for t in rows if t["relation"].startswith("Which_")}


def test_an_unseen_objects_successes_become_its_description_and_parameters_and_upload_as_they_are(api):
    jobs = [run(api, lift_nema34(JAW_STRONG_BODY), success=True) for _ in range(2)]
    got = collect(api).json()
    assert [d["task_instance"] for d in got["demonstrations"]] == ["Lift_Stepper_Motor_NEMA34"]
    demo = got["demonstrations"][0]
    # the component named by its category becomes the object's component of that category, as the graph names it
    assert (demo["gripper"], demo["force"], demo["jobs"]) == ("Parallel_Jaw_Gripper", "Strong", jobs)
    triples = {(t["head"], t["relation"], t["tail"]) for t in got["triples"]}
    assert ("Stepper_Motor", "Instantiate_Object", "Stepper_Motor_NEMA34") in triples
    assert ("Lift_Stepper_Motor_NEMA34", "Include", "Stepper_Motor_NEMA34") in triples
    assert ("Lift_Stepper_Motor_NEMA34", "Which_Component", demo["component"]) in triples
    assert (demo["component"], "Is_Component_Of", "Stepper_Motor_NEMA34") in triples
    assert demo["new_triples"] == len(triples) and got["unused"] == [] and got["confirmed"] == []

    # the TSV form is an upload file: uploading it starts a session and the graph then holds the demonstration
    tsv = collect(api, format="tsv")
    assert tsv.headers["content-type"].startswith("text/tab-separated-values")
    assert f"succeeded in jobs {jobs[0]}, {jobs[1]}" in tsv.text
    up = api.post("/v1/sessions", content=tsv.text.encode(), headers={**api.key("admin"),
                                                                       "Content-Type": "text/tab-separated-values"})
    assert up.status_code == 202 and up.json()["triple_count"] == len(triples), up.text
    assert graph_parameters(api, "Lift_Stepper_Motor_NEMA34") == {
        "Which_Gripper": "Parallel_Jaw_Gripper", "Which_Force": "Strong", "Which_Component": demo["component"]}
    again = collect(api).json()
    assert again["demonstrations"] == [] and again["triples"] == []
    assert [c["task_instance"] for c in again["confirmed"]] == ["Lift_Stepper_Motor_NEMA34"]


def test_parameters_that_also_failed_are_not_a_demonstration_but_others_that_always_worked_are(api):
    run(api, lift_nema34(JAW_STRONG_BODY), success=True)
    failed = run(api, lift_nema34(JAW_STRONG_BODY), success=False, reason="slip")
    got = collect(api).json()
    assert got["demonstrations"] == [] and got["triples"] == []
    [unused] = got["unused"]
    assert unused["task_instance"] == "Lift_Stepper_Motor_NEMA34"
    assert f"failed 1× (jobs {failed})" in unused["reason"] and "no parameters that always worked" in unused["reason"]

    cup = {"gripper": "Hard_Suction_Cup", "force": "Medium", "component": "Body"}
    worked = run(api, lift_nema34(cup), success=True)
    [demo] = collect(api).json()["demonstrations"]
    assert (demo["gripper"], demo["force"], demo["jobs"]) == ("Hard_Suction_Cup", "Medium", [worked])


def test_two_parameter_sets_with_the_same_record_are_left_to_the_engineer(api):
    a = run(api, lift_nema34(JAW_STRONG_BODY), success=True)
    b = run(api, lift_nema34({"gripper": "Hard_Suction_Cup", "force": "Medium", "component": "Body"}), success=True)
    got = collect(api).json()
    assert got["demonstrations"] == []
    [unused] = got["unused"]
    assert unused["reason"].startswith("ambiguous") and unused["jobs"] == [a, b]
    c = run(api, lift_nema34(JAW_STRONG_BODY), success=True)  # a second success settles it
    [demo] = collect(api).json()["demonstrations"]
    assert (demo["gripper"], demo["jobs"]) == ("Parallel_Jaw_Gripper", [a, c])


def test_a_known_task_is_confirmed_with_the_graphs_parameters_and_reported_with_others(api):
    held = graph_parameters(api, "Grasp_Stepper_Motor_NEMA17")
    same = {"gripper": held["Which_Gripper"], "force": held["Which_Force"], "component": held["Which_Component"]}
    run(api, {"task_instance": "Grasp_Stepper_Motor_NEMA17", "parameters": same}, success=True)
    other_force = "Strong" if held["Which_Force"] != "Strong" else "Medium"
    run(api, {"task_instance": "Lift_Stepper_Motor_NEMA17", "parameters": {**same, "force": other_force}}, success=True)
    got = collect(api).json()
    assert got["demonstrations"] == [] and got["triples"] == []
    assert [c["task_instance"] for c in got["confirmed"]] == ["Grasp_Stepper_Motor_NEMA17"]
    [unused] = got["unused"]
    assert unused["task_instance"] == "Lift_Stepper_Motor_NEMA17"
    assert f"where the robot succeeded with {other_force}" in unused["reason"] and "replace=true" in unused["reason"]


def test_failures_alone_teach_nothing_and_filters_choose_the_outcomes(api):
    run(api, lift_nema34(JAW_STRONG_BODY, tag="wo-1"), success=False, reason="slip")
    got = collect(api).json()
    assert got == {"triples": [], "demonstrations": [], "confirmed": [], "unused": []}
    run(api, {"task": "Grasp", "object": NEMA34, "parameters": JAW_STRONG_BODY, "tag": "wo-2"}, success=True)
    assert [d["task_instance"] for d in collect(api, tag="wo-2").json()["demonstrations"]] == ["Grasp_Stepper_Motor_NEMA34"]
    assert collect(api, tag="wo-1").json()["demonstrations"] == []
    assert collect(api, task_category="Lift").json()["demonstrations"] == []


def test_only_an_admin_key_reads_demonstrations_and_nothing_is_written(api):
    run(api, lift_nema34(JAW_STRONG_BODY), success=True)
    assert api.get("/v1/demonstrations", headers=api.key("client")).status_code == 403
    assert api.get("/v1/demonstrations").status_code == 401
    assert collect(api).json()["demonstrations"]
    assert graph_parameters(api, "Lift_Stepper_Motor_NEMA34") == {}
    r = api.get("/v1/demonstrations", params={"format": "xml"}, headers=api.key("admin"))
    assert r.status_code == 422 and r.headers["content-type"] == "application/problem+json"


def test_an_object_described_without_a_name_keeps_the_name_its_job_was_given(api):
    nameless = {"class": "Stepper_Motor", "components": [{"category": "Body", "material": "Metal"}]}
    job = run(api, {"task": "Push", "object": nameless, "parameters": JAW_STRONG_BODY}, success=True)
    task = api.get(f"/v1/jobs/{job}", headers=api.key("client")).json()["task_instance"]
    [demo] = collect(api).json()["demonstrations"]
    assert demo["task_instance"] == task
    triples = collect(api).json()["triples"]
    [obj] = [t["tail"] for t in triples if t["relation"] == "Include"]
    assert {"head": "Stepper_Motor", "relation": "Instantiate_Object", "tail": obj} in triples and task.endswith(obj)


def test_demonstrations_that_contradict_each_other_are_all_left_out_saying_so(api):
    # the MES described one new name as two kinds of object: each task alone would be a fine upload
    motor = {"class": "Stepper_Motor", "name": "Widget_7", "components": [{"category": "Body", "material": "Metal"}]}
    gear = {"class": "DC_Motor", "name": "Widget_7", "components": [{"category": "Body", "material": "Metal"}]}
    a = run(api, {"task": "Lift", "object": motor, "parameters": JAW_STRONG_BODY}, success=True)
    b = run(api, {"task": "Push", "object": gear, "parameters": JAW_STRONG_BODY}, success=True)
    got = collect(api).json()
    assert got["demonstrations"] == [] and got["triples"] == []
    assert sorted(u["jobs"][0] for u in got["unused"]) == [a, b]
    assert all(u["reason"].startswith("contradicts another demonstration") and "Widget_7" in u["reason"]
               for u in got["unused"])
