"""The loop the service closes, through real processes on loopback: a task on an object the graph has never
seen runs on the simulated robot; the parameters the physics let succeed come back as demonstrations; their
upload trains a new model version, which then knows the task."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import httpx

from tests.e2e.test_sim_worker_e2e import keys, wait_jobs

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "learn_from_robot.py"
# A NEMA 34 motor (1.98 kg) stands in the simulated cell but not in the seed graph. The jaw at Medium slips on
# it (one of the Table 4 failures); the hard suction cup on its flat body lifts it, as the expert would.
NEMA34 = {"task": "Lift", "object": {"class": "Stepper_Motor", "name": "Stepper_Motor_NEMA34", "components": [
    {"category": "Body", "material": "Metal", "component_class": "Stepper_Motor_Body"},
    {"category": "Head", "material": "Metal", "component_class": "Motor_Shaft"}]}}


def explicit(gripper: str, force: str, seed: int) -> dict:
    return {**NEMA34, "method": "explicit", "seed": seed, "tag": "wo-34",
            "parameters": {"gripper": gripper, "force": force, "component": "Stepper_Motor_Body"}}


def test_successes_on_an_unseen_object_become_a_model_version_that_knows_the_task(service):
    service.env["IRMKG_ACTIVATION_MIN_REM"] = "0"  # the tests' 16-dimensional model forgets more than the real one
    service.start("serve", "--port", str(service.port))
    service.wait_ready()
    client, _ = keys(service)
    admin = {"Authorization": "Bearer " + service.cli("keys", "create", "--role", "admin").stdout.strip()}
    with httpx.Client(base_url=service.url, timeout=60) as http:
        items = [explicit("Parallel_Jaw_Gripper", "Medium", 0), explicit("Hard_Suction_Cup", "Medium", 0),
                 explicit("Hard_Suction_Cup", "Medium", 1)]
        r = http.post("/v1/jobs:batch", json={"items": items}, headers=client)
        assert r.status_code == 200 and r.json()["accepted"] == 3, r.text
        jaw, cup0, cup1 = wait_jobs(http, client, [i["job"]["id"] for i in r.json()["items"]])
        assert jaw["outcome"]["success"] is False and jaw["outcome"]["failure_reason"] == "slip", jaw["outcome"]
        assert cup0["outcome"]["success"] is True and cup1["outcome"]["success"] is True, (cup0["outcome"], cup1["outcome"])

        found = http.get("/v1/demonstrations", params={"tag": "wo-34"}, headers=admin).json()
        [demo] = found["demonstrations"]
        assert (demo["task_instance"], demo["gripper"], demo["force"], demo["component"], demo["jobs"]) == (
            "Lift_Stepper_Motor_NEMA34", "Hard_Suction_Cup", "Medium", "Stepper_Motor_Body", [cup0["id"], cup1["id"]])
        assert found["unused"] == []  # the jaw failed: not a demonstration, not a conflict

        before = http.post("/v1/predictions", json={"task_instance": "Lift_Stepper_Motor_NEMA34"}, headers=client)
        assert before.status_code == 404  # the graph does not hold the task yet
        up = http.post("/v1/sessions", json={"triples": found["triples"], "note": "wo-34 demonstrations"}, headers=admin)
        assert up.status_code == 202, up.text
        deadline = time.monotonic() + 240
        while (session := http.get(f"/v1/sessions/{up.json()['id']}", headers=admin).json())["status"] in ("queued", "running"):
            assert time.monotonic() < deadline, session
            time.sleep(0.5)
        assert session["status"] == "succeeded" and session["metrics"]["activated"] is True, session
        deadline = time.monotonic() + 30
        while (p := http.post("/v1/predictions", json={"task_instance": "Lift_Stepper_Motor_NEMA34"},
                              headers=client)).json().get("model_version") != session["model_version"]:
            assert time.monotonic() < deadline, p.text
            time.sleep(0.3)
        assert p.status_code == 200 and p.json()["unseen"] == {"object": False, "task": False, "folded_in": []}
        confirmed = http.get("/v1/demonstrations", params={"tag": "wo-34"}, headers=admin).json()
        assert confirmed["demonstrations"] == [] and [c["task_instance"] for c in confirmed["confirmed"]] == [
            "Lift_Stepper_Motor_NEMA34"]


def test_the_learn_from_robot_example_closes_the_loop(service, tmp_path):
    service.env["IRMKG_ACTIVATION_MIN_REM"] = "0"
    service.start("serve", "--port", str(service.port))
    service.wait_ready()
    admin = service.cli("keys", "create", "--role", "admin").stdout.strip()
    report = tmp_path / "report.json"
    run = subprocess.run([sys.executable, str(EXAMPLE), "--server", service.url, "--admin-key", admin, "--tag", "t1",
                          "--json", str(report), "--timeout", "240"], capture_output=True, text=True, timeout=400)
    assert run.returncode == 0, run.stdout + run.stderr
    got = json.loads(report.read_text())
    cups = [j for j in got["jobs_before"] if j["method"] == "explicit"]
    assert [j["result"] for j in cups] == ["success", "success"]  # the hard cup lifts the 1.98 kg motor
    lift = next(d for d in got["demonstrations"]["demonstrations"] if d["task_instance"] == "Lift_Stepper_Motor_NEMA34")
    assert {j["job"] for j in cups} <= set(lift["jobs"])
    assert got["session"]["activated"] and got["session"]["model_version"] == 2
    assert [a["model_version"] for a in got["after"]] == [2, 2, 2]
    assert next(a for a in got["after"] if a["task"] == "Lift")["known_task"] is True
    assert len(got["jobs_after"]) == 3 and "Session 2: succeeded, model version 2 (active)" in run.stdout
