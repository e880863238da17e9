"""Uploads → validated, stored atomically, queued → the trainer → a new model version → predictions change;
rollback; bad uploads write nothing."""

from __future__ import annotations

import pytest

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


def run_trainer_once(api, settings=None):
    app = api.app
    sid = service.claim_next(app.state.db)
    assert sid is not None
    run_session(app.state.db, app.state.schema, settings or get_settings(), sid)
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
    assert second["triple_count"] == 0 and second["status"] == "queued"
    assert counts(api) == total and first["id"] != second["id"]
    lenient = get_settings().model_copy(update={"activation_min_rem": 0.0})  # the small test model forgets more
    assert run_trainer_once(api, lenient) == first["id"]
    assert api.get(f"/v1/sessions/{first['id']}", headers=api.key("admin")).json()["metrics"]["activated"]
    versions = api.get("/v1/models", headers=api.key("client")).json()["total"]
    assert run_trainer_once(api, lenient) == second["id"]
    done = api.get(f"/v1/sessions/{second['id']}", headers=api.key("admin")).json()
    assert done["status"] == "succeeded" and done["model_version"] is None and "already holds" in done["metrics"]["nothing_new"]
    assert api.get("/v1/models", headers=api.key("client")).json()["total"] == versions


def test_malformed_tsv_lists_line_numbers_and_writes_nothing(api):
    total = counts(api)
    body = "head\trelation\ttail\nPlier\tInstantiate_Object\tPlier_78\nPlier_78\tInclude\nbad name\tMake\tX\n"
    r = api.post("/v1/sessions", content=body, headers={**api.key("admin"), "Content-Type": "text/tab-separated-values"})
    assert r.status_code == 422 and r.json()["code"] == "invalid_file"
    assert [e.split(":")[0] for e in r.json()["errors"]] == ["line 3", "line 4"]
    assert counts(api) == total


@pytest.mark.parametrize(("media_type", "sep"), [("text/tab-separated-values", "\t"), ("text/csv", ",")])
def test_a_file_saved_with_a_byte_order_mark_is_accepted(api, media_type, sep):
    body = "\ufeff" + "".join(sep.join(row) + "\n" for row in [("head", "relation", "tail"), *NEW_PLIERS])
    r = api.post("/v1/sessions", content=body.encode(), headers={**api.key("admin"), "Content-Type": media_type})
    assert r.status_code == 202, r.text
    assert r.json()["uploaded"] == len(NEW_PLIERS)


def test_schema_violations_list_the_triples_and_write_nothing(api):
    total = counts(api)
    rows = pliers_tasks(1) + [("Steel", "Make", "Plier_Handle"), ("Plier_77", "Which_Gripper", "Soft_Gripper")]
    r = api.post("/v1/sessions", json=as_json(rows), headers=api.key("admin"))
    assert r.status_code == 422 and r.json()["code"] == "schema_violation"
    assert len(r.json()["errors"]) == 2 and "'Steel' is not a Material_Class" in r.json()["errors"][0]
    assert counts(api) == total
    assert api.get("/v1/entities/Plier_77", headers=api.key("client")).status_code == 404


def test_json_uploads_name_the_failing_triple_by_its_index_for_every_kind_of_problem(api):
    rows = pliers_tasks(1)[:3] + [("Grasp_X", "Uses", "Y"), ("Steel", "Make", "Plier_Handle"),
                                  ("Plier_77", "Which_Gripper", "Soft_Gripper"), ("bad name", "Make", "X")]
    r = api.post("/v1/sessions", json=as_json(rows), headers=api.key("admin"))
    assert r.status_code == 422 and r.json()["code"] == "schema_violation"
    errors = r.json()["errors"]
    assert errors[0].startswith("triples[3]: (Grasp_X, Uses, Y): unknown relation 'Uses' (known: ")
    assert errors[1].startswith("triples[4]: (Steel, Make, Plier_Handle): 'Steel' is not a Material_Class")
    assert errors[2] == ("triples[5]: (Plier_77, Which_Gripper, Soft_Gripper): Plier_77 would be a Task_Instance here but "
                         "an Object_Instance by triples[0]: (Plier, Instantiate_Object, Plier_77)")
    assert errors[3].startswith("triples[6]: 'bad name' is not a valid entity name")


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


def test_replace_in_the_query_applies_to_a_json_body_unless_the_body_says_otherwise(api):
    old = api.get("/v1/triples", params={"head": "Grasp_Cross_Saw", "relation": "Which_Gripper"},
                  headers=api.key("client")).json()["items"][0]["tail"]
    new = "Soft_Gripper" if old != "Soft_Gripper" else "Parallel_Jaw_Gripper"
    body = {"triples": [{"head": "Grasp_Cross_Saw", "relation": "Which_Gripper", "tail": new}]}
    r = api.post("/v1/sessions", params={"replace": "true"}, json={**body, "replace": False}, headers=api.key("admin"))
    assert r.status_code == 422 and r.json()["code"] == "invalid_request"
    assert r.json()["detail"] == "replace is true in the query but false in the body; give it once, or the same in both"
    r = api.post("/v1/sessions", params={"note": "a"}, json={**body, "note": "b"}, headers=api.key("admin"))
    assert r.status_code == 422 and "note is \"a\" in the query but \"b\" in the body" in r.json()["detail"]
    r = api.post("/v1/sessions", params={"replace": "true", "note": "from the query"}, json=body, headers=api.key("admin"))
    assert r.status_code == 202, r.text
    assert r.json()["replaced"] == [["Grasp_Cross_Saw", "Which_Gripper", old]] and r.json()["note"] == "from the query"
    back = {"triples": [{"head": "Grasp_Cross_Saw", "relation": "Which_Gripper", "tail": old}], "replace": True}
    r = api.post("/v1/sessions", params={"replace": "true"}, json=back, headers=api.key("admin"))
    assert r.status_code == 202 and r.json()["replaced"] == [["Grasp_Cross_Saw", "Which_Gripper", new]]


def test_listing_sessions_by_an_unknown_status_is_refused_naming_the_statuses(api):
    r = api.get("/v1/sessions", params={"status": "bogus"}, headers=api.key("admin"))
    assert r.status_code == 422 and r.json()["code"] == "invalid_request"
    [error] = r.json()["errors"]
    assert error.startswith("query.status:") and all(s in error for s in ("loaded", "queued", "running", "succeeded", "failed"))
    seed = api.get("/v1/sessions", params={"status": "loaded"}, headers=api.key("admin")).json()
    assert seed["total"] == 1 and seed["items"][0]["kind"] == "seed"


def test_oversized_bodies_and_wrong_media_types_are_refused(api):
    big = "x" * (6 * 1024 * 1024)
    r = api.post("/v1/sessions", content=big, headers={**api.key("admin"), "Content-Type": "text/csv"})
    assert r.status_code == 413 and r.json()["code"] == "payload_too_large"
    r = api.post("/v1/sessions", content=b"\xff\xfe", headers={**api.key("admin"), "Content-Type": "text/csv"})
    assert r.status_code == 422
    r = api.post("/v1/sessions", content="a", headers={**api.key("admin"), "Content-Type": "application/xml"})
    assert r.status_code == 415


# Contradictions of the graph (the seed) that the types alone let through; each names the offending triple.
AGAINST_THE_GRAPH = [
    ([("Wrench", "Instantiate_Object", "Plier_1")],
     "a second Instantiate_Object for Plier_1 (the graph has (Plier, Instantiate_Object, Plier_1))"),
    ([("Lift_Plier_1", "Include", "Plier_2")], "a second Include for Lift_Plier_1 (the graph has (Lift_Plier_1, Include, Plier_1))"),
    ([("Wood", "Make", "Plier_Head")], "a second Make for Plier_Head (the graph has (Metal, Make, Plier_Head))"),
    ([("Body", "Specify_Component", "Plier_Head")], "a second Specify_Component for Plier_Head"),
    ([("Grasp", "Specify_Task", "Lift_Plier")], "a second Specify_Task for Lift_Plier (the graph has (Lift, Specify_Task, Lift_Plier))"),
    ([("Grasp_Plier", "Instantiate_Task", "Lift_Plier_1")], "a second Instantiate_Task for Lift_Plier_1"),
    ([("Lift_Plier_1", "Which_Component", "Saw_Blade")], "Saw_Blade is not a candidate: Lift_Plier_1 leads by Include, "
     "^Is_Component_Of to Plier_Handle, Plier_Head only"),
    ([("Lift_Plier_77", "Which_Gripper", "Soft_Gripper")], "Lift_Plier_77 has no Include triple, neither in the graph nor"),
    ([("Lift_Plier", "Instantiate_Task", "Lift_Plier_9"), ("Lift_Plier_9", "Include", "Adjustable_Wrench")],
     "Lift_Plier would lead to Wrench (Lift_Plier → Lift_Plier_9 → Adjustable_Wrench → Wrench: triples[0], triples[1]) "
     "and to Plier (Lift_Plier → Lift_Plier_1 → Plier_1 → Plier: in the graph)"),
]
# The same inside one upload, on names new to the graph. In every case the last triple is the offending one.
WITHIN_THE_UPLOAD = [
    ([("Plier", "Instantiate_Object", "Plier_90"), ("Wrench", "Instantiate_Object", "Plier_90")],
     "a second Instantiate_Object for Plier_90 (also triples[0]: (Plier, Instantiate_Object, Plier_90))"),
    ([*NEW_PLIERS, ("Plier", "Instantiate_Object", "Plier_91"), ("Lift_Plier", "Instantiate_Task", "Lift_Plier_77"),
      ("Lift_Plier_77", "Include", "Plier_77"), ("Lift_Plier_77", "Include", "Plier_91")], "a second Include for Lift_Plier_77"),
    ([("Metal", "Make", "Gadget_Body"), ("Wood", "Make", "Gadget_Body")], "a second Make for Gadget_Body"),
    ([("Body", "Specify_Component", "Gadget_Body"), ("Head", "Specify_Component", "Gadget_Body")],
     "a second Specify_Component for Gadget_Body"),
    ([("Lift", "Specify_Task", "Lift_Gadget"), ("Grasp", "Specify_Task", "Lift_Gadget")], "a second Specify_Task for Lift_Gadget"),
    ([("Lift_Plier", "Instantiate_Task", "Lift_Plier_77"), ("Grasp_Plier", "Instantiate_Task", "Lift_Plier_77")],
     "a second Instantiate_Task for Lift_Plier_77"),
    ([*NEW_PLIERS, ("Lift_Plier", "Instantiate_Task", "Lift_Plier_77"), ("Lift_Plier_77", "Include", "Plier_77"),
      ("Lift_Plier_77", "Which_Component", "Saw_Blade")], "Saw_Blade is not a candidate: Lift_Plier_77 leads by Include, "
     "^Is_Component_Of to Plier_Handle, Plier_Head only"),
    ([("Lift_Plier", "Instantiate_Task", "Lift_Plier_77"), ("Lift_Plier_77", "Which_Force", "Weak")],
     "Lift_Plier_77 has no Include triple"),
    ([("Gadget", "Instantiate_Object", "Gadget_1"), ("Widget", "Instantiate_Object", "Widget_1"),
      ("Lift_Gadget", "Instantiate_Task", "Lift_Gadget_1"), ("Lift_Gadget_1", "Include", "Gadget_1"),
      ("Lift_Gadget", "Instantiate_Task", "Lift_Gadget_2"), ("Lift_Gadget_2", "Include", "Widget_1")],
     "Lift_Gadget would lead to Widget (Lift_Gadget → Lift_Gadget_2 → Widget_1 → Widget: triples[1], triples[4], triples[5]) "
     "and to Gadget"),
]


@pytest.mark.parametrize(("rows", "expected"), AGAINST_THE_GRAPH + WITHIN_THE_UPLOAD)
def test_contradictions_are_refused_naming_the_triple_and_write_nothing(api, rows, expected):
    total = counts(api)
    r = api.post("/v1/sessions", json=as_json(rows), headers=api.key("admin"))
    assert r.status_code == 422, r.text
    assert r.json()["code"] == "schema_violation"
    [error] = r.json()["errors"]
    assert error.startswith(f"triples[{len(rows) - 1}]: ({', '.join(rows[-1])}): ") and expected in error, error
    assert counts(api) == total


def test_the_components_of_an_object_new_in_the_upload_are_its_candidates(api):
    rows = [*NEW_PLIERS, ("Lift_Plier", "Instantiate_Task", "Lift_Plier_77"), ("Lift_Plier_77", "Include", "Plier_77"),
            ("Lift_Plier_77", "Which_Component", "Plier_Head")]
    r = api.post("/v1/sessions", json=as_json(rows), headers=api.key("admin"))
    assert r.status_code == 202, r.text
    # … and a later upload may name them, the object and its components now being in the graph.
    rows = [("Lift_Plier", "Instantiate_Task", "Lift_Plier_78"), ("Lift_Plier_78", "Include", "Plier_77"),
            ("Lift_Plier_78", "Which_Component", "Plier_Handle")]
    assert api.post("/v1/sessions", json=as_json(rows), headers=api.key("admin")).status_code == 202


def test_an_upload_can_be_checked_first_with_the_same_answers_and_nothing_stored(api):
    """POST /v1/sessions:check: a dry run of an upload. It refuses what the upload refuses, in the same words,
    and otherwise says what the upload would add. Nothing is written and no session starts."""
    admin = api.key("admin")
    before = (counts(api), api.get("/v1/sessions", headers=admin).json()["total"])
    rows = pliers_tasks(2) + [("Plier", "Instantiate_Object", "Plier_1")]  # the last one the graph has already
    r = api.post("/v1/sessions:check", json=as_json(rows), headers=admin)
    assert r.status_code == 200, r.text
    assert r.json() == {"triples": len(rows), "new_triples": len(rows) - 1, "replaces": [],
                        "new_entities": {"Object_Instance": 1, "Task_Class": 1, "Task_Instance": 2}}  # Lift_Plier is new
    tsv = "head\trelation\ttail\n" + "".join(f"{h}\t{rel}\t{t}\n" for h, rel, t in rows)
    r = api.post("/v1/sessions:check", content=tsv, headers={**admin, "Content-Type": "text/tab-separated-values"})
    assert r.status_code == 200 and r.json()["new_triples"] == len(rows) - 1
    # refused as the upload is, word for word
    bad = as_json(rows + [("Steel", "Make", "Plier_Handle"), ("Grasp_Plier_77", "Which_griper", "Soft_Gripper")])
    checked, uploaded = (api.post(path, json=bad, headers=admin) for path in ("/v1/sessions:check", "/v1/sessions"))
    assert checked.status_code == uploaded.status_code == 422
    assert {k: v for k, v in checked.json().items() if k != "request_id"} == \
        {k: v for k, v in uploaded.json().items() if k != "request_id"}
    assert "(did you mean Which_Gripper?)" in checked.json()["errors"][1]
    # a parameter the graph has otherwise: 409 as for the upload, and with replace=true what it would replace
    contradicting = as_json([("Grasp_Cross_Saw", "Which_Force", "Strong")] * 2)  # a repeated line counts once
    assert api.post("/v1/sessions:check", json=contradicting, headers=admin).status_code == 409
    r = api.post("/v1/sessions:check", json=contradicting, params={"replace": "true"}, headers=admin)
    graph = api.get("/v1/triples", params={"head": "Grasp_Cross_Saw", "relation": "Which_Force"}, headers=api.key("client"))
    assert graph.json()["items"][0]["tail"] != "Strong"
    assert r.status_code == 200 and r.json()["new_triples"] == 1
    assert r.json()["replaces"] == [["Grasp_Cross_Saw", "Which_Force", graph.json()["items"][0]["tail"]]]
    assert (counts(api), api.get("/v1/sessions", headers=admin).json()["total"]) == before
    assert api.get("/v1/entities/Plier_77", headers=api.key("client")).status_code == 404
    assert api.post("/v1/sessions:check", json=as_json(rows), headers=api.key("client")).status_code == 403


def test_a_running_session_says_how_long_it_is_estimated_to_need_still(api):
    from datetime import UTC, datetime, timedelta

    from sqlalchemy import update

    from app.db.models import LearningSession

    r = api.post("/v1/sessions", json=as_json(pliers_tasks(2)), headers=api.key("admin"))
    sid = r.json()["id"]
    assert r.json()["eta_s"] is None  # queued
    assert service.claim_next(api.app.state.db) == sid
    assert api.get(f"/v1/sessions/{sid}", headers=api.key("admin")).json()["eta_s"] is None  # no progress yet
    now = datetime.now(UTC)
    with api.app.state.db.write() as s:  # 1% done: the pace would be mostly the session's start
        s.execute(update(LearningSession).where(LearningSession.id == sid).values(progress=0.01, heartbeat_at=now))
    assert api.get(f"/v1/sessions/{sid}", headers=api.key("admin")).json()["eta_s"] is None  # 40% done 60 s after it started, its last heartbeat 10 s ago: 90 − 10 = 80 s to go
    with api.app.state.db.write() as s:
        s.execute(update(LearningSession).where(LearningSession.id == sid).values(
            progress=0.4, started_at=now - timedelta(seconds=70), heartbeat_at=now - timedelta(seconds=10)))
    body = api.get(f"/v1/sessions/{sid}", headers=api.key("admin")).json()
    assert body["status"] == "running" and 50 < body["eta_s"] <= 80
    with api.app.state.db.write() as s:  # a heartbeat long overdue: never a negative estimate
        s.execute(update(LearningSession).where(LearningSession.id == sid).values(heartbeat_at=now - timedelta(seconds=65)))
    assert api.get(f"/v1/sessions/{sid}", headers=api.key("admin")).json()["eta_s"] == 0.0
