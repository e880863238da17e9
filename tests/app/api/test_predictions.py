"""Predictions through the HTTP API (in-process)."""

from __future__ import annotations

LIFT_MOTOR = {"task": "Lift", "object": {"class": "Stepper_Motor", "components": [
    {"category": "Body", "material": "Metal"}, {"category": "Head", "material": "Metal"}]}}


def test_a_known_task_instance_gets_all_three_parameters_with_setpoint_and_alternatives(api):
    r = api.post("/v1/predictions", json={"task_instance": "Grasp_Cross_Saw"}, headers=api.key("client"))
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["model_version"] == 1 and body["unseen"] == {"object": False, "task": False, "folded_in": []}
    grippers = [a["name"] for a in body["gripper"]["alternatives"]]
    assert body["gripper"]["name"] == grippers[0] and len(grippers) == 5
    assert abs(sum(a["probability"] for a in body["gripper"]["alternatives"]) - 1) < 1e-4
    units = {"Parallel_Jaw_Gripper": "N", "Soft_Gripper": "MPa", "Hard_Suction_Cup": "MPa", "Soft_Suction_Cup": "MPa",
             "Electric_Screwdriver": "Nm"}
    assert body["force"]["setpoint"]["unit"] == units[body["gripper"]["name"]]
    assert body["force"]["name"] in ("Weak", "Medium", "Strong")
    assert {a["name"] for a in body["component"]["alternatives"]} == {"Saw_Handle", "Saw_Blade"}
    assert body["component"]["category"] in ("Handle", "Blade")
    assert len(body["evidence"]) == 3 and body["evidence"][0]["task_instance"] != "Grasp_Cross_Saw"


def test_a_known_task_answer_is_memoised_per_version_and_equals_the_computed_one(api):
    ask = lambda: api.post("/v1/predictions", json={"task_instance": "Lift_Cross_Saw"}, headers=api.key("client"))  # noqa: E731
    first, second = ask(), ask()
    assert first.status_code == second.status_code == 200 and first.content == second.content
    loaded = api.app.state.models.current()
    assert loaded.answers["Lift_Cross_Saw"] == first.content
    api.app.state.settings.prediction_memo = False  # the same answer computed afresh
    try:
        assert ask().json() == first.json()
    finally:
        api.app.state.settings.prediction_memo = True
    assert first.json()["model_version"] == loaded.version


def test_a_loaded_version_has_its_per_version_counts_before_its_first_request(api):
    # Built when the version is loaded, so no request pays for them (about 2 s on a graph 25 times the seed's).
    loaded = api.app.state.models.current()
    built = {"sibling_odds", "category_odds", "category_exceptions", "part_peers", "category_prior"}
    assert built <= set(vars(loaded.predictor))
    odds = loaded.predictor.category_odds
    r = api.post("/v1/predictions", json=LIFT_MOTOR, headers=api.key("client"))
    assert r.status_code == 200 and loaded.predictor.category_odds is odds  # the same counts, not built again


def test_an_object_the_graph_never_saw_is_folded_in(api):
    r = api.post("/v1/predictions", json=LIFT_MOTOR, headers=api.key("client"))
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["unseen"]["object"] and body["unseen"]["task"] and body["unseen"]["folded_in"]
    assert len(body["component"]["alternatives"]) == 2  # the described object's two components
    assert body["component"]["category"] in ("Body", "Head")


def test_a_new_object_class_is_folded_in_too(api):
    body = {"task": "Grasp", "object": {"class": "Thread_Locker_Glue", "name": "Glue_7", "components": [
        {"category": "Body", "material": "Plastic"}, {"category": "Lid", "material": "Plastic"}]}}
    r = api.post("/v1/predictions", json=body, headers=api.key("client"))
    assert r.status_code == 200, r.text
    assert "Thread_Locker_Glue" in r.json()["unseen"]["folded_in"] and r.json()["object_instance"] == "Glue_7"


def test_an_answer_says_what_it_extrapolates_beyond_the_graph(api):
    ask = lambda body: api.post("/v1/predictions", json=body, headers=api.key("client")).json()  # noqa: E731
    assert ask({"task_instance": "Lift_Plier_1"})["warnings"] == []
    pliers = {"class": "Plier", "components": [{"category": "Handle", "material": "Plastic"},
                                               {"category": "Head", "material": "Metal"}]}
    assert ask({"task": "Lift", "object": pliers})["warnings"] == []  # a new plier, but pliers are lifted in the graph
    [screwing] = ask({"task": "Screw", "object": pliers})["warnings"]  # no plier is screwed in the graph
    assert "Screw_Plier" in screwing and "check that the task makes sense" in screwing
    [new_class] = ask({"task": "Grasp", "object": {"class": "Thread_Locker_Glue", "components": [
        {"category": "Body", "material": "Plastic"}, {"category": "Lid", "material": "Plastic"}]}})["warnings"]
    assert "no object of class Thread_Locker_Glue" in new_class


def test_bad_descriptions_are_refused_naming_the_field(api):
    bad = {"task": "Lift", "object": {"class": "Stepper_Motor", "components": [{"category": "Body", "material": "Steel"}]}}
    r = api.post("/v1/predictions", json=bad, headers=api.key("client"))
    assert r.status_code == 422 and r.headers["content-type"] == "application/problem+json"
    assert r.json()["code"] == "invalid_description"
    assert "object.components[0].material: 'Steel' is not a Material_Class" in r.json()["errors"][0]
    r = api.post("/v1/predictions", json={"task": "Juggle", "object": LIFT_MOTOR["object"]}, headers=api.key("client"))
    assert r.status_code == 422 and "'Juggle' is not a Task_Category" in r.json()["errors"][0]
    r = api.post("/v1/predictions", json={"task_instance": "Grasp_Unicorn"}, headers=api.key("client"))
    assert r.status_code == 404 and r.json()["code"] == "unknown_task_instance"
    assert r.json()["detail"] == "unknown task instance 'Grasp_Unicorn'"  # nothing close: no guess
    for typed in ("lift_plier_1", "Lift_Pliers_1"):  # miscased, misspelt: the one meant is named, on a job too
        for path in ("/v1/predictions", "/v1/jobs"):
            r = api.post(path, json={"task_instance": typed}, headers=api.key("client"))
            assert r.status_code == 404 and r.json()["detail"] == f"unknown task instance {typed!r} (did you mean Lift_Plier_1?)"
    r = api.post("/v1/predictions", json={}, headers=api.key("client"))
    assert r.status_code == 422 and r.json()["code"] == "invalid_request"


def test_batch_items_are_answered_or_fail_on_their_own(api):
    items = [{"task_instance": "Grasp_Cross_Saw"}, {"task_instance": "Grasp_Unicorn"}, LIFT_MOTOR]
    r = api.post("/v1/predictions:batch", json={"items": items}, headers=api.key("client"))
    assert r.status_code == 200, r.text
    got = r.json()["items"]
    assert [i["ok"] for i in got] == [True, False, True]
    assert got[1]["error"]["code"] == "unknown_task_instance"
    r = api.post("/v1/predictions:batch", json={"items": [{"task_instance": "Grasp_Cross_Saw"}] * 501}, headers=api.key("client"))
    assert r.status_code == 413


def test_which_force_links_carry_the_setpoint_predictions_give(api):
    client = api.key("client")
    predicted = api.post("/v1/predictions", json={"task_instance": "Grasp_Cross_Saw"}, headers=client).json()
    by_level = {a["name"]: a["setpoint"] for a in predicted["force"]["alternatives"]}
    r = api.get("/v1/links", params={"head": "Grasp_Cross_Saw", "relation": "Which_Force", "k": 3}, headers=client)
    assert r.status_code == 200, r.text
    assert {i["entity"]: i["setpoint"] for i in r.json()["items"]} == by_level
    assert all(s["unit"] and s["value"] > 0 for s in by_level.values())
    heads = api.get("/v1/links", params={"tail": "Strong", "relation": "Which_Force", "k": 3}, headers=client).json()["items"]
    for item in heads:  # ranking tasks: Strong on each task's own predicted gripper
        answer = api.post("/v1/predictions", json={"task_instance": item["entity"]}, headers=client).json()
        assert item["setpoint"] == next(a["setpoint"] for a in answer["force"]["alternatives"] if a["name"] == "Strong")
    grippers = api.get("/v1/links", params={"head": "Grasp_Cross_Saw", "relation": "Which_Gripper"}, headers=client).json()
    assert [i["setpoint"] for i in grippers["items"]] == [None] * len(grippers["items"])


def test_generic_link_prediction_both_directions(api):
    r = api.get("/v1/links", params={"head": "Grasp_Cross_Saw", "relation": "Which_Gripper", "k": 3}, headers=api.key("client"))
    assert r.status_code == 200 and len(r.json()["items"]) == 3
    r = api.get("/v1/links", params={"relation": "Instantiate_Object", "tail": "Cross_Saw", "k": 5}, headers=api.key("client"))
    assert r.status_code == 200 and len(r.json()["items"]) == 5
    r = api.get("/v1/links", params={"head": "Nope", "relation": "Which_Gripper"}, headers=api.key("client"))
    assert r.status_code == 404
    r = api.get("/v1/links", params={"head": "Grasp_Cross_Saw", "relation": "Holds"}, headers=api.key("client"))
    assert r.status_code == 422 and "unknown relation 'Holds'" in r.json()["detail"]


PLIER_1 = {"class": "Plier", "name": "Plier_1", "components": [{"category": "Handle", "material": "Plastic"}]}


def test_a_description_of_a_known_object_that_agrees_with_the_graph_is_answered_for_it(api):
    r = api.post("/v1/predictions", json={"task": "Lift", "object": PLIER_1}, headers=api.key("client"))
    assert r.status_code == 200, r.text
    known = api.post("/v1/predictions", json={"task_instance": "Lift_Plier_1"}, headers=api.key("client")).json()
    assert r.json() == known and not r.json()["unseen"]["folded_in"]


def test_a_description_that_contradicts_the_graphs_object_is_refused_naming_what_differs(api):
    motor = {"class": "Stepper_Motor", "name": "Plier_1", "components": [{"category": "Body", "material": "Glass"}]}
    r = api.post("/v1/predictions", json={"task": "Lift", "object": motor}, headers=api.key("client"))
    assert r.status_code == 409 and r.headers["content-type"] == "application/problem+json"
    body = r.json()
    assert body["code"] == "description_conflicts_with_graph" and "Plier_1" in body["detail"]
    assert [e.split(":")[0] for e in body["errors"]] == ["object.class", "object.components[0]"]
    assert "is a Plier" in body["errors"][0]
    assert "Plier_Handle (Handle, Plastic), Plier_Head (Head, Metal)" in body["errors"][1]
    twice = {**PLIER_1, "components": PLIER_1["components"] * 2}  # Plier_1 has one plastic handle, not two
    r = api.post("/v1/predictions", json={"task": "Lift", "object": twice}, headers=api.key("client"))
    assert r.status_code == 409 and [e.split(":")[0] for e in r.json()["errors"]] == ["object.components[1]"]


def test_a_known_component_class_must_keep_the_graphs_category_and_material(api):
    plier = {"class": "Plier", "name": "Plier_Q", "components": [
        {"category": "Handle", "material": "Wood", "component_class": "Stepper_Motor_Body"}]}
    r = api.post("/v1/predictions", json={"task": "Lift", "object": plier}, headers=api.key("client"))
    assert r.status_code == 409 and r.json()["code"] == "description_conflicts_with_graph"
    assert r.json()["errors"] == [
        "object.components[0].category: 'Handle', but the graph's Stepper_Motor_Body is a Body",
        "object.components[0].material: 'Wood', but the graph's Stepper_Motor_Body is made of Metal"]
    plier["components"][0].update(category="Body", material="Metal")  # the same part on another object: fine
    assert api.post("/v1/predictions", json={"task": "Lift", "object": plier}, headers=api.key("client")).status_code == 200


def test_names_of_another_entity_type_are_refused_naming_the_field_and_the_type(api):
    for obj, field, found in [
            ({"class": "Plier", "name": "Metal"}, "object.name", "a Material_Class"),
            ({"class": "Plier", "name": "Lift_Plier_1"}, "object.name", "a Task_Instance"),
            ({"class": "Parallel_Jaw_Gripper"}, "object.class", "a Gripper_Type"),
            ({"class": "Metal"}, "object.class", "a Material_Class"),
            ({"class": "Lift_Plier_1"}, "object.class", "a Task_Instance"),
            ({"class": "Plier", "components": [{"category": "Body", "material": "Metal"},
                                               {"category": "Body", "material": "Metal", "component_class": "Metal"}]},
             "object.components[1].component_class", "a Material_Class")]:
        body = {"task": "Lift", "object": {"components": [{"category": "Body", "material": "Metal"}], **obj}}
        r = api.post("/v1/predictions", json=body, headers=api.key("client"))
        assert r.status_code == 422 and r.json()["code"] == "invalid_description", (obj, r.text)
        assert r.json()["errors"][0].startswith(f"{field}: ") and f"is {found} in the graph" in r.json()["errors"][0]


def test_a_task_instance_comes_alone(api):
    for extra in ({"task": "Screw"}, {"object": LIFT_MOTOR["object"]}, LIFT_MOTOR):
        r = api.post("/v1/predictions", json={"task_instance": "Lift_Plier_1", **extra}, headers=api.key("client"))
        assert r.status_code == 422 and r.json()["code"] == "invalid_request", extra
        assert "give either task_instance, or task and object" in r.json()["errors"][0]


def test_links_refuse_a_head_or_tail_outside_the_relations_domain_or_range(api):
    r = api.get("/v1/links", params={"head": "Metal", "relation": "Which_Gripper"}, headers=api.key("client"))
    assert r.status_code == 422 and r.json()["code"] == "schema_violation"
    assert r.json()["detail"] == "Which_Gripper links a Task_Instance to a Gripper_Type"
    assert r.json()["errors"] == ["head: 'Metal' is a Material_Class, not a Task_Instance"]
    r = api.get("/v1/links", params={"tail": "Grasp_Cross_Saw", "relation": "Instantiate_Object"}, headers=api.key("client"))
    assert r.status_code == 422 and r.json()["errors"] == ["tail: 'Grasp_Cross_Saw' is a Task_Instance, not an Object_Instance"]


def test_each_batch_item_is_validated_on_its_own_with_a_problem_per_failed_item(api):
    items = [{"task_instance": "Grasp_Cross_Saw"}, {"task_instance": ""}, {"task_instance": "Lift_Plier_1", "task": "Screw"},
             "Lift_Plier_1", {"task_instance": "Grasp_Unicorn"}]
    r = api.post("/v1/predictions:batch", json={"items": items}, headers=api.key("client"))
    assert r.status_code == 200, r.text
    got = r.json()["items"]
    assert [i["ok"] for i in got] == [True, False, False, False, False]
    for item, code, status in zip(got[1:], ["invalid_request"] * 3 + ["unknown_task_instance"], [422] * 3 + [404]):
        assert item["error"]["code"] == code and item["error"]["status"] == status
        assert set(item["error"]) == {"type", "title", "status", "code", "detail", "errors", "request_id"}
    assert got[1]["error"]["errors"][0].startswith("body.items.1.task_instance: ")
    assert "give either task_instance, or task and object" in got[2]["error"]["errors"][0]
    for envelope in ({"items": []}, {"items": {"task_instance": "Grasp_Cross_Saw"}}, {"items": [{}], "extra": 1}):
        r = api.post("/v1/predictions:batch", json=envelope, headers=api.key("client"))
        assert r.status_code == 422 and r.json()["code"] == "invalid_request", envelope


def test_a_body_that_is_not_json_is_a_malformed_body(api):
    for path in ("/v1/predictions", "/v1/predictions:batch", "/v1/jobs"):
        r = api.post(path, content=b"{nope", headers={**api.key("client"), "Content-Type": "application/json"})
        assert r.status_code == 400 and r.headers["content-type"] == "application/problem+json"
        assert r.json()["code"] == "malformed_body" and r.json()["detail"].startswith("the body is not valid JSON: ")
        assert "character 1" in r.json()["detail"]


def test_the_openapi_examples_are_real_requests_and_name_what_the_graph_holds(api):
    schemas = api.get("/openapi.json").json()["components"]["schemas"]
    for example in schemas["PredictionRequest"]["examples"]:
        assert api.post("/v1/predictions", json=example, headers=api.key("client")).status_code == 200, example
    for example in schemas["JobIn"]["examples"]:
        assert api.post("/v1/jobs", json=example, headers=api.key("client")).status_code == 201, example
    [answer] = schemas["PredictionResponse"]["examples"]
    named = {a["name"] for key in ("gripper", "force", "component") for a in answer[key]["alternatives"]}
    named |= {e[key] for e in answer["evidence"] for key in ("task_instance", "gripper", "force", "component")}
    for name in named:
        assert api.get(f"/v1/entities/{name}", headers=api.key("client")).status_code == 200, name
    for e in answer["evidence"]:  # what the graph labels it with
        labels = {t["relation"]: t["tail"] for t in api.get(f"/v1/entities/{e['task_instance']}",
                                                               headers=api.key("client")).json()["outgoing"]}
        assert (labels["Which_Gripper"], labels["Which_Force"], labels["Which_Component"]) == \
            (e["gripper"], e["force"], e["component"])
