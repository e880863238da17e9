"""Fault injection through real processes: sim workers SIGKILLed at random moments during a 100-job run
with three workers; every job still ends with exactly one outcome, none lost, none doubled."""

from __future__ import annotations

import random
import signal
import socket
import time

import httpx

from tests.e2e.test_sim_worker_e2e import explicit, keys, start_worker


def test_sigkilled_workers_lose_no_job_and_double_no_outcome(service):
    service.env["IRMKG_JOB_MAX_ATTEMPTS"] = "20"
    service.start("serve", "--no-trainer", "--no-worker", "--port", str(service.port))
    service.wait_ready()
    client, worker_key = keys(service)
    forces = ("Weak", "Medium", "Strong")
    with httpx.Client(base_url=service.url, timeout=60) as http:
        items = [explicit(forces[i % 3], tag="faults") for i in range(100)]
        batch = http.post("/v1/jobs:batch", json={"items": items}, headers=client).json()
        assert batch["accepted"] == 100
        ids = {i["job"]["id"] for i in batch["items"]}
        workers = [start_worker(service, worker_key, "--lease", "5") for _ in range(3)]
        name = lambda proc: f"{socket.gethostname()}-{proc.pid}"  # noqa: E731  the worker's default name
        rng = random.Random(7)
        kills, interrupted, deadline = 0, set(), time.monotonic() + 240
        while time.monotonic() < deadline:
            done = http.get("/v1/jobs", params={"tag": "faults", "state": "completed", "limit": 1}, headers=client).json()
            if done["total"] == 100:
                break
            time.sleep(rng.uniform(0.5, 2.0))
            if kills < 8:  # bounded: eight kills at random moments, each of a worker mid-job, each replaced
                leased = http.get("/v1/jobs", params={"tag": "faults", "state": "leased", "limit": 50}, headers=client).json()
                holding = {j["worker"]: j["id"] for j in leased["items"]}
                busy = [i for i, w in enumerate(workers) if name(w) in holding]
                if not busy:  # the workers are still starting (a loaded machine): try again at the next moment
                    continue
                victim = rng.choice(busy)
                job_id = holding[name(workers[victim])]
                workers[victim].send_signal(signal.SIGKILL)
                workers[victim].wait()
                if http.get(f"/v1/jobs/{job_id}", headers=client).json()["state"] == "leased":
                    interrupted.add(job_id)  # still its dead worker's: not finished just before the kill
                workers[victim] = start_worker(service, worker_key, "--lease", "5")
                kills += 1
        assert kills == 8
        jobs = http.get("/v1/jobs", params={"tag": "faults", "limit": 200}, headers=client).json()["items"]
        assert {j["id"] for j in jobs} == ids
        assert all(j["state"] == "completed" for j in jobs), [(j["id"], j["state"]) for j in jobs if j["state"] != "completed"]
        outcomes = http.get("/v1/outcomes", params={"tag": "faults", "limit": 500}, headers=client).json()
        assert outcomes["total"] == 100
        assert sorted(o["job_id"] for o in outcomes["items"]) == sorted(ids)
        # Physics, not the faults, decides: the same parameters give the same result on every attempt.
        by_force = {}
        for j in jobs:
            by_force.setdefault(j["parameters"]["force"], set()).add(j["outcome"]["success"])
        assert by_force == {"Weak": {False}, "Medium": {True}, "Strong": {True}}
        # Every job whose worker died under it ran again.
        again = {j["id"] for j in jobs if j["attempts"] > 1}
        assert interrupted and interrupted <= again, (sorted(interrupted), sorted(again))
