"""`irmkg bench dashboard`: how long the dashboard's pages take over a large outcome history.

A fresh SQLite database in a temporary directory gets the seed graph and a synthetic history shaped like a
factory's: JOBS jobs over the graph's task instances, under TAGS work orders, by method irmkg (with three
retries, so each holds the 24 ranked alternatives a real one does), rule and explicit, one a minute. About
one in ten fails and, for method irmkg, is retried with its next alternative; a few are still queued,
cancelled or dead. Outcomes carry evidence as the sim worker posts it. Then each page is requested through
the real app in-process (routing, keys, queries, rendering) RUNS times; every answer must be 200."""

from __future__ import annotations

import random
import statistics
import tempfile
import time
from collections.abc import Callable
from datetime import UTC, datetime, timedelta
from pathlib import Path

from fastapi.testclient import TestClient
from sqlalchemy import func, insert, select, update
from sqlalchemy.orm import aliased

from app.api.app import create_app, prepare
from app.auth import keys
from app.baselines.statistical import FORCES, GRIPPERS  # the graph's five end effectors and three levels
from app.config import Settings
from app.db.models import Job, Outcome
from app.jobs.service import joint_probability
from app.kg.repository import all_triples

METHODS = (("irmkg", 0.6), ("rule", 0.3), ("explicit", 0.1))
CHUNK = 5_000  # rows per INSERT


def _tasks(db) -> list[tuple[str, str, str]]:
    """(task instance, its task category, its object's class) for every task instance of the graph."""
    with db.read() as session:
        rows = [t for t in all_triples(session) if t[1] in ("Include", "Instantiate_Object")]
    classes = {t: h for h, r, t in rows if r == "Instantiate_Object"}
    return sorted((ti, ti.split("_", 1)[0], classes.get(obj, "Unknown")) for ti, r, obj in rows if r == "Include")


def _parameters(rnd: random.Random, method: str, component: str) -> dict:
    gripper, force = rnd.choice(GRIPPERS), rnd.choice(FORCES)
    p = {"gripper": gripper, "force": force, "setpoint": {"value": 25.0, "unit": "N"}, "component": component,
         "component_category": component.rsplit("_", 1)[-1], "probabilities": None, "warnings": []}
    if method == "irmkg":
        p["probabilities"] = {k: round(rnd.uniform(0.4, 1.0), 6) for k in ("gripper", "force", "component")}
        p["alternatives"] = [{"gripper": rnd.choice(GRIPPERS), "force": rnd.choice(FORCES), "component": component,
                              "component_category": p["component_category"], "probability": round(rnd.random() / 4, 6),
                              "probabilities": {k: round(rnd.random(), 6) for k in ("gripper", "force", "component")}}
                             for _ in range(24)]
    return p


def seed_history(db, jobs: int, tags: int, seed: int, progress: Callable[[int], None]) -> None:
    """JOBS synthetic jobs and their outcomes (see the module); `progress(n)` after each chunk."""
    rnd = random.Random(seed)
    tasks = _tasks(db)
    start = datetime.now(UTC) - timedelta(minutes=jobs)
    job_rows: list[dict] = []
    outcome_rows: list[dict] = []

    def flush() -> None:
        with db.write() as session:
            session.execute(insert(Job), job_rows)
            if outcome_rows:
                session.execute(insert(Outcome), outcome_rows)
        progress(len(job_rows))
        job_rows.clear()
        outcome_rows.clear()

    job_id = 0
    while job_id < jobs:
        task, category, object_class = rnd.choice(tasks)
        method = rnd.choices([m for m, _ in METHODS], [w for _, w in METHODS])[0]
        tag = f"WO-{rnd.randrange(tags):05d}"
        component = f"{object_class}_Handle"
        retry_of = None
        for alternative in range(4 if method == "irmkg" else 1):
            job_id += 1
            when = start + timedelta(minutes=job_id)
            roll = rnd.random()
            state = "queued" if roll < 0.01 else "cancelled" if roll < 0.015 else "dead" if roll < 0.02 else "completed"
            success = rnd.random() < 0.9
            failed_and_retried = state == "completed" and not success and method == "irmkg" and alternative < 3
            parameters = _parameters(rnd, method, component)
            job_rows.append({
                "id": job_id, "state": state, "method": method, "task_category": category, "task_instance": task,
                "object_instance": None, "object_class": object_class, "description": [],
                "parameters": parameters, "joint_probability": joint_probability(parameters), "model_version": None,
                "tag": tag, "seed": 0,
                "attempts": 0 if state == "queued" else 1, "max_attempts": 3, "alternative": alternative,
                "retries": 3 - alternative if method == "irmkg" else 0, "retry_of": retry_of, "created_at": when,
                "finished_at": when if state != "queued" else None})
            if state == "completed":
                outcome_rows.append({
                    "job_id": job_id, "success": success, "failure_reason": None if success else rnd.choice(
                        ("slip", "damage", "suction_lost", "not_fastened")),
                    "message": "lifted 0.12 m" if success else "the part slipped", "worker": "cell-1", "attempt": 1,
                    "evidence": {"lift_height_m": round(rnd.uniform(0, 0.15), 4), "tilt_deg": round(rnd.uniform(0, 5), 2),
                                 "peak_contact_force_N": {component: round(rnd.uniform(5, 60), 1)}, "steps": 1450},
                    "lease_token": f"t{job_id}", "created_at": when, "method": method, "task_category": category,
                    "model_version": None, "object_class": object_class, "tag": tag, "alternative": alternative})
            if len(job_rows) >= CHUNK:
                flush()
            if not failed_and_retried or job_id >= jobs:
                break
            retry_of = job_id
    if job_rows:
        flush()
    follow_up = aliased(Job)
    with db.write() as session:  # each retried job names its follow-up, inserted after it
        session.execute(update(Job).values(retried_as=select(follow_up.id).where(follow_up.retry_of == Job.id)
                                           .scalar_subquery()).where(Job.id.in_(select(Job.retry_of)))
                        .execution_options(synchronize_session=False))


def pages(tag: str) -> dict[str, tuple[str, str]]:
    """The requests timed: name → (path with query, role)."""
    return {"outcomes": ("/dashboard", "client"), "outcomes, every try": ("/dashboard?tries=every", "client"),
            "outcomes, one work order": (f"/dashboard?tag={tag}", "client"),
            "outcomes, irmkg": ("/dashboard?method=irmkg", "client"),
            "demonstrations": ("/dashboard/demonstrations", "admin"), "learning": ("/dashboard/learning", "client")}


def run_dashboard(*, jobs: int, tags: int, runs: int, seed: int = 0,
                  seeding: Callable[[int], None] = lambda n: None,
                  timing: Callable[[str], None] = lambda name: None) -> dict:
    with tempfile.TemporaryDirectory(prefix="irmkg-bench-dashboard-") as tmp:
        settings = Settings(data_dir=Path(tmp), database_url=None, webhook_dispatcher=False)
        db, _ = prepare(settings)
        secret = keys.load_secret(None, settings.data_dir)
        tokens = {role: keys.create_key(db, secret, role, f"bench {role}")[1] for role in ("client", "admin")}
        started = time.perf_counter()
        seed_history(db, jobs, tags, seed, seeding)
        seeded_s = time.perf_counter() - started
        with db.read() as session:
            counted = {"jobs": session.scalar(select(func.count()).select_from(Job)),
                       "outcomes": session.scalar(select(func.count()).select_from(Outcome)),
                       "tags": session.scalar(select(func.count(func.distinct(Job.tag))))}
            tag = session.scalar(select(Job.tag).order_by(Job.id.desc()).limit(1))
        db.dispose()
        result: dict = {"history": counted, "seed": seed, "seeding_seconds": round(seeded_s, 2), "runs": runs,
                        "pages": {}}
        with TestClient(create_app(settings)) as client:
            for name, (path, role) in pages(tag).items():
                timing(name)
                times = []
                for _ in range(runs):
                    t = time.perf_counter()
                    r = client.get(path, headers={"Authorization": f"Bearer {tokens[role]}"})
                    times.append(time.perf_counter() - t)
                    if r.status_code != 200:
                        raise RuntimeError(f"{path}: {r.status_code} {r.text[:300]}")
                result["pages"][name] = {"path": path, "median_ms": round(1000 * statistics.median(times), 1),
                                         "max_ms": round(1000 * max(times), 1), "bytes": len(r.content)}
    return result
