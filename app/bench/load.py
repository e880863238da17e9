"""`irmkg bench load`: many concurrent clients on loopback mixing predictions, job submissions and reads,
first on an idle service, then while a learning session trains and two sim workers execute the submitted
jobs. Reports throughput, errors and p50/p99 latency per kind of request for both phases."""

from __future__ import annotations

import asyncio
import random
import statistics
import time
from collections import defaultdict

import httpx

from app.bench.http import Server, client_session, send, unseen_request
from app.bench.speed import percentile

# (weight, kind): the request mix of a factory's MES clients and dashboards.
MIX = [(45, "predict_known"), (5, "predict_foldin"), (10, "submit_job"), (40, "read")]
READS = ["/v1/jobs?limit=20", "/v1/outcomes?limit=20", "/v1/outcomes/summary?group_by=method,task_category",
         "/v1/entities?type=Object_Class&limit=20", "/v1/triples?relation=Which_Gripper&limit=20",
         "/v1/schema", "/v1/models"]


def session_upload(n: int = 12) -> str:
    """New demonstrations for a learning session: pliers the graph has not seen, five tasks each."""
    rows = []
    for i in range(n):
        obj = f"Plier_Load_{i}"
        rows += [("Plier", "Instantiate_Object", obj), ("Plier_Handle", "Is_Component_Of", obj),
                 ("Plier_Head", "Is_Component_Of", obj)]
        for task in ("Grasp", "Lift", "Push", "Pull", "Rotate"):
            ti = f"{task}_{obj}"
            rows += [(f"{task}_Plier", "Instantiate_Task", ti), (ti, "Include", obj),
                     (ti, "Which_Gripper", "Parallel_Jaw_Gripper"), (ti, "Which_Force", "Medium"),
                     (ti, "Which_Component", "Plier_Handle")]
    return "head\trelation\ttail\n" + "".join(f"{h}\t{r}\t{t}\n" for h, r, t in rows)


async def _phase(url: str, headers: dict, tasks: list[str], *, clients: int, seconds: float, seed: int) -> dict:
    lat: dict[str, list[float]] = defaultdict(list)
    errors: dict[str, list[str]] = defaultdict(list)
    kinds = [k for w, k in MIX for _ in range(w)]
    deadline = time.perf_counter() + seconds
    async with client_session(url, headers, clients) as http:
        async def client(i: int) -> None:
            rng = random.Random(seed * 100_003 + i)
            while time.perf_counter() < deadline:
                kind = rng.choice(kinds)
                if kind == "predict_known":
                    req = ("POST", "/v1/predictions", {"task_instance": rng.choice(tasks)})
                elif kind == "predict_foldin":
                    req = unseen_request(rng)
                elif kind == "submit_job":
                    req = ("POST", "/v1/jobs", {"task_instance": rng.choice(tasks), "tag": "bench-load",
                                                "method": rng.choice(("irmkg", "rule"))})
                else:
                    req = ("GET", rng.choice(READS), None)
                t = time.perf_counter()
                ok, why = await send(http, req)
                lat[kind].append((time.perf_counter() - t) * 1000)
                if not ok:
                    errors[kind].append(why)

        start = time.perf_counter()
        await asyncio.gather(*(client(i) for i in range(clients)))
        elapsed = time.perf_counter() - start
    every = [x for v in lat.values() for x in v]
    out = {"requests": len(every), "rps": round(len(every) / elapsed, 1), "errors": sum(len(v) for v in errors.values()),
           "p50_ms": round(statistics.median(every), 1), "p99_ms": round(percentile(every, 99), 1), "kinds": {}}
    for kind, v in lat.items():
        out["kinds"][kind] = {"requests": len(v), "rps": round(len(v) / elapsed, 1), "errors": len(errors[kind]),
                              "p50_ms": round(statistics.median(v), 1), "p99_ms": round(percentile(v, 99), 1)}
    out["error_samples"] = {k: sorted(set(v))[:5] for k, v in errors.items()}
    return out


def run_load(*, clients: int = 200, seconds: float = 60.0, workers: int = 1, env: dict | None = None,
             progress=print) -> dict:
    """Idle phase, then the busy phase (a learning session training, two sim workers running jobs)."""
    # The session must outlast the busy phase; the clients share one key, so its rate limit is off here.
    env = {"IRMKG_SESSION_STEPS": "20000", "IRMKG_RATE_LIMIT_PER_S": "0", **(env or {})}
    with Server("--no-worker", "--workers", str(workers), env=env) as server:
        client_key, admin_key = server.key("client", "bench load"), server.key("admin", "bench load")
        headers = {"Authorization": f"Bearer {client_key}"}
        tasks = [t["head"] for t in httpx.get(server.url + "/v1/triples", headers=headers, params={
            "relation": "Which_Gripper", "limit": 1000}).json()["items"]]
        progress(f"idle phase: {clients} clients for {seconds:.0f} s")
        idle = asyncio.run(_phase(server.url, headers, tasks, clients=clients, seconds=seconds, seed=1))
        admin = {"Authorization": f"Bearer {admin_key}", "Content-Type": "text/tab-separated-values"}
        r = httpx.post(server.url + "/v1/sessions", content=session_upload(), headers=admin, timeout=60)
        r.raise_for_status()
        sid = r.json()["id"]
        deadline = time.monotonic() + 120
        while httpx.get(f"{server.url}/v1/sessions/{sid}", headers=admin).json()["status"] == "queued":
            if time.monotonic() > deadline:
                raise RuntimeError("the trainer did not start the learning session")
            time.sleep(0.2)
        worker_key = server.key("worker", "bench load")
        for _ in range(2):
            server.spawn("sim_worker", "work", "--server", server.url, env={"IRMKG_SIM_API_KEY": worker_key})
        progress(f"busy phase: {clients} clients for {seconds:.0f} s, a learning session training, two sim workers")
        busy = asyncio.run(_phase(server.url, headers, tasks, clients=clients, seconds=seconds, seed=2))
        session = httpx.get(f"{server.url}/v1/sessions/{sid}", headers=admin).json()
        done = httpx.get(server.url + "/v1/outcomes", headers=headers, params={"tag": "bench-load", "limit": 1}).json()
    return {"clients": clients, "workers": workers, "seconds_per_phase": seconds, "idle": idle, "busy": busy,
            "session_status_after": session["status"], "session_progress_after": session["progress"],
            "jobs_executed_during_busy_phase": done["total"]}
