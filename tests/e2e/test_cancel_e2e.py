"""Cancelling a work order while a worker executes its task, against a real `irmkg serve` on loopback: the
worker (the real sim worker's loop, in this process) hears the cancel in its heartbeat, stops the episode in
MuJoCo, posts `cancelled`, and the service ends the job without queueing a retry.

An episode takes ~0.2 s, less than a heartbeat's interval (at least 5 s / 3), so the test's episode first
waits for the stop (`long_episode`): the cancel always arrives mid-episode, as it would on a real cell."""

from __future__ import annotations

import threading
import time

import httpx

from sim_worker.worker import Worker, WorkerConfig
from tests.e2e.test_sim_worker_e2e import keys
from tests.sim_worker.test_worker import long_episode


def wait_state(http, headers, job_id: int, state: str, timeout: float = 30) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = http.get(f"/v1/jobs/{job_id}", headers=headers).json()
        if job["state"] == state:
            return job
        time.sleep(0.1)
    raise AssertionError(f"job {job_id} is {job['state']}, not {state}")


def test_a_work_order_cancelled_mid_episode_stops_its_worker_and_ends_without_a_retry(service, monkeypatch):
    long_episode(monkeypatch)
    service.start("serve", "--no-trainer", "--no-worker", "--port", str(service.port))
    service.wait_ready()
    client, worker_key = keys(service)
    worker = Worker(WorkerConfig(server=service.url, api_key=worker_key, name="cell-1", lease_s=6))  # beats every 2 s
    ran = threading.Thread(target=worker.run_one, daemon=True)
    with httpx.Client(base_url=service.url, timeout=30) as http:
        r = http.post("/v1/jobs", json={"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "retries": 2,
                                        "tag": "WO-cancel"}, headers=client)
        assert r.status_code == 201, r.text
        job_id = r.json()["id"]
        ran.start()
        wait_state(http, client, job_id, "leased")
        asked = http.post("/v1/jobs:cancel", json={"tag": "WO-cancel"}, headers=client)
        assert asked.status_code == 200 and asked.json()["cancel_requested"] == [job_id], asked.text
        started = time.monotonic()
        ran.join(30)
        assert not ran.is_alive()
        assert time.monotonic() - started < 10  # the next heartbeat (≤ 2 s) stopped it
        ended = http.get(f"/v1/jobs/{job_id}", headers=client).json()
        assert (ended["state"], ended["retried_as"], ended["outcome"]["failure_reason"]) == (
            "cancelled", None, "cancelled"), ended
        assert "stopped by a cancel request" in ended["outcome"]["message"] and ended["outcome"]["worker"] == "cell-1"
        assert http.get("/v1/jobs", params={"tag": "WO-cancel"}, headers=client).json()["total"] == 1  # no retry
        summary = http.get("/v1/outcomes/summary", params={"tag": "WO-cancel"}, headers=client).json()
        assert summary["overall"] == {"success": 0, "total": 0, "rate": None, "not_run": 1}
