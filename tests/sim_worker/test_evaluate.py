"""`irmkg-sim evaluate`: each failure's line names the method, the task instance and (through the service) the job."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from tests.sim_worker.test_worker import Scripted

MOTOR = {"category": "Body", "class": "Stepper_Motor_Body", "material": "Metal"}


def suite_task(force: str) -> dict:
    return {"task_instance": "Lift_Stepper_Motor_NEMA23_76", "task": "Lift", "object_instance": "Stepper_Motor_NEMA23_76",
            "object_class": "Stepper_Motor", "components": [MOTOR],
            "expert": {"gripper": "Parallel_Jaw_Gripper", "force": force, "component": "Stepper_Motor_Body"}}


def evaluate(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "sim_worker", "evaluate", *args], env=env, capture_output=True,
                          text=True, timeout=300)


def test_an_offline_failure_line_names_the_task_instance(tmp_path):
    suite = tmp_path / "motor.json"
    suite.write_text(json.dumps({"name": "motor", "tasks": [suite_task("Weak"), suite_task("Strong")]}))
    done = evaluate("--suite", str(suite), "--methods", "expert", "--workers", "1")
    assert done.returncode == 0, done.stderr
    fails = [line for line in done.stdout.splitlines() if line.startswith("FAIL")]
    assert fails == [fails[0]] and fails[0].startswith("FAIL expert Lift_Stepper_Motor_NEMA23_76: slip — "), done.stdout


def test_an_offline_evaluation_runs_every_episode_under_the_given_seed(tmp_path):
    suite = tmp_path / "motor.json"
    suite.write_text(json.dumps({"name": "motor", "tasks": [suite_task("Weak")]}))
    done = evaluate("--suite", str(suite), "--methods", "expert", "--workers", "1", "--seed", "12345",
                    "--json", str(tmp_path / "out.json"))
    assert done.returncode == 0, done.stderr
    (failure,) = json.loads((tmp_path / "out.json").read_text())["failures"]
    assert failure["evidence"]["seed"] == 12345 and failure["evidence"]["placement_offset_m"] != [0.0, 0.0]


def _ok(body: dict) -> list[tuple[int, str, str]]:
    return [(200, "application/json", json.dumps(body))]


def test_a_service_failure_line_names_the_task_instance_and_the_job(tmp_path):
    job = {"id": 41, "task_instance": "Lift_Stepper_Motor_NEMA23_76", "method": "rule", "task_category": "Lift"}
    group = {"key": {"method": "rule", "task_category": "Lift", "alternative": 0}, "success": 0, "total": 1, "rate": 0.0}
    outcome = {"job_id": 41, "method": "rule", "task_category": "Lift", "alternative": 0, "failure_reason": "slip",
               "message": "the object slipped in the grip"}
    service = Scripted(routes={
        "/v1/jobs:batch": _ok({"items": [{"index": 0, "ok": True, "job": job, "error": None}], "accepted": 1, "failed": 0}),
        "/v1/outcomes/summary": _ok({"groups": [group], "overall": {"success": 0, "total": 1, "rate": 0.0}}),
        "/v1/jobs": _ok({"items": [], "total": 0}),
        "/v1/outcomes": _ok({"items": [outcome], "total": 1})})
    suite = tmp_path / "motor.json"
    suite.write_text(json.dumps({"name": "motor", "tasks": [suite_task("Weak")]}))
    try:
        done = evaluate("--suite", str(suite), "--methods", "rule", "--server", service.url, "--api-key", "irmkg_c_x",
                        "--seed", "7")
    finally:
        service.close()
    assert done.returncode == 0, done.stderr
    (batch,) = service.bodies["/v1/jobs:batch"]
    assert [i["seed"] for i in json.loads(batch)["items"]] == [7]
    assert "review_below" not in json.loads(batch)["items"][0]  # method rule: no probabilities to review
    assert "FAIL rule Lift_Stepper_Motor_NEMA23_76 (job 41): slip — the object slipped in the grip" in done.stdout.splitlines()


def test_with_retries_table4_counts_the_first_choices_and_the_recovered_tasks_are_listed(tmp_path):
    job = {"id": 41, "task_instance": "Lift_Stepper_Motor_NEMA23_76", "method": "irmkg", "task_category": "Lift"}
    retry = {**job, "id": 42, "alternative": 1, "parameters": {
        "gripper": "Parallel_Jaw_Gripper", "force": "Strong", "component": "Stepper_Motor_Body"}}
    key = {"method": "irmkg", "task_category": "Lift"}
    groups = [{"key": {**key, "alternative": 0}, "success": 0, "total": 1, "rate": 0.0},
              {"key": {**key, "alternative": 1}, "success": 1, "total": 1, "rate": 1.0}]
    failed = {"job_id": 41, "method": "irmkg", "task_category": "Lift", "alternative": 0, "success": False,
              "failure_reason": "slip", "message": "the object slipped in the grip"}
    recovered = {**failed, "job_id": 42, "alternative": 1, "success": True, "failure_reason": None, "message": "lifted"}
    service = Scripted(routes={
        "/v1/jobs:batch": _ok({"items": [{"index": 0, "ok": True, "job": job, "error": None}], "accepted": 1, "failed": 0}),
        "/v1/outcomes/summary": _ok({"groups": groups, "overall": {"success": 1, "total": 2, "rate": 0.5}}),
        "/v1/jobs": _ok({"items": [], "total": 0}),
        "/v1/jobs/42": _ok(retry),
        "/v1/outcomes": [*_ok({"items": [failed], "total": 1}), *_ok({"items": [recovered], "total": 1})]})
    suite = tmp_path / "motor.json"
    suite.write_text(json.dumps({"name": "motor", "tasks": [suite_task("Weak")]}))
    try:
        done = evaluate("--suite", str(suite), "--methods", "irmkg", "--server", service.url, "--api-key", "irmkg_c_x",
                        "--retries", "2", "--json", str(tmp_path / "out.json"))
    finally:
        service.close()
    assert done.returncode == 0, done.stderr
    (batch,) = service.bodies["/v1/jobs:batch"]
    assert [(i["retries"], i["review_below"]) for i in json.loads(batch)["items"]] == [(2, 0)]  # never held for review
    lines = done.stdout.splitlines()
    assert any(line.split()[:2] == ["Lift", "0/1"] for line in lines), done.stdout
    assert "irmkg within 2 retries: 1/1 tasks, 2 tries executed" in lines
    assert "RECOVERED irmkg Lift_Stepper_Motor_NEMA23_76 (job 42, alternative 1): Parallel_Jaw_Gripper, Strong, " \
           "Stepper_Motor_Body" in lines
    out = json.loads((tmp_path / "out.json").read_text())
    assert out["irmkg"]["Total"] == {"success": 0, "total": 1}
    assert out["within_retries"]["irmkg"]["Total"] == {"success": 1, "total": 1, "tries": 2}
