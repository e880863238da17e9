"""Uploads → validated, stored atomically, queued → the trainer → a new model version → predictions change;
rollback; bad uploads write nothing."""

from __future__ import annotations

from app.config import get_settings
from app.trainer import run_session
from app.sessions import service

NEW_PLIERS = [
    ("Plier", "Instantiate_Object", "Plier_77"), ("Plier_Handle", "Is_Component_Of", "Plier_77"),
    ("Plier_Head", "Is_Component_Of", "Plier_77"),
]


def pliers_tasks(n: int):
    rows = list(NEW_PLIERS)
    for i, (task, grip, force) in enumerate([("Grasp", "Soft_Gripper", "Weak"), ("Lift", "Soft_Gripper", "Weak"),
                                             ("Push", "Soft_Gripper", "Weak"), ("Pull", "Soft_Gripper", "Weak"),
                                             ("Rotate", "Soft_Gripper", "Weak"), ("Grasp", "Soft_Gripper", "Weak")][:n]):
        t = f"{task}_Plier_77"
        rows += [(f"{task}_Plier", "Instantiate_Task", t), (t, "Include", "Plier_77"), (t, "Which_Gripper", grip),
                 (t, "Which_Force", force), (t, "Which_Component", "Plier_Handle")]
    return list(dict.fromkeys(rows))


def as_json(rows):
    return {"triples": [{"head": h, "relation": r, "tail": t} for h, r, t in rows], "note": "test upload"}


def counts(api):
    return api.get("/v1/triples", params={"limit": 1}, headers=api.key("client")).json()["total"]


def run_trainer_once(api):
    app = api.app
    sid = service.claim_next(app.state.db)
    assert sid is not None
    run_session(app.state.db, app.state.schema, get_settings(), sid)
    return sid


def test_upload_trains_a_new_version_that_changes_predictions_and_can_be_rolled_back(api):
    before = api.post("/v1/predictions", json={"task_instance": "Lift_Plier_1"}, headers=api.key("client")).json()
    assert before["model_version"] == 1
    r = api.post("/v1/sessions", json=as_json(pliers_tasks(5)), headers=api.key("admin"))
    assert r.status_code == 202, r.text
    session = r.json()
    assert session["status"] == "queued" and session["triple_count"] > 0
    assert api.get("/v1/entities/Grasp_Plier_77", headers=api.key("client")).status_code == 200  # stored at once
    sid = run_trainer_once(api)
    done = api.get(f"/v1/sessions/{sid}", headers=api.key("admin")).json()
    assert done["status"] == "succeeded", done
    assert done["model_version"] == 2 and done["loss_curve"] and "rem" in done["metrics"]
    models = api.get("/v1/models", headers=api.key("client")).json()
    assert models["total"] == 2 and models["items"][0]["parent_version"] == 1
    if done["metrics"]["activated"]:
        after = api.post("/v1/predictions", json={"task_instance": "Grasp_Plier_77"}, headers=api.key("client")).json()
        assert after["model_version"] == 2 and not after["unseen"]["task"]
    r = api.post("/v1/models/1/activate", headers=api.key("admin"))
    assert r.status_code == 200 and r.json()["active"]
    again = api.post("/v1/predictions", json={"task_instance": "Lift_Plier_1"}, headers=api.key("client")).json()
    assert again["model_version"] == 1 and again["gripper"] == before["gripper"]
    # The graph knows Grasp_Plier_77 although version 1 was trained before it: answered by fold-in.
    folded = api.post("/v1/predictions", json={"task_instance": "Grasp_Plier_77"}, headers=api.key("client")).json()
    assert folded["model_version"] == 1 and folded["unseen"]["task"]
    assert api.post("/v1/models/99/activate", headers=api.key("admin")).status_code == 404


def test_the_same_upload_twice_is_harmless(api):
    first = api.post("/v1/sessions", json=as_json(pliers_tasks(2)), headers=api.key("admin")).json()
    total = counts(api)
    second = api.post("/v1/sessions", json=as_json(pliers_tasks(2)), headers=api.key("admin")).json()
    assert second["triple_count"] == 0 and second["status"] == "succeeded" and "nothing new" in second["note"]
    assert counts(api) == total and first["id"] != second["id"]


def test_malformed_tsv_lists_line_numbers_and_writes_nothing(api):
    total = counts(api)
    body = "head\trelation\ttail\nPlier\tInstantiate_Object\tPlier_78\nPlier_78\tInclude\nbad name\tMake\tX\n"
    r = api.post("/v1/sessions", content=body, headers={**api.key("admin"), "Content-Type": "text/tab-separated-values"})
    assert r.status_code == 422 and r.json()["code"] == "invalid_file"
    assert [e.split(":")[0] for e in r.json()["errors"]] == ["line 3", "line 4"]
    assert counts(api) == total


def test_schema_violations_list_the_triples_and_write_nothing(api):
    total = counts(api)
    rows = pliers_tasks(1) + [("Steel", "Make", "Plier_Handle"), ("Plier_77", "Which_Gripper", "Soft_Gripper")]
    r = api.post("/v1/sessions", json=as_json(rows), headers=api.key("admin"))
    assert r.status_code == 422 and r.json()["code"] == "schema_violation"
    assert len(r.json()["errors"]) == 2 and "'Steel' is not a Material_Class" in r.json()["errors"][0]
    assert counts(api) == total
    assert api.get("/v1/entities/Plier_77", headers=api.key("client")).status_code == 404


def test_a_contradicting_parameter_needs_replace(api):
    truth = api.get("/v1/triples", params={"head": "Grasp_Cross_Saw", "relation": "Which_Gripper"}, headers=api.key("client")).json()
    old = truth["items"][0]["tail"]
    new = "Soft_Gripper" if old != "Soft_Gripper" else "Parallel_Jaw_Gripper"
    body = {"triples": [{"head": "Grasp_Cross_Saw", "relation": "Which_Gripper", "tail": new}]}
    r = api.post("/v1/sessions", json=body, headers=api.key("admin"))
    assert r.status_code == 409 and r.json()["code"] == "conflicts_with_graph"
    assert f"the graph says Which_Gripper = {old}" in r.json()["errors"][0]
    r = api.post("/v1/sessions", json={**body, "replace": True}, headers=api.key("admin"))
    assert r.status_code == 202 and r.json()["replaced"] == [["Grasp_Cross_Saw", "Which_Gripper", old]]
    now = api.get("/v1/triples", params={"head": "Grasp_Cross_Saw", "relation": "Which_Gripper"}, headers=api.key("client")).json()
    assert [t["tail"] for t in now["items"]] == [new]


def test_oversized_bodies_and_wrong_media_types_are_refused(api):
    big = "x" * (6 * 1024 * 1024)
    r = api.post("/v1/sessions", content=big, headers={**api.key("admin"), "Content-Type": "text/csv"})
    assert r.status_code == 413 and r.json()["code"] == "payload_too_large"
    r = api.post("/v1/sessions", content=b"\xff\xfe", headers={**api.key("admin"), "Content-Type": "text/csv"})
    assert r.status_code == 422
    r = api.post("/v1/sessions", content="a", headers={**api.key("admin"), "Content-Type": "application/xml"})
    assert r.status_code == 415
