"""The sim worker end to end through real processes on loopback: `irmkg serve` with its local worker runs
submitted jobs in MuJoCo; a worker that dies mid-job loses nothing (its lease expires, the job runs again,
one outcome); workers ride out a service restart."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import httpx

MOTOR = {"task": "Lift", "object": {"class": "Stepper_Motor", "name": "Stepper_Motor_NEMA23_76", "components": [
    {"category": "Body", "material": "Metal", "component_class": "Stepper_Motor_Body"},
    {"category": "Head", "material": "Metal", "component_class": "Motor_Shaft"}]}}


def explicit(force: str, **extra) -> dict:
    return {**MOTOR, "method": "explicit", "parameters": {
        "gripper": "Parallel_Jaw_Gripper", "force": force, "component": "Stepper_Motor_Body"}, **extra}


def keys(service) -> tuple[dict, str]:
    client = service.cli("keys", "create", "--role", "client").stdout.strip()
    worker = service.cli("keys", "create", "--role", "worker").stdout.strip()
    return {"Authorization": f"Bearer {client}"}, worker


def start_worker(service, worker_key: str, *args: str) -> subprocess.Popen:
    env = {**service.env, "IRMKG_SIM_API_KEY": worker_key}
    proc = subprocess.Popen([sys.executable, "-m", "sim_worker", "work", "--server", service.url, *args], env=env,
                            stdout=service.log, stderr=subprocess.STDOUT)
    service.procs.append(proc)
    return proc


def wait_jobs(http, headers, ids, timeout=180) -> list[dict]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        jobs = [http.get(f"/v1/jobs/{i}", headers=headers).json() for i in ids]
        if all(j["state"] in ("completed", "dead") for j in jobs):
            return jobs
        time.sleep(0.5)
    raise AssertionError(f"jobs not finished: {[(j['id'], j['state']) for j in jobs]}")


def test_serve_runs_jobs_on_its_local_worker_and_the_physics_decides(service):
    service.start("serve", "--no-trainer", "--port", str(service.port))
    service.wait_ready()
    client, _ = keys(service)
    with httpx.Client(base_url=service.url, timeout=60) as http:
        items = [explicit("Weak"), explicit("Strong"), {**MOTOR, "method": "rule"}, {**MOTOR, "method": "irmkg"},
                 {"task_instance": "Lift_Plier_1", "method": "irmkg"}]
        r = http.post("/v1/jobs:batch", json={"items": [{**i, "tag": "e2e"} for i in items]}, headers=client)
        assert r.status_code == 200 and r.json()["accepted"] == 5, r.text
        ids = [i["job"]["id"] for i in r.json()["items"]]
        jobs = wait_jobs(http, client, ids)
        weak, strong, rule, irmkg, plier = (j["outcome"] for j in jobs)
        assert weak["success"] is False and weak["failure_reason"] == "slip"
        assert weak["evidence"]["lift_height_m"] < 0.05 and weak["evidence"]["setpoint"] == {"value": 15.0, "unit": "N"}
        assert strong["success"] is True and strong["evidence"]["lift_height_m"] >= 0.10
        assert jobs[2]["parameters"]["force"] == "Medium" and jobs[3]["model_version"] == 1
        for o in (rule, irmkg, plier):
            assert o["evidence"]["steps"] > 0 and o["message"]
        summary = http.get("/v1/outcomes/summary", params={"tag": "e2e", "group_by": "method"}, headers=client).json()
        assert summary["overall"]["total"] == 5
        assert {g["key"]["method"]: g["total"] for g in summary["groups"]} == {"explicit": 2, "rule": 1, "irmkg": 2}


def test_a_job_whose_worker_died_runs_again_and_ends_with_one_outcome(service):
    service.env["IRMKG_JOB_MAX_ATTEMPTS"] = "3"
    service.start("serve", "--no-trainer", "--no-worker", "--port", str(service.port))
    service.wait_ready()
    client, worker_key = keys(service)
    worker = {"Authorization": f"Bearer {worker_key}"}
    with httpx.Client(base_url=service.url, timeout=60) as http:
        job_id = http.post("/v1/jobs", json=explicit("Strong"), headers=client).json()["id"]
        # A worker takes the job and dies without a word (its lease: 5 s).
        lost = http.post("/v1/jobs/claim", json={"worker": "doomed", "lease_seconds": 5}, headers=worker).json()
        assert lost["job"]["id"] == job_id
        # A real worker process, SIGKILLed mid-run on a second batch, loses nothing either.
        batch = http.post("/v1/jobs:batch", json={"items": [explicit("Strong") for _ in range(6)]}, headers=client).json()
        ids = [i["job"]["id"] for i in batch["items"]]
        victim = start_worker(service, worker_key, "--lease", "5")
        deadline = time.monotonic() + 120
        while http.get("/v1/jobs", params={"state": "completed"}, headers=client).json()["total"] < 1:
            assert time.monotonic() < deadline, "the first worker never finished a job"
            time.sleep(0.05)
        victim.send_signal(signal.SIGKILL)
        victim.wait()
        start_worker(service, worker_key, "--lease", "5")
        jobs = wait_jobs(http, client, [job_id, *ids])
        assert all(j["state"] == "completed" for j in jobs), [(j["id"], j["state"], j["last_error"]) for j in jobs]
        first = jobs[0]
        assert first["attempts"] == 2 and first["outcome"]["success"] is True
        outcomes = http.get("/v1/outcomes", params={"limit": 100}, headers=client).json()
        assert outcomes["total"] == 7 and sorted(o["job_id"] for o in outcomes["items"]) == sorted([job_id, *ids])
        # The dead worker's late report is refused and changes nothing.
        late = http.post(f"/v1/jobs/{job_id}/outcome", headers=worker, json={
            "lease_token": lost["lease_token"], "success": False, "failure_reason": "slip", "message": "late", "evidence": {}})
        assert late.status_code == 409
        assert http.get(f"/v1/jobs/{job_id}", headers=client).json()["outcome"]["success"] is True


def test_a_worker_rides_out_a_service_restart(service):
    server = service.start("serve", "--no-trainer", "--no-worker", "--port", str(service.port))
    service.wait_ready()
    client, worker_key = keys(service)
    worker = start_worker(service, worker_key, "--lease", "10")
    time.sleep(1.0)
    server.send_signal(signal.SIGTERM)
    server.wait(timeout=60)
    time.sleep(2.0)  # the worker polls a dead service and backs off
    assert worker.poll() is None
    service.start("serve", "--no-trainer", "--no-worker", "--port", str(service.port))
    service.wait_ready()
    with httpx.Client(base_url=service.url, timeout=60) as http:
        job_id = http.post("/v1/jobs", json=explicit("Strong"), headers=client).json()["id"]
        (job,) = wait_jobs(http, client, [job_id], timeout=120)
        assert job["state"] == "completed" and job["outcome"]["success"] is True
