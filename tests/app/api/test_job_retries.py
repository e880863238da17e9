"""Retries with the model's next alternative, through the HTTP API (in-process, real SQLite file, the tiny
trained model): what a failure rules out, where a chain stops, and how the history counts the tries."""

from __future__ import annotations

import itertools

from tests.app.api.test_jobs import claim, submit

LEVELS = ("Weak", "Medium", "Strong")


def fail(api, job_id, reason, evidence=None):
    got = claim(api).json()
    assert got["job"]["id"] == job_id
    r = api.post(f"/v1/jobs/{job_id}/outcome", headers=api.key("worker"), json={
        "lease_token": got["lease_token"], "success": reason is None, "failure_reason": reason,
        "evidence": evidence or {}})
    assert r.status_code == 201, r.text
    return api.get(f"/v1/jobs/{job_id}", headers=api.key("client")).json()


def job(api, job_id):
    return api.get(f"/v1/jobs/{job_id}", headers=api.key("client")).json()


def joint_ranking(api, task_instance):
    """The joint choices best first by the product of the prediction's own probabilities (from /v1/predictions)."""
    p = api.post("/v1/predictions", json={"task_instance": task_instance}, headers=api.key("client")).json()
    ranked = [[(a["name"], a["probability"]) for a in p[k]["alternatives"]] for k in ("gripper", "force", "component")]
    joint = sorted(itertools.product(*ranked), key=lambda c: -(c[0][1] * c[1][1] * c[2][1]))
    return [(g, f, c) for (g, _), (f, _), (c, _) in joint]


def choice(j):
    p = j["parameters"]
    return p["gripper"], p["force"], p["component"]


def test_a_crush_is_retried_with_the_best_choice_that_is_not_as_strong_on_the_same_grip(api):
    first = submit(api, {"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "retries": 2, "tag": "r"})
    assert (first["alternative"], first["retries"], first["retry_of"], first["retried_as"]) == (0, 2, None, None)
    g, f, c = choice(first)
    assert (g, f, c) == joint_ranking(api, "Grasp_Cross_Saw")[0]

    failed = fail(api, first["id"], "damage")
    assert failed["state"] == "completed" and failed["retried_as"] is not None
    second = job(api, failed["retried_as"])
    assert (second["state"], second["alternative"], second["retries"], second["retry_of"]) == ("queued", 1, 1, first["id"])
    assert (second["task_instance"], second["model_version"], second["tag"]) == ("Grasp_Cross_Saw", 1, "r")
    allowed = [x for x in joint_ranking(api, "Grasp_Cross_Saw")
               if not (x[0] == g and x[2] == c and LEVELS.index(x[1]) >= LEVELS.index(f))]
    assert choice(second) == allowed[0]
    assert second["parameters"]["setpoint"] is not None or second["parameters"]["gripper"] == "Electric_Screwdriver"
    assert set(second["parameters"]["probabilities"]) == {"gripper", "force", "component"}


def test_a_slip_rules_out_the_same_and_weaker_levels_and_a_wrong_tool_rules_out_the_tool(api):
    first = submit(api, {"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "retries": 2})
    g, f, c = choice(first)
    second = job(api, fail(api, first["id"], "slip")["retried_as"])
    g2, f2, c2 = choice(second)
    assert not (g2 == g and c2 == c and LEVELS.index(f2) <= LEVELS.index(f))
    third = job(api, fail(api, second["id"], "wrong_tool")["retried_as"])
    assert third["parameters"]["gripper"] != g2 and third["retries"] == 0 and third["retry_of"] == second["id"]
    assert not (choice(third)[0] == g and choice(third)[2] == c and LEVELS.index(choice(third)[1]) <= LEVELS.index(f))
    assert fail(api, third["id"], "slip")["retried_as"] is None  # no retries left: the chain ends failed


def test_an_under_torqued_screw_is_retried_at_a_stronger_level_by_the_evidence_the_worker_posted(api):
    first = submit(api, {"task_instance": "Screw_M10_Bolt", "method": "irmkg", "retries": 5})
    g, f, c = choice(first)
    ranking = joint_ranking(api, "Screw_M10_Bolt")
    weaker = [x for x in ranking if x[0] == g and x[2] == c and LEVELS.index(x[1]) < LEVELS.index(f)]
    assert weaker and ranking.index(weaker[0]) == 1, ("the test needs a model whose next choice is a weaker level "
                                                      f"of the same grip: {ranking[:3]}")
    measured = {"torque_limit_Nm": 5.0, "seating_torque_Nm": 9.0, "screw_turn_deg": 720.0, "clamp_torque_Nm": 4.9}
    second = job(api, fail(api, first["id"], "not_fastened", measured)["retried_as"])
    assert choice(second) == [x for x in ranking[1:] if x not in weaker][0]
    assert LEVELS.index(choice(second)[1]) > LEVELS.index(f)


def test_a_success_ends_the_chain_and_a_task_never_tried_is_not_retried(api):
    done = submit(api, {"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "retries": 3})
    assert fail(api, done["id"], None)["retried_as"] is None
    never = submit(api, {"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "retries": 3})
    assert fail(api, never["id"], "object_not_in_cell")["retried_as"] is None
    plain = submit(api, {"task_instance": "Grasp_Cross_Saw", "method": "irmkg"})
    assert fail(api, plain["id"], "slip")["retried_as"] is None
    assert claim(api).status_code == 204  # nothing was queued behind any of them


def test_retries_need_method_irmkg_and_are_bounded(api):
    for body in ({"task_instance": "Grasp_Cross_Saw", "method": "rule", "retries": 1},
                 {"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "retries": 6},
                 {"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "retries": -1}):
        r = api.post("/v1/jobs", json=body, headers=api.key("client"))
        assert r.status_code == 422 and "retries" in r.text, r.text
    assert api.get("/v1/jobs", headers=api.key("client")).json()["total"] == 0


def test_the_history_counts_every_try_and_tells_first_choices_from_alternatives(api):
    first = submit(api, {"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "retries": 1, "tag": "chain"})
    second = fail(api, first["id"], "damage")["retried_as"]
    fail(api, second, None)
    summary = api.get("/v1/outcomes/summary", params={"tag": "chain", "group_by": "alternative"},
                      headers=api.key("client")).json()
    assert [(g["key"]["alternative"], g["success"], g["total"]) for g in summary["groups"]] == [(0, 0, 1), (1, 1, 1)]
    first_only = api.get("/v1/outcomes", params={"tag": "chain", "alternative": 0}, headers=api.key("client")).json()
    assert [(o["job_id"], o["alternative"], o["success"]) for o in first_only["items"]] == [(first["id"], 0, False)]
    csv = api.get("/v1/outcomes/export", params={"tag": "chain"}, headers=api.key("client")).text.splitlines()
    header = csv[0].split(",")
    assert [row.split(",")[header.index("alternative")] for row in csv[1:]] == ["0", "1"]


def test_a_retry_is_claimed_before_the_jobs_submitted_after_its_task_began(api):
    first = submit(api, {"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "retries": 2})
    later = [submit(api, {"task_instance": "Grasp_Cross_Saw", "method": "rule"})["id"] for _ in range(3)]
    follow_up = fail(api, first["id"], "slip")["retried_as"]
    assert follow_up > max(later)
    order = [claim(api).json()["job"]["id"] for _ in range(4)]
    assert order == [follow_up, *later]


def test_a_job_shows_the_alternatives_its_retries_may_still_try_and_lists_leave_them_out(api):
    first = submit(api, {"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "retries": 2})
    left = job(api, first["id"])["alternatives_left"]
    ranking = joint_ranking(api, "Grasp_Cross_Saw")
    assert [(a["gripper"], a["force"], a["component"]) for a in left][:3] == ranking[1:4]
    assert len(left) == min(24, len(ranking) - 1) and set(left[0]) == {"gripper", "force", "component", "probability"}
    assert [a["probability"] for a in left] == sorted((a["probability"] for a in left), reverse=True)
    second = job(api, fail(api, first["id"], "slip")["retried_as"])
    assert (second["alternatives_left"][0]["gripper"], second["alternatives_left"][0]["force"],
            second["alternatives_left"][0]["component"]) != choice(second) and len(second["alternatives_left"]) < len(left)
    assert job(api, first["id"])["alternatives_left"] == []  # it has ended: its follow-up holds what is left
    assert fail(api, second["id"], None)["alternatives_left"] == []  # a success ends the chain: nothing is left to try
    plain = submit(api, {"task_instance": "Grasp_Cross_Saw", "method": "irmkg"})
    assert job(api, plain["id"])["alternatives_left"] == []
    listed = api.get("/v1/jobs", headers=api.key("client")).json()["items"]
    assert all("alternatives_left" not in j for j in listed)
