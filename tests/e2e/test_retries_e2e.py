"""Retries with the model's next alternative through real processes on loopback: the physics fails the first
choice on an object the graph has never seen, the service queues the next alternative the failure leaves,
the chain ends at the first success, and that success is what the demonstrations take."""

from __future__ import annotations

import httpx

from tests.e2e.test_demonstrations_e2e import NEMA34
from tests.e2e.test_sim_worker_e2e import keys, wait_jobs

LEVELS = ("Weak", "Medium", "Strong")


def chain(http, headers, first_id: int) -> list[dict]:
    """The tries of one task, in order, each finished."""
    tries, next_id = [], first_id
    while next_id is not None:
        (job,) = wait_jobs(http, headers, [next_id])
        tries.append(job)
        next_id = job["retried_as"]
    return tries


def test_a_slip_on_an_unseen_motor_is_retried_until_the_physics_lets_it_succeed(service):
    service.start("serve", "--no-trainer", "--port", str(service.port))
    service.wait_ready()
    client, _ = keys(service)
    admin = {"Authorization": "Bearer " + service.cli("keys", "create", "--role", "admin").stdout.strip()}
    with httpx.Client(base_url=service.url, timeout=60) as http:
        r = http.post("/v1/jobs", json={**NEMA34, "method": "irmkg", "retries": 5, "tag": "retry-34"}, headers=client)
        assert r.status_code == 201, r.text
        tries = chain(http, client, r.json()["id"])
        first, *rest = tries
        # The graph's stepper motors are lighter: the model's first choice, the jaw at Medium, slips on 1.98 kg.
        assert first["outcome"]["failure_reason"] == "slip", (first["parameters"], first["outcome"])
        assert first["outcome"]["evidence"]["lift_height_m"] < 0.05 and rest, first["outcome"]
        for before, after in zip(tries, rest, strict=False):
            b, a = before["parameters"], after["parameters"]
            assert (after["retry_of"], after["alternative"], after["retries"]) == (
                before["id"], before["alternative"] + 1, before["retries"] - 1)
            assert after["model_version"] == first["model_version"] and after["task_instance"] == first["task_instance"]
            if before["outcome"]["failure_reason"] == "slip":  # no weaker grip of the same tool on the same part
                assert not (a["gripper"] == b["gripper"] and a["component"] == b["component"]
                            and LEVELS.index(a["force"]) <= LEVELS.index(b["force"])), (b, a)
        *failed, last = tries
        assert [t["outcome"]["success"] for t in failed] == [False] * len(failed)
        assert last["outcome"]["success"] is True and last["retried_as"] is None, last["outcome"]
        assert last["outcome"]["evidence"]["lift_height_m"] >= 0.10

        summary = http.get("/v1/outcomes/summary", params={"tag": "retry-34", "group_by": "alternative"},
                           headers=client).json()
        assert summary["overall"] == {"success": 1, "total": len(tries), "rate": round(1 / len(tries), 4), "not_run": 0}
        assert [(g["key"]["alternative"], g["success"]) for g in summary["groups"]][0] == (0, 0)

        found = http.get("/v1/demonstrations", params={"tag": "retry-34"}, headers=admin).json()
        [demo] = found["demonstrations"]
        p = last["parameters"]
        assert (demo["task_instance"], demo["gripper"], demo["force"], demo["component"], demo["jobs"]) == (
            "Lift_Stepper_Motor_NEMA34", p["gripper"], p["force"], p["component"], [last["id"]])
