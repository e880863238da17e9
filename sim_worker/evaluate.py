"""Evaluations: the paper's Table 4 through the service (every method's parameters come from the service and
every episode is a job executed by the workers), the same suite offline with the expert's parameters, and the
check that the expert's parameters work in simulation on the seed task instances."""

from __future__ import annotations

import json
import time
import uuid
from collections import Counter, defaultdict
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import httpx

from sim_worker.sim.episode import run_episode
from sim_worker.world.catalog import load_world
from sim_worker.world.physics import TASKS

SUITES = {"paper-table4": Path(__file__).resolve().parent / "suites" / "paper_table4.json"}
# The paper's Table 4 (§4.3): successes of the 158 tasks with IRMKG (SI-HAKE) and with the expert rules.
PAPER_TABLE4 = {
    "irmkg": {"Grasp": 39, "Lift": 33, "Open": 5, "Pour": 5, "Push": 20, "Pull": 20, "Rotate": 25, "Squeeze": 2,
              "Screw": 4, "Total": 153},
    "rule": {"Grasp": 36, "Lift": 31, "Open": 4, "Pour": 4, "Push": 19, "Pull": 19, "Rotate": 24, "Squeeze": 2,
             "Screw": 3, "Total": 142},
}


def load_suite(name: str) -> dict:
    path = SUITES.get(name, Path(name))
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SystemExit(f"error: unknown suite {name!r} (known: {', '.join(SUITES)}, or a path)") from None


def job_request(task: dict, method: str, tag: str, seed: int = 0, retries: int = 0) -> dict:
    """A suite task as a job submission: the task on the object as the Recognition step describes it. An
    evaluation measures the model's own choices, so none of its jobs is held for review, whatever the service's
    IRMKG_JOB_REVIEW_BELOW."""
    extra = {"review_below": 0, **({"retries": retries} if retries else {})} if method == "irmkg" else {}
    return {"task": task["task"], "method": method, "tag": tag, "seed": seed, **extra,
            "object": {
        "class": task["object_class"], "name": task["object_instance"],
        "components": [{"category": c["category"], "material": c["material"], "component_class": c["class"]}
                       for c in task["components"]]}}


def table(counts: dict[str, Counter], totals: dict[str, Counter]) -> dict:
    out = {}
    for method in counts:
        rows = {t: {"success": counts[method][t], "total": totals[method][t]} for t in TASKS if totals[method][t]}
        rows["Total"] = {"success": sum(counts[method].values()), "total": sum(totals[method].values())}
        out[method] = rows
    return out


def render(result: dict, methods: Iterable[str]) -> str:
    """Table 4 (the first choices) beside the paper's; with retries, a line per method for the tasks that
    succeeded within them."""
    methods = list(methods)
    head = f"{'task':<8}" + "".join(f"{m + ' (sim)':>16}{m + ' (paper)':>16}" for m in methods)
    lines = [head]
    for t in [*TASKS, "Total"]:
        row = f"{t:<8}"
        for m in methods:
            cell = result.get(m, {}).get(t)
            paper = PAPER_TABLE4.get(m, {}).get(t)
            sim = f"{cell['success']}/{cell['total']}" if cell else "-"
            rate = f" {cell['success'] / cell['total']:.3f}" if cell and cell["total"] else ""
            row += f"{sim + rate:>16}{('' if paper is None else str(paper)):>16}"
        lines.append(row)
    for m, within in result.get("within_retries", {}).items():
        total = within["Total"]
        lines.append(f"{m} within {result['retries']} retries: {total['success']}/{total['total']} tasks, "
                     f"{total['tries']} tries executed")
    return "\n".join(lines)


@dataclass
class ServiceEvaluation:
    server: str
    api_key: str
    timeout_s: float = 900.0
    progress: Callable[[int, int], None] | None = None
    seed: int = 0  # every job's seed (0: the objects at their nominal placement)
    retries: int = 0  # method irmkg: alternatives to try after a physical failure (`retries` of a job)

    def run(self, suite: dict, methods: list[str]) -> dict:
        tag = f"{suite['name']}-{uuid.uuid4().hex[:8]}"
        headers = {"Authorization": f"Bearer {self.api_key}"}
        started = time.monotonic()
        with httpx.Client(base_url=self.server, headers=headers, timeout=120.0) as client:
            submitted, instances = 0, {}  # job id → task instance, for the failures' report
            for method in methods:
                items = [job_request(t, method, tag, self.seed, self.retries if method == "irmkg" else 0)
                         for t in suite["tasks"]]
                r = client.post("/v1/jobs:batch", json={"items": items})
                if r.status_code != 200:
                    raise SystemExit(f"error: the service refused the jobs: HTTP {r.status_code} {r.text[:400]}")
                body = r.json()
                failed = [i for i in body["items"] if not i["ok"]]
                if failed:
                    raise SystemExit(f"error: {len(failed)} {method} jobs were refused, first: {failed[0]['error']}")
                submitted += body["accepted"]
                instances.update({i["job"]["id"]: i["job"].get("task_instance") for i in body["items"] if i.get("job")})
            params = {"tag": tag, "group_by": "method,task_category,alternative"}

            def jobs(state: str) -> int:
                return client.get("/v1/jobs", params={"tag": tag, "state": state, "limit": 1}).json()["total"]

            while True:  # until every job has finished; a retry is queued in the transaction of the failure it
                # follows, so once nothing is pending nothing changes: the summary read after that is final
                dead, pending = jobs("dead"), jobs("queued") + jobs("leased")
                summary = client.get("/v1/outcomes/summary", params=params).json()
                done = summary["overall"]["total"] + summary["overall"].get("not_run", 0)  # never tried: done too
                if self.progress:
                    self.progress(done + dead, done + dead + pending)
                if pending == 0:
                    break
                if time.monotonic() - started > self.timeout_s:
                    raise SystemExit(f"error: only {done} of {submitted} outcomes after {self.timeout_s:.0f} s "
                                     "(are workers running? `irmkg-sim work`)")
                time.sleep(1.0)
            counts: dict[str, Counter] = defaultdict(Counter)
            totals: dict[str, Counter] = defaultdict(Counter)
            within: dict[str, Counter] = defaultdict(Counter)  # a chain of tries succeeds at most once
            tries: dict[str, Counter] = defaultdict(Counter)
            for g in summary["groups"]:
                method, task = g["key"]["method"], g["key"]["task_category"]
                within[method][task] += g["success"]
                tries[method][task] += g["total"]
                if g["key"]["alternative"] == 0:  # Table 4 counts the first choices
                    counts[method][task] += g["success"]
                    totals[method][task] += g["total"]
            failures = client.get("/v1/outcomes", params={"tag": tag, "success": "false", "alternative": 0,
                                                          "limit": 500}).json()
            recovered = client.get("/v1/outcomes", params={"tag": tag, "success": "true", "limit": 500}).json()["items"]
            recovered = [client.get(f"/v1/jobs/{o['job_id']}").json() for o in recovered if o["alternative"] > 0]
        result = table({m: counts[m] for m in methods}, {m: totals[m] for m in methods})
        if self.retries:
            result["retries"] = self.retries
            result["within_retries"] = {
                "irmkg": {**{t: {"success": within["irmkg"][t], "total": totals["irmkg"][t], "tries": tries["irmkg"][t]}
                             for t in TASKS if totals["irmkg"][t]},
                          "Total": {"success": sum(within["irmkg"].values()), "total": sum(totals["irmkg"].values()),
                                    "tries": sum(tries["irmkg"].values())}}} if "irmkg" in methods else {}
            result["recovered"] = [{"task_instance": j["task_instance"], "job_id": j["id"], "alternative": j["alternative"],
                                    **{k: j["parameters"][k] for k in ("gripper", "force", "component")}}
                                   for j in recovered]
        result["tag"] = tag
        result["dead_jobs"] = dead
        result["wall_seconds"] = round(time.monotonic() - started, 1)
        result["failures"] = [{"method": o["method"], "task_category": o["task_category"], "job_id": o["job_id"],
                               "task_instance": instances.get(o["job_id"]),
                               "failure_reason": o["failure_reason"], "message": o["message"]}
                              for o in failures["items"]]
        return result


def _episode(args: tuple) -> dict:
    name, task, gripper, force, component, *seed = args
    world = _world()
    r = run_episode(world.instances[name], task, gripper, force, component, *seed)
    return {"object": name, "task": task, "task_instance": f"{task}_{name}", "gripper": gripper, "force": force,
            "component": component, **r.as_dict()}


_WORLD = None


def _world():
    global _WORLD
    if _WORLD is None:
        _WORLD = load_world()
    return _WORLD


def run_local(episodes: list[tuple], workers: int,
              progress: Callable[[int, int], None] | None = None) -> list[dict]:
    """Run episodes (object, task, gripper, force, component[, seed]) in `workers` local processes (in order
    of submission in the result)."""
    out: list[dict] = []
    if workers <= 1:
        for i, e in enumerate(episodes):
            out.append(_episode(e))
            if progress:
                progress(i + 1, len(episodes))
        return out
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for i, r in enumerate(pool.map(_episode, episodes, chunksize=4)):
            out.append(r)
            if progress:
                progress(i + 1, len(episodes))
    return out


def offline_expert(suite: dict, workers: int, progress=None, seed: int = 0) -> dict:
    episodes = [(t["object_instance"], t["task"], t["expert"]["gripper"], t["expert"]["force"], t["expert"]["component"],
                 seed) for t in suite["tasks"]]
    started = time.monotonic()
    results = run_local(episodes, workers, progress)
    counts, totals = {"expert": Counter()}, {"expert": Counter()}
    for r in results:
        totals["expert"][r["task"]] += 1
        counts["expert"][r["task"]] += r["success"]
    out = table(counts, totals)
    out["wall_seconds"] = round(time.monotonic() - started, 1)
    out["failures"] = [r for r in results if not r["success"]]
    return out


def validate_seed(workers: int, progress=None) -> dict:
    """Every seed task instance with the expert's parameters, in simulation."""
    from sim_worker.labelling.seedgen import build

    tasks = build().seed_tasks
    episodes = [(t.obj.name, t.task, t.expert.gripper, t.expert.force, t.expert.component) for t in tasks]
    started = time.monotonic()
    results = run_local(episodes, workers, progress)
    wall = time.monotonic() - started
    by_task: dict[str, Counter] = defaultdict(Counter)
    for r in results:
        by_task[r["task"]]["total"] += 1
        by_task[r["task"]]["success"] += r["success"]
    ok = sum(r["success"] for r in results)
    sim_s = sum(r["evidence"].get("sim_time_s", 0.0) for r in results)
    return {"episodes": len(results), "success": ok, "rate": round(ok / len(results), 4),
            "by_task": {t: dict(c) for t, c in by_task.items()}, "wall_seconds": round(wall, 1),
            "sim_seconds": round(sim_s, 1), "real_time_factor_per_worker": round(sim_s / wall / max(1, workers), 1),
            "failures": [{k: r[k] for k in ("object", "task", "gripper", "force", "component", "failure_reason", "message")}
                         for r in results if not r["success"]]}
