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
        # per kill: the job its victim held, the victim's name and the attempt it held the job under
        kills, killed, deadline = 0, [], time.monotonic() + 240
        while time.monotonic() < deadline:
            done = http.get("/v1/jobs", params={"tag": "faults", "state": "completed", "limit": 1}, headers=client).json()
            if done["total"] == 100:
                break
            time.sleep(rng.uniform(0.5, 2.0))
            if kills < 8:  # bounded: eight kills at random moments, each of a worker mid-job, each replaced
                leased = http.get("/v1/jobs", params={"tag": "faults", "state": "leased", "limit": 50}, headers=client).json()
                holding = {j["worker"]: (j["id"], j["attempts"]) for j in leased["items"]}
                busy = [i for i, w in enumerate(workers) if name(w) in holding]
                if not busy:  # the workers are still starting (a loaded machine): try again at the next moment
                    continue
                victim = rng.choice(busy)
                killed.append((*holding[name(workers[victim])], name(workers[victim])))
                workers[victim].send_signal(signal.SIGKILL)
                workers[victim].wait()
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
        # A job whose worker was killed holding it either has that worker's outcome, under the attempt it held —
        # posted just before the kill, or in flight when it came and accepted once under its still-valid lease —
        # or ran again on another worker once the lease expired; and the kills did interrupt jobs.
        by_id = {j["id"]: j for j in jobs}
        ran_again = []
        for job_id, attempt, victim in killed:
            outcome = by_id[job_id]["outcome"]
            if outcome["worker"] == victim:
                assert outcome["attempt"] == attempt, (job_id, attempt, outcome)
            else:
                assert outcome["attempt"] > attempt and by_id[job_id]["attempts"] > attempt, (job_id, attempt, by_id[job_id])
                ran_again.append(job_id)
        assert ran_again, killed
