"""MES integration end to end through real processes on loopback: `irmkg serve` (with its local sim
worker and its webhook dispatcher) runs a job submitted with an Idempotency-Key, and a webhook receiver
gets a signed job.completed; the example MES client runs a work order the same way."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest

from app.webhooks import signing
from tests.e2e.conftest import Service
from tests.webhook_receiver import Receiver

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "mes_client.py"
MOTOR_STRONG = {"task": "Lift", "method": "explicit", "object": {
    "class": "Stepper_Motor", "name": "Stepper_Motor_NEMA23_76", "components": [
        {"category": "Body", "material": "Metal", "component_class": "Stepper_Motor_Body"},
        {"category": "Head", "material": "Metal", "component_class": "Motor_Shaft"}]},
    "parameters": {"gripper": "Parallel_Jaw_Gripper", "force": "Strong", "component": "Stepper_Motor_Body"}}


@pytest.fixture(scope="module")
def mes(tmp_path_factory):
    """One real `irmkg serve` (local sim worker, webhook dispatcher) for this module, with an admin and a client key."""
    service = Service(tmp_path_factory.mktemp("mes"))
    service.env["IRMKG_WEBHOOK_POLL_S"] = "0.2"
    service.env["IRMKG_WEBHOOK_ALLOW_NETWORKS"] = '["127.0.0.0/8"]'  # the test receiver is on loopback
    service.start("serve", "--no-trainer", "--port", str(service.port))
    try:
        service.wait_ready()
        admin = service.cli("keys", "create", "--role", "admin").stdout.strip()
        client = service.cli("keys", "create", "--role", "client").stdout.strip()
        yield service, admin, client
    finally:
        service.stop()


def test_a_completed_job_reaches_the_registered_receiver_signed(mes):
    service, admin, client = mes
    with Receiver() as receiver, httpx.Client(base_url=service.url, timeout=60) as http:
        hook = http.post("/v1/webhooks", json={"url": receiver.url, "events": ["job.completed"]},
                         headers={"Authorization": f"Bearer {admin}"})
        assert hook.status_code == 201, hook.text
        receiver.secret = hook.json()["secret"]
        headers = {"Authorization": f"Bearer {client}", "Idempotency-Key": "wo-1-task-1"}
        first = http.post("/v1/jobs", json=MOTOR_STRONG, headers=headers)
        retry = http.post("/v1/jobs", json=MOTOR_STRONG, headers=headers)
        assert first.status_code == retry.status_code == 201 and retry.content == first.content
        job_id = first.json()["id"]
        [got] = receiver.wait_for(lambda r: len(r) >= 1, timeout=180)
        assert http.delete(f"/v1/webhooks/{hook.json()['id']}", headers={"Authorization": f"Bearer {admin}"}).status_code == 204
    assert got["invalid"] is None, got["invalid"]
    signing.verify(receiver.secret, got["headers"], got["body"])
    event = got["event"]
    assert event["type"] == "job.completed" and event["data"]["job_id"] == job_id
    assert event["data"]["outcome"]["success"] is True and event["data"]["outcome"]["evidence"]["lift_height_m"] >= 0.10


def test_the_example_mes_client_runs_a_work_order(mes):
    service, admin, client = mes
    run = subprocess.run([sys.executable, str(EXAMPLE), "--server", service.url, "--admin-key", admin,
                          "--client-key", client, "--work-order", "WO-E2E", "--method", "rule", "--timeout", "240"],
                         capture_output=True, text=True, timeout=300, env=service.env)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "the retry was replayed" in run.stdout and "work order WO-E2E:" in run.stdout
    assert run.stdout.count("job.completed: job") == 5 and "rejected" not in run.stderr
    assert "object_not_in_cell" not in run.stdout  # the new motor is in the simulated cell, only not in the graph
    with httpx.Client(base_url=service.url, timeout=60) as http:
        jobs = http.get("/v1/jobs", params={"tag": "WO-E2E"}, headers={"Authorization": f"Bearer {client}"}).json()
        assert jobs["total"] == 5  # the retried submission did not queue the work order twice
        hooks = http.get("/v1/webhooks", headers={"Authorization": f"Bearer {admin}"}).json()
        assert hooks["total"] == 0  # the client cleaned up
    # A work order the service refuses (a tag padded with a space, as a fixed-width MES field may be): every task
    # says why, and the client fails.
    run = subprocess.run([sys.executable, str(EXAMPLE), "--server", service.url, "--admin-key", admin, "--client-key",
                          client, "--work-order", "WO-E2E ", "--task", "Lift_Plier_1", "--task", "lift_plier_1"],
                         capture_output=True, text=True, timeout=300, env=service.env)
    assert run.returncode == 1, run.stdout + run.stderr
    assert run.stderr.splitlines()[:2] == [
        "  task 0 refused: invalid_request: body.items.0.tag: the tag begins or ends with white space",
        "  task 1 refused: invalid_request: body.items.1.tag: the tag begins or ends with white space"], run.stderr
    assert "2 task(s) of the work order were refused, and did not run" in run.stderr
    # A task the model is less sure of than the MES asks (here: anything short of certain) waits for a person.
    run = subprocess.run([sys.executable, str(EXAMPLE), "--server", service.url, "--admin-key", admin, "--client-key",
                          client, "--work-order", "WO-E2E-R", "--task", "Grasp_Cross_Saw", "--review-below", "1"],
                         capture_output=True, text=True, timeout=300, env=service.env)
    assert run.returncode == 1, run.stdout + run.stderr
    [line] = [x for x in run.stdout.splitlines() if "is held for review" in x]
    assert "(Grasp_Cross_Saw) is held for review: the model's probability that all three choices are right is" in line
    assert "POST /v1/jobs/" in line and "held for review" in run.stdout.splitlines()[-1]
    assert re.search(r"parameters\) by \d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(\.\d+)?Z, or it is cancelled$", line), line
    assert "1 job(s) of the work order wait for a person's review" in run.stderr


def test_the_example_prints_each_jobs_warnings_under_its_results():
    import importlib.util

    spec = importlib.util.spec_from_file_location("mes_client", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    params = {"gripper": "Parallel_Jaw_Gripper", "force": "Medium", "setpoint": {"value": 25.0, "unit": "N"},
              "component": "Plier_Handle"}
    jobs = [{"id": 1, "task_instance": "Lift_Plier_1", "method": "irmkg", "parameters": params, "warnings": []},
            {"id": 2, "task_instance": "Screw_Plier_X", "method": "irmkg", "parameters": params,
             "warnings": ["the graph has no Screw_Plier: check that the task makes sense for the object"]}]
    printed = example.table(jobs, {}).splitlines()
    assert printed[-2:] == ["warnings:", "job 2: the graph has no Screw_Plier: check that the task makes sense for the object"]
    assert "warnings:" not in example.table(jobs[:1], {})


def test_with_retries_the_example_follows_a_failed_try_to_the_one_that_ended_the_task(mes):
    """With the tests' model the jaw at Medium slips on the NEMA 34 motor (1.98 kg, not in the graph); the
    next alternative the slip leaves lifts it."""
    service, admin, client = mes
    run = subprocess.run([sys.executable, str(EXAMPLE), "--server", service.url, "--admin-key", admin,
                          "--client-key", client, "--work-order", "WO-RETRY", "--retries", "3", "--timeout", "240"],
                         capture_output=True, text=True, timeout=300, env=service.env)
    assert run.returncode == 0, run.stdout + run.stderr
    [motor] = [line for line in run.stdout.splitlines() if "Lift_Stepper_Motor_NEMA34" in line]
    assert " ok (try 2)" in motor, run.stdout
    assert "retried as job" in run.stdout
    with httpx.Client(base_url=service.url, timeout=60) as http:
        jobs = http.get("/v1/jobs", params={"tag": "WO-RETRY", "task_instance": "Lift_Stepper_Motor_NEMA34"},
                        headers={"Authorization": f"Bearer {client}"}).json()["items"]
    first, second = sorted(jobs, key=lambda j: j["id"])
    assert first["outcome"]["failure_reason"] == "slip" and second["retry_of"] == first["id"]
    assert second["parameters"]["gripper"] in motor and second["outcome"]["success"] is True


def test_sigterm_lets_the_request_in_flight_finish_and_stops_the_dispatcher(mes):
    """Last in this module: it stops the shared service."""
    service, _, client = mes
    body = json.dumps({**MOTOR_STRONG, "tag": "in-flight"}).encode()
    half = threading.Event()

    def slow_body():
        yield body[:20]
        half.set()
        time.sleep(1.0)  # SIGTERM arrives while the request is being read
        yield body[20:]

    answer = {}

    def send():
        answer["r"] = httpx.post(service.url + "/v1/jobs", content=slow_body(), timeout=60, headers={
            "Authorization": f"Bearer {client}", "content-type": "application/json", "content-length": str(len(body))})

    sender = threading.Thread(target=send)
    sender.start()
    assert half.wait(30)
    time.sleep(0.3)
    server = service.procs[0]
    server.send_signal(signal.SIGTERM)
    sender.join(60)
    assert server.wait(timeout=60) == 0
    assert answer["r"].status_code == 201, answer["r"].text
    assert answer["r"].json()["tag"] == "in-flight"
    service.log.flush()
    service.log.seek(0)
    log = service.log.read()
    assert "webhook dispatcher stopped" in log and "Application shutdown complete" in log

