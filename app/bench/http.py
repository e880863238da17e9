"""`irmkg bench http`: throughput and latency of a real uvicorn server on loopback.

Known-task predictions against a trivial JSON endpoint of the same server (`/healthz`), with the same
client and concurrency in the same run; then fold-in predictions for objects the graph has never seen. Each
closed loop (callers back to back: saturation) and paced (callers at a set rate: the latency a client sees
at that load)."""

from __future__ import annotations

import asyncio
import os
import random
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter

import aiohttp
import httpx

from app.bench.speed import percentile

UNSEEN = [
    ("Lift", "Stepper_Motor", [("Body", "Metal"), ("Head", "Metal")]),
    ("Grasp", "Thread_Locker_Glue", [("Body", "Plastic"), ("Lid", "Plastic")]),
    ("Open", "Jar", [("Body", "Glass"), ("Lid", "Metal")]),
    ("Push", "Wire_Stripper", [("Handle", "Plastic"), ("Blade", "Metal")]),
    ("Pour", "Oil_Can", [("Body", "Metal"), ("Handle", "Metal"), ("Lid", "Plastic")]),
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


Request = tuple[str, str, dict | None]  # method, path, JSON body


def client_session(url: str, headers: dict, connections: int) -> aiohttp.ClientSession:
    # aiohttp, not httpx, drives the load: on these 2 shared cores httpx's client tops out near 400 req/s and
    # would be measured instead of the server (aiohttp reaches ~1,500 req/s against /healthz here).
    return aiohttp.ClientSession(url, headers=headers, timeout=aiohttp.ClientTimeout(total=120),
                                 connector=aiohttp.TCPConnector(limit=connections, force_close=False))


async def send(session: aiohttp.ClientSession, req: Request) -> tuple[bool, str]:
    """One request; (ok, why) — ok for a 2xx answer whose body was read completely."""
    try:
        async with session.request(req[0], req[1], json=req[2]) as r:
            await r.read()
            return r.status < 300, f"HTTP {r.status}"
    except (aiohttp.ClientError, asyncio.TimeoutError) as exc:
        return False, type(exc).__name__


def _summary(latencies: list[float], errors: Counter, elapsed: float) -> dict:
    return {"requests": len(latencies), "errors": sum(errors.values()), "error_kinds": dict(errors),
            "rps": len(latencies) / elapsed, "p50_ms": statistics.median(latencies), "p99_ms": percentile(latencies, 99)}


async def closed_loop(url: str, headers: dict, make_request, *, clients: int, seconds: float) -> dict:
    """`clients` callers, each sending its next request as soon as the last is answered: the saturation
    throughput; latency then is queueing (Little's law: clients / throughput)."""
    latencies: list[float] = []
    errors: Counter = Counter()
    deadline = time.perf_counter() + seconds
    async with client_session(url, headers, clients) as session:
        async def caller(seed: int):
            rng = random.Random(seed)
            while time.perf_counter() < deadline:
                req = make_request(rng)
                t = time.perf_counter()
                ok, why = await send(session, req)
                latencies.append((time.perf_counter() - t) * 1000)
                if not ok:
                    errors[why] += 1

        start = time.perf_counter()
        await asyncio.gather(*(caller(i) for i in range(clients)))
        return _summary(latencies, errors, time.perf_counter() - start)


async def paced(url: str, headers: dict, make_request, *, clients: int, rate: float, seconds: float) -> dict:
    """`clients` callers sending `rate` requests/s in all, each on its own fixed schedule (an MES cell asking
    at its own pace). A request's latency counts from when it was due, so a late answer also delays — and is
    charged to — the requests queued behind it (no coordinated omission)."""
    latencies: list[float] = []
    errors: Counter = Counter()
    interval = clients / rate
    async with client_session(url, headers, clients) as session:
        start = time.perf_counter()

        async def caller(seed: int):
            rng = random.Random(seed)
            due = start + rng.uniform(0, interval)
            while due < start + seconds:
                if (wait := due - time.perf_counter()) > 0:
                    await asyncio.sleep(wait)
                ok, why = await send(session, make_request(rng))
                latencies.append((time.perf_counter() - due) * 1000)
                if not ok:
                    errors[why] += 1
                due += interval

        await asyncio.gather(*(caller(i) for i in range(clients)))
        out = _summary(latencies, errors, time.perf_counter() - start)
    return {**out, "offered_rps": rate}


class Server:
    """`irmkg serve` on a free loopback port for the duration of a `with` block, on a fresh data directory
    (seeded, first model trained) unless `env` names one: the figures must not depend on what an earlier run
    left in a database."""

    def __init__(self, *args: str, env: dict | None = None) -> None:
        env = dict(env or {})
        self.scratch = None if "IRMKG_DATA_DIR" in env else tempfile.TemporaryDirectory(prefix="irmkg-bench-")
        if self.scratch:
            env["IRMKG_DATA_DIR"] = self.scratch.name
        self.env = {**os.environ, **env}
        self.port = _free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.args = args
        self.procs: list[subprocess.Popen] = []

    def __enter__(self) -> Server:
        self.log = tempfile.TemporaryFile(mode="w+")  # a file, not a pipe: an undrained pipe would block logging
        proc = self.spawn("app.cli", "serve", *self.args, "--port", str(self.port))
        deadline = time.monotonic() + 1800  # the first start trains the first model
        while time.monotonic() < deadline:
            try:
                if httpx.get(self.url + "/readyz", timeout=2).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            if proc.poll() is not None:
                self.log.seek(0)
                tail = self.log.read()[-3000:]
                self.__exit__(None, None, None)
                raise RuntimeError("the server exited:\n" + tail)
            time.sleep(0.3)
        self.__exit__(None, None, None)  # never leave a half-started server behind
        raise RuntimeError("the server did not become ready in 1800 s")

    def spawn(self, module: str, *args: str, env: dict | None = None) -> subprocess.Popen:
        # Its own process group: stopping it can then reach the trainer and workers it started, too.
        proc = subprocess.Popen([sys.executable, "-m", module, *args], env={**self.env, **(env or {})},
                                stdout=self.log, stderr=subprocess.STDOUT, text=True, start_new_session=True)
        self.procs.append(proc)
        return proc

    def key(self, role: str, name: str) -> str:
        return subprocess.run([sys.executable, "-m", "app.cli", "keys", "create", "--role", role, "--name", name],
                              env=self.env, capture_output=True, text=True, check=True).stdout.strip()

    def __exit__(self, *exc) -> None:
        for p in reversed(self.procs):
            p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=90)  # serve gives its trainer up to 60 s to leave a session cleanly
            except subprocess.TimeoutExpired:
                pass
            try:
                os.killpg(p.pid, signal.SIGKILL)  # whatever of its group is still there
            except ProcessLookupError:
                pass
            p.wait()
        self.log.close()
        if self.scratch:
            self.scratch.cleanup()


def run_http(*, concurrency: int = 32, seconds: float = 15.0, rate: float = 160.0, foldin_rate: float = 8.0,
             workers: int = 1, env: dict | None = None) -> dict:
    """Start `irmkg serve --no-trainer --no-worker` on a free loopback port, measure, stop it.

    Closed loop (saturation): /healthz, then known-task predictions, then fold-ins, `concurrency` callers each.
    Paced: the same `concurrency` callers at `rate` (known tasks) and `foldin_rate` (unseen objects) in all.
    All callers share one key, so the per-key rate limit is off: it would measure the limit, not the server."""
    env = {"IRMKG_RATE_LIMIT_PER_S": "0", **(env or {})}
    with Server("--no-trainer", "--no-worker", "--workers", str(workers), env=env) as server:
        url = server.url
        headers = {"Authorization": f"Bearer {server.key('client', 'bench http')}"}
        tasks = [t["head"] for t in httpx.get(url + "/v1/triples", params={"relation": "Which_Gripper", "limit": 1000},
                                               headers=headers).json()["items"]]
        known_request = lambda rng: ("POST", "/v1/predictions", {"task_instance": rng.choice(tasks)})  # noqa: E731
        run = lambda make, **kw: asyncio.run(closed_loop(url, headers, make, clients=concurrency, seconds=seconds, **kw))  # noqa: E731
        baseline = run(lambda rng: ("GET", "/healthz", None))
        known = run(known_request)
        foldin = run(unseen_request)
        pace = lambda make, r: asyncio.run(paced(url, headers, make, clients=concurrency, rate=r, seconds=seconds))  # noqa: E731
        known_paced, foldin_paced = pace(known_request, rate), pace(unseen_request, foldin_rate)
    return {"predict_rps": known["rps"], "baseline_rps": baseline["rps"], "ratio": known["rps"] / baseline["rps"],
            "p50_ms": known["p50_ms"], "p99_ms": known["p99_ms"], "foldin_rps": foldin["rps"],
            "foldin_p50_ms": foldin["p50_ms"], "foldin_p99_ms": foldin["p99_ms"], "baseline_p50_ms": baseline["p50_ms"],
            "baseline_p99_ms": baseline["p99_ms"],
            "closed_loop": {"baseline": baseline, "predict_known": known, "predict_foldin": foldin},
            "paced": {"predict_known": known_paced, "predict_foldin": foldin_paced},
            "errors": sum(p["errors"] for p in (baseline, known, foldin, known_paced, foldin_paced)),
            "concurrency": concurrency, "workers": workers, "seconds_per_phase": seconds}


def unseen_request(rng: random.Random) -> tuple[str, str, dict]:
    task, cls, comps = rng.choice(UNSEEN)
    name = f"Bench_{cls}_{rng.randrange(10**9)}"
    return "POST", "/v1/predictions", {"task": task, "object": {"class": cls, "name": name, "components": [
        {"category": c, "material": m} for c, m in comps]}}
