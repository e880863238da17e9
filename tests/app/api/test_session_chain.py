"""The chain of learning sessions: each continues the active model; nothing the graph accepted stays out of
later models (a version that was not activated, held-out parameters, replaced values); an activation made
while a session trained is not undone by it; one session runs at a time, in order."""

from __future__ import annotations

import app.trainer as trainer
from app.config import get_settings
from app.models import registry
from app.sessions import service
from app.trainer import run_session
from tests.app.api.test_sessions import as_json, pliers_tasks

CALIPER = [("Caliper", "Instantiate_Object", "Caliper_7"), ("Caliper_Body", "Is_Component_Of", "Caliper_7"),
           ("Metal", "Make", "Caliper_Body"), ("Body", "Specify_Component", "Caliper_Body"),
           ("Lift", "Specify_Task", "Lift_Caliper"), ("Lift_Caliper", "Instantiate_Task", "Lift_Caliper_7"),
           ("Lift_Caliper_7", "Include", "Caliper_7"), ("Lift_Caliper_7", "Which_Gripper", "Parallel_Jaw_Gripper"),
           ("Lift_Caliper_7", "Which_Force", "Weak"), ("Lift_Caliper_7", "Which_Component", "Caliper_Body")]


def lenient():
    """The gate open wide: the tests' small models (d = 16, 150 steps a session) forget more than the real
    gate allows, and what is tested here is not the gate."""
    return get_settings().model_copy(update={"activation_min_rem": 0.0})


def upload(api, rows, **extra) -> int:
    r = api.post("/v1/sessions", json={**as_json(rows), **extra}, headers=api.key("admin"))
    assert r.status_code == 202, r.text
    return r.json()["id"]


def run_next(api, settings=None) -> dict:
    sid = service.claim_next(api.app.state.db)
    assert sid is not None
    run_session(api.app.state.db, api.app.state.schema, settings or get_settings(), sid)
    return api.get(f"/v1/sessions/{sid}", headers=api.key("admin")).json()


def model_triples(api, version: int) -> set[tuple[str, str, str]]:
    return set(registry.load(api.app.state.db, version, api.app.state.schema).triples)


def test_a_rejected_version_hands_its_triples_to_the_next_session_and_activates_only_by_force(api):
    upload(api, pliers_tasks(5))
    strict = get_settings().model_copy(update={"activation_min_rem": 1.01})  # no model can pass this gate
    first = run_next(api, strict)
    assert first["status"] == "succeeded" and first["metrics"]["activated"] is False
    refused = api.get(f"/v1/models/{first['model_version']}", headers=api.key("admin")).json()
    assert refused["status"] == "rejected" and "forgets" in refused["reason"] and not refused["active"]
    r = api.post(f"/v1/models/{refused['version']}/activate", headers=api.key("admin"))
    assert r.status_code == 409 and r.json()["code"] == "model_not_activatable" and "force=true" in r.json()["detail"]

    # The next session, on another object, continues the active version 1 — and learns the pliers too.
    upload(api, CALIPER)
    second = run_next(api, lenient())
    assert second["metrics"]["activated"] is True and second["metrics"]["backlog_triples"] > 0, second["metrics"]
    learned = model_triples(api, second["model_version"])
    assert set(pliers_tasks(5)) <= learned and set(CALIPER) <= learned
    answer = api.post("/v1/predictions", json={"task_instance": "Grasp_Plier_77"}, headers=api.key("client")).json()
    assert answer["model_version"] == second["model_version"] and not answer["unseen"]["task"]

    r = api.post(f"/v1/models/{refused['version']}/activate", params={"force": "true"}, headers=api.key("admin"))
    assert r.status_code == 200 and r.json()["active"]


def test_held_out_parameters_are_learned_by_the_next_session(api):
    upload(api, pliers_tasks(5))
    first = run_next(api, get_settings().model_copy(update={"session_heldout_share": 0.5}))  # 2 of the 5 tasks
    held = {(h, r, t) for h, r, t in pliers_tasks(5) if r.startswith("Which_")} - model_triples(api, first["model_version"])
    assert first["metrics"]["heldout_triples"] == len(held) > 0
    upload(api, CALIPER)
    second = run_next(api)
    assert held <= model_triples(api, second["model_version"])


def test_a_replaced_parameter_leaves_the_model(api):
    old = ("Grasp_Cross_Saw", "Which_Gripper",
           api.get("/v1/triples", params={"head": "Grasp_Cross_Saw", "relation": "Which_Gripper"},
                   headers=api.key("client")).json()["items"][0]["tail"])
    new = (*old[:2], "Soft_Gripper" if old[2] != "Soft_Gripper" else "Parallel_Jaw_Gripper")
    assert old in model_triples(api, 1)
    upload(api, [new], replace=True)
    done = run_next(api)
    assert done["metrics"]["removed_triples"] == 1
    triples = model_triples(api, done["model_version"])
    assert new in triples and old not in triples


def test_an_activation_made_while_a_session_trains_is_not_undone(api, monkeypatch):
    upload(api, pliers_tasks(2))
    assert run_next(api, lenient())["metrics"]["activated"]  # version 2
    upload(api, CALIPER)
    real = trainer.continue_session

    def meanwhile_an_admin_rolls_back(*args, **kwargs):
        child = real(*args, **kwargs)
        assert api.post("/v1/models/1/activate", headers=api.key("admin")).status_code == 200
        return child

    monkeypatch.setattr(trainer, "continue_session", meanwhile_an_admin_rolls_back)
    done = run_next(api, lenient())
    assert done["metrics"]["activated"] is False
    assert "model version 1 was activated while it trained on version 2" in done["metrics"]["not_activated_because"]
    assert registry.active_version(api.app.state.db) == 1
    version = api.get(f"/v1/models/{done['model_version']}", headers=api.key("admin")).json()
    assert version["status"] == "ready" and version["parent_version"] == 2  # it can still be chosen by hand


def test_sessions_run_one_at_a_time_in_order(api):
    db = api.app.state.db
    a, b = upload(api, pliers_tasks(2)), upload(api, CALIPER)
    assert service.claim_next(db) == a
    assert service.claim_next(db) is None  # b waits while a runs
    run_session(db, api.app.state.schema, get_settings(), a)
    assert service.claim_next(db) == b
