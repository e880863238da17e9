"""`irmkg bench http`: throughput and latency of a real uvicorn server on loopback.

Known-task predictions against a trivial JSON endpoint of the same server (`/healthz`), with the same
client and concurrency in the same run; then fold-in predictions for objects the graph has never seen."""

from __future__ import annotations

import asyncio
import os
import random
import socket
import statistics
import subprocess
import sys
import tempfile
import time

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


async def _load(url: str, headers: dict, make_request, *, concurrency: int, seconds: float) -> dict:
    latencies: list[float] = []
    errors = [0]
    deadline = time.perf_counter() + seconds
    limits = httpx.Limits(max_connections=concurrency, max_keepalive_connections=concurrency)
    async with httpx.AsyncClient(base_url=url, headers=headers, timeout=30, limits=limits) as client:
        async def worker(seed: int):
            rng = random.Random(seed)
            while time.perf_counter() < deadline:
                method, path, body = make_request(rng)
                t = time.perf_counter()
                r = await client.request(method, path, json=body)
                latencies.append((time.perf_counter() - t) * 1000)
                if r.status_code != 200:
                    errors[0] += 1

        start = time.perf_counter()
        await asyncio.gather(*(worker(i) for i in range(concurrency)))
        elapsed = time.perf_counter() - start
    return {"requests": len(latencies), "errors": errors[0], "rps": len(latencies) / elapsed,
            "p50_ms": statistics.median(latencies), "p99_ms": percentile(latencies, 99)}


class Server:
    """`irmkg serve` on a free loopback port for the duration of a `with` block."""

    def __init__(self, *args: str, env: dict | None = None) -> None:
        self.env = {**os.environ, **(env or {})}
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
        proc = subprocess.Popen([sys.executable, "-m", module, *args], env={**self.env, **(env or {})},
                                stdout=self.log, stderr=subprocess.STDOUT, text=True)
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
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
        self.log.close()


def run_http(*, concurrency: int = 32, seconds: float = 15.0, env: dict | None = None) -> dict:
    """Start `irmkg serve --no-trainer --no-worker` on a free loopback port, measure, stop it."""
    with Server("--no-trainer", "--no-worker", env=env) as server:
        url = server.url
        headers = {"Authorization": f"Bearer {server.key('client', 'bench http')}"}
        tasks = [t["head"] for t in httpx.get(url + "/v1/triples", params={"relation": "Which_Gripper", "limit": 1000},
                                               headers=headers).json()["items"]]
        baseline = asyncio.run(_load(url, headers, lambda rng: ("GET", "/healthz", None), concurrency=concurrency, seconds=seconds))
        known = asyncio.run(_load(url, headers, lambda rng: ("POST", "/v1/predictions", {"task_instance": rng.choice(tasks)}),
                                  concurrency=concurrency, seconds=seconds))
        foldin = asyncio.run(_load(url, headers, unseen_request, concurrency=concurrency, seconds=seconds))
    return {"predict_rps": known["rps"], "baseline_rps": baseline["rps"], "ratio": known["rps"] / baseline["rps"],
            "p50_ms": known["p50_ms"], "p99_ms": known["p99_ms"], "foldin_rps": foldin["rps"],
            "foldin_p50_ms": foldin["p50_ms"], "foldin_p99_ms": foldin["p99_ms"], "baseline_p50_ms": baseline["p50_ms"],
            "baseline_p99_ms": baseline["p99_ms"], "errors": baseline["errors"] + known["errors"] + foldin["errors"],
            "concurrency": concurrency, "seconds_per_phase": seconds}


def unseen_request(rng: random.Random) -> tuple[str, str, dict]:
    task, cls, comps = rng.choice(UNSEEN)
    name = f"Bench_{cls}_{rng.randrange(10**9)}"
    return "POST", "/v1/predictions", {"task": task, "object": {"class": cls, "name": name, "components": [
        {"category": c, "material": m} for c, m in comps]}}
