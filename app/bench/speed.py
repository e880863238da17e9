"""`irmkg bench speed`: training time, steps/s, a continual session's time, prediction latency for known
and folded-in task instances (p50/p99, in-process), peak memory."""

from __future__ import annotations

import random
import resource
import statistics
import time
from collections.abc import Callable

from app.kg import views
from app.kg.schema import GraphSchema
from app.kge.graph import Triple
from app.kge.hyper import HakeConfig, TrainConfig
from app.kge.predict import Predictor
from app.kge.state import continue_session, train_initial
from app.kge.train import Progress

PARAMETERS = views.PARAMETER_RELATIONS


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))]


def run_speed(
    schema: GraphSchema,
    seed_triples: list[Triple],
    heldout: list[Triple],
    hake: HakeConfig,
    training: TrainConfig,
    *,
    unseen_objects: int = 20,
    seed: int = 0,
    progress: Callable[[str, Progress], None] | None = None,
) -> dict:
    """Trains on the seed minus `unseen_objects` whole objects (they come back through fold-in)."""
    include = {h: t for h, r, t in seed_triples if r == "Include"}
    objects = sorted({t for h, r, t in seed_triples if r == "Instantiate_Object"})
    held = set(random.Random(seed).sample(objects, unseen_objects))
    touches = lambda x: x[0] in held or x[2] in held or include.get(x[0]) in held or include.get(x[2]) in held  # noqa: E731
    train_triples = [x for x in seed_triples if not touches(x)]
    t0 = time.perf_counter()
    state = train_initial(schema, train_triples, hake, training, progress=(lambda p: progress("train", p)) if progress else None)
    train_s = time.perf_counter() - t0

    predictor = Predictor(state.graph, state.model, train_triples)
    known_tasks = sorted({h for h, r, _ in train_triples if r == "Which_Gripper"})
    known_ms = []
    for task in known_tasks:
        t = time.perf_counter()
        predictor.predict(task, PARAMETERS)
        known_ms.append((time.perf_counter() - t) * 1000)

    foldin_ms = []
    known = set(state.graph.entity_id)
    for task in sorted(h for h, r, _ in seed_triples if r == "Include" and include[h] in held):
        new = [x for x in views.description_triples(task, seed_triples) if x[0] not in known or x[2] not in known]
        t = time.perf_counter()
        predictor.fold_in(new).predict(task, PARAMETERS)
        foldin_ms.append((time.perf_counter() - t) * 1000)

    # A session of new demonstrations: the held-out tasks on the objects the model knows.
    held_include = {h: t for h, r, t in heldout if r == "Include"}
    task_of = lambda x: x[2] if x[1] == "Instantiate_Task" else x[0]  # noqa: E731
    session_triples = [x for x in heldout if x[1] != "Specify_Task" and held_include.get(task_of(x)) not in held]
    session_triples += [x for x in heldout if x[1] == "Specify_Task"]
    t0 = time.perf_counter()
    continue_session(state, session_triples, training, progress=(lambda p: progress("session", p)) if progress else None)
    session_s = time.perf_counter() - t0
    return {
        "train_seconds": train_s,
        "train_steps_per_second": training.steps / train_s,
        "session_seconds": session_s,
        "session_triples": len(session_triples),
        "predict_known_ms_p50": statistics.median(known_ms),
        "predict_known_ms_p99": percentile(known_ms, 99),
        "predict_foldin_ms_p50": statistics.median(foldin_ms) if foldin_ms else None,
        "predict_foldin_ms_p99": percentile(foldin_ms, 99) if foldin_ms else None,
        "foldin_queries": len(foldin_ms),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "dim": hake.dim,
        "steps": training.steps,
    }
