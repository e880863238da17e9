"""`irmkg bench foldin`: how well fold-in answers task instances the model was never trained on.

The model is trained on the whole seed graph; then every task of a set is answered through the service's
fold-in path (describe → `Predictor.fold_in` → predict) and compared with the expert's parameters, per row
and split by whether its object is in the seed. Sets:
- `suite`: the §4.3 robot-test suite (158 tasks on 46 objects, 6 of them unknown to the graph) — what the
  simulator's Table 4 success rate follows;
- `dev`: the held-out task instances (objects in the seed) that are not in the suite: a second set for
  choosing fold-in methods without tuning on the suite.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import torch

from app.baselines.rule_report import task_spec
from app.bench.calibration import Calibration
from app.kg import views
from app.kg.describe import task_triples
from app.kge.graph import Triple
from app.kge.predict import Predictor
from app.kge.state import ModelState
from app.models.serving import Facts

ROWS = ("gripper", "force", "component", "all")
KEYS = {"Which_Gripper": "gripper", "Which_Force": "force", "Which_Component": "component"}


def heldout_items(heldout: list[Triple], exclude: set[str]) -> list[dict]:
    """Held-out task instances not in `exclude`, with their expert answers and description triples."""
    tasks = sorted({h for h, r, t in heldout if r == "Include"} - exclude)
    by_task: dict[str, list[Triple]] = {}
    task_class: dict[str, str] = {}
    for h, r, t in heldout:
        if r in ("Instantiate_Task", "Include"):
            by_task.setdefault(t if r == "Instantiate_Task" else h, []).append((h, r, t))
        if r == "Instantiate_Task":
            task_class[t] = h
    specify = {t: (h, r, t) for h, r, t in heldout if r == "Specify_Task"}
    items = []
    for name in tasks:
        expert = {KEYS[r]: t for h, r, t in heldout if h == name and r in KEYS}
        triples = ([specify[task_class[name]]] if task_class[name] in specify else []) + by_task[name]
        items.append({"task_instance": name, "object_in_seed": True, "expert": expert, "triples": triples})
    return items


def evaluate(state: ModelState, items: list[dict], *, progress: Callable[[int, int], None] | None = None) -> dict:
    """Agreement with the expert per row (known-object / unknown-object / total) and fold-in latency."""
    predictor = Predictor(state.graph, state.model, state.triples)
    facts = Facts.of(state.triples)
    known = state.graph.entity_id
    before = state.model.entity.detach().clone()
    hits = {k: dict.fromkeys(ROWS, 0) for k in ("known_object", "unknown_object", "total")}
    count = dict.fromkeys(hits, 0)
    ms: dict[str, list[float]] = {"known_object": [], "unknown_object": []}
    wrong = []
    calibration = Calibration()
    for i, item in enumerate(items):
        if "triples" in item:  # a held-out task: its description as the graph stores it
            name = item["task_instance"]
            new = [x for x in item["triples"] if x[0] not in known or x[2] not in known]
        else:  # a suite task as a job sends it: the object described, the task named from the description
            spec = task_spec(item)
            spec = type(spec)(spec.task, spec.object, None)
            name, _, new = task_triples(spec, is_known=lambda n: n in known,
                                        component_class_for=lambda *key: facts.components.get(key))
        kind = "known_object" if item["object_in_seed"] else "unknown_object"
        t0 = time.perf_counter()
        folded = predictor.fold_in(new) if new else None
        answer = (folded or predictor).predict(name, views.PARAMETER_RELATIONS)
        ms[kind].append((time.perf_counter() - t0) * 1000)
        got = [answer[r].names[0] if answer[r].names else "" for r in views.PARAMETER_RELATIONS]
        want = [item["expert"][KEYS[r]] for r in views.PARAMETER_RELATIONS]
        ok = [g == w for g, w in zip(got, want)]
        for r, w in zip(views.PARAMETER_RELATIONS, want):
            calibration.add(KEYS[r], answer[r].names, answer[r].probabilities, w)
        ok.append(all(ok))
        if not ok[-1]:
            wrong.append({"task": name, "object_in_seed": item["object_in_seed"], "predicted": got, "expert": want})
        for k in (kind, "total"):
            count[k] += 1
            for row, v in zip(ROWS, ok):
                hits[k][row] += v
        if progress:
            progress(i + 1, len(items))
    if not torch.equal(before, state.model.entity):
        raise AssertionError("fold-in changed the trained model")
    out: dict = {k: {row: hits[k][row] / count[k] for row in ROWS} | {"n": count[k]} for k in hits if count[k]}
    out["foldin_ms_p50"] = {k: statistics.median(v) for k, v in ms.items() if v}
    out["calibration"] = calibration.summary()
    out["wrong"] = wrong
    return out
