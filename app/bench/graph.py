"""`irmkg bench graph`: how the graph reads behind the everyday requests scale with the graph's size.

The graph grows with every upload; what a request reads of it should not. For each scale K a fresh SQLite
database in a temporary directory gets the seed graph and K − 1 renamed copies of everything on the objects'
side of it — object classes and instances, their components, task classes and instances, with the triples among
them and to the shared categories, materials, grippers and forces — about a factory's graph after years of
uploads at K = 25. Then, through the real app in-process (routing, keys, queries), RUNS times each:
- a job on a known task instance, method rule (its description read from the graph; no model needed);
- an upload check (`/v1/sessions:check`) of a new motor with a Lift and one known task's force;
- a known object instance's page (`/v1/entities/{name}`).
Each answer must be the one expected (201, 200 with 9 new triples, 200). With `train_steps`, also what
learning costs at that size (`learning`)."""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import torch
from fastapi.testclient import TestClient
from sqlalchemy import func, insert, select

from app.api.app import create_app, prepare
from app.auth import keys
from app.config import Settings
from app.db.models import Entity, Triple
from app.kg import repository as repo
from app.kge.hyper import HakeConfig, TrainConfig
from app.kge.state import continue_session, train_initial
from app.kge.train import Progress
from app.models import registry
from app.models.serving import ActiveModel

GROWN = ("Object_Class", "Object_Instance", "Component_Class", "Task_Class", "Task_Instance")
NEW_MOTOR = (
    ("Stepper_Motor", "Instantiate_Object", "NEMA_34_Motor"), ("NEMA_34_Body", "Is_Component_Of", "NEMA_34_Motor"),
    ("Body", "Specify_Component", "NEMA_34_Body"), ("Metal", "Make", "NEMA_34_Body"),
    ("Lift_Stepper_Motor", "Instantiate_Task", "Lift_NEMA_34_Motor"), ("Lift_NEMA_34_Motor", "Include", "NEMA_34_Motor"),
    ("Lift_NEMA_34_Motor", "Which_Gripper", "Hard_Suction_Cup"), ("Lift_NEMA_34_Motor", "Which_Force", "Medium"),
    ("Lift_NEMA_34_Motor", "Which_Component", "NEMA_34_Body"))
UPLOAD = "\n".join("\t".join(t) for t in (*NEW_MOTOR, ("Lift_M4_Screw", "Which_Force", "Medium"))) + "\n"


def grow(db, scale: int, progress: Callable[[int], None] = lambda n: None) -> None:
    """Add scale − 1 renamed copies (suffix `_c1`, `_c2`, …) of the graph's object-side entities and of every
    triple that touches one; `progress(1)` after each copy."""
    with db.read() as session:
        entities = session.execute(select(Entity.id, Entity.name, Entity.type_name, Entity.session_id)).all()
        triples = session.execute(select(Triple.head_id, Triple.relation_name, Triple.tail_id, Triple.session_id)).all()
        next_id = (session.scalar(select(func.max(Entity.id))) or 0) + 1
    grown = [e for e in entities if e.type_name in GROWN]
    for k in range(1, scale):
        ids = {e.id: next_id + i for i, e in enumerate(grown)}
        next_id += len(grown)
        with db.write() as session:
            session.execute(insert(Entity), [{"id": ids[e.id], "name": f"{e.name}_c{k}", "type_name": e.type_name,
                                              "session_id": e.session_id} for e in grown])
            session.execute(insert(Triple), [{"head_id": ids.get(h, h), "relation_name": r, "tail_id": ids.get(t, t),
                                              "session_id": s} for h, r, t, s in triples if h in ids or t in ids])
        progress(1)


def requests(tokens: dict[str, str]) -> dict[str, tuple[str, str, dict, int]]:
    """name → (method, path, request keywords, status expected)."""
    client, admin = ({"Authorization": f"Bearer {tokens[r]}"} for r in ("client", "admin"))
    return {
        "job on a known task": ("POST", "/v1/jobs", {"headers": client, "json": {
            "task_instance": "Screw_M4_Screw", "method": "rule"}}, 201),
        "upload check": ("POST", "/v1/sessions:check", {"headers": {**admin, "Content-Type": "text/tab-separated-values"},
                                                         "content": UPLOAD}, 200),
        "entity page": ("GET", "/v1/entities/M4_Screw", {"headers": client}, 200),
    }


def run_graph(*, scales: list[int], runs: int, train_steps: int = 0,
              growing: Callable[[int, int], None] = lambda scale, n: None,
              timing: Callable[[int, str], None] = lambda scale, name: None,
              training: Callable[[int, Progress], None] = lambda scale, p: None) -> dict:
    threads = torch.get_num_threads()  # the app's start sets 1 for requests; a trainer process runs with these
    result: dict = {"runs": runs, "train_steps": train_steps, "torch_threads": threads, "scales": []}
    for scale in scales:
        with tempfile.TemporaryDirectory(prefix="irmkg-bench-graph-") as tmp:
            settings = Settings(data_dir=Path(tmp), database_url=None, webhook_dispatcher=False)
            db, schema = prepare(settings)  # migrated and seeded
            secret = keys.load_secret(None, settings.data_dir)
            tokens = {role: keys.create_key(db, secret, role, f"bench {role}")[1] for role in ("client", "admin")}
            started = time.perf_counter()
            grow(db, scale, lambda n: growing(scale, n))
            grown_s = time.perf_counter() - started
            with db.read() as session:
                size = {"entities": session.scalar(select(func.count()).select_from(Entity)),
                        "triples": session.scalar(select(func.count()).select_from(Triple))}
            db.dispose()
            row: dict = {"scale": scale, **size, "growing_seconds": round(grown_s, 2), "requests": {}}
            with TestClient(create_app(settings)) as client:
                for name, (method, path, kwargs, status) in requests(tokens).items():
                    timing(scale, name)
                    times = []
                    for _ in range(runs):
                        t = time.perf_counter()
                        r = client.request(method, path, **kwargs)
                        times.append(time.perf_counter() - t)
                        if r.status_code != status or (name == "upload check" and r.json()["new_triples"] != 9):
                            raise RuntimeError(f"{method} {path}: {r.status_code} {r.text[:300]}")
                    row["requests"][name] = {"method": method, "path": path, "median_ms": round(1000 * statistics.median(times), 2),
                                             "max_ms": round(1000 * max(times), 2)}
            if train_steps:
                torch.set_num_threads(threads)
                row["learning"] = learning(db, schema, train_steps, lambda p: training(scale, p))
                db.dispose()
            result["scales"].append(row)
    return result


def learning(db, schema, steps: int, progress: Callable[[Progress], None] = lambda p: None) -> dict:
    """The model's side at this size: the milliseconds a training step takes in a first model on the whole graph
    and in a continual session on the new motor of UPLOAD (under SI, over every row of the grown tables; each
    run's set-up, such as indexing the graph and the negatives' candidates, is shared out over its steps), and
    the seconds an API process takes to load the session's version before it serves (`ActiveModel.refresh`)."""
    with db.read() as session:
        triples = [tuple(t) for t in repo.all_triples(session)]
    config = TrainConfig(steps=steps)
    started = time.perf_counter()
    first = train_initial(schema, triples, HakeConfig(), config, progress=progress)
    first_s = time.perf_counter() - started
    started = time.perf_counter()
    child = continue_session(first, list(NEW_MOTOR), replace(config, seed=config.seed + 1), progress=progress)
    session_s = time.perf_counter() - started
    registry.save_version(db, child, parent=None, session_id=None, activate=True)
    started = time.perf_counter()
    if ActiveModel(db, schema).refresh() is None:
        raise RuntimeError("the stored version did not load")
    load_s = time.perf_counter() - started
    return {"steps": steps, "first_model_ms_per_step": round(1000 * first_s / steps, 1),
            "session_ms_per_step": round(1000 * session_s / steps, 1), "version_load_seconds": round(load_s, 2)}
