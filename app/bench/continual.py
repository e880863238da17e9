"""§4.2: continual learning over three sessions whose training triples cover disjoint entity subsets
(object classes split three ways; the closed vocabularies are shared), with independent test task
instances (the expert's answers for tasks the seed does not demonstrate). Metrics per Eq. 9–10:
ACC_S2(D2), ACC_S3(D3), ACC_S3(D2), FWT_S3 = ACC_S2(D3), BWT_S3 = max(0, ACC_S3(D2) − ACC_S2(D2)), REM_S3.
Entities a model has not trained on are answered through fold-in, as unseen objects are in service."""

from __future__ import annotations

import random
from collections import defaultdict
from collections.abc import Callable
from dataclasses import replace

from app.kg import views
from app.kg.schema import GraphSchema
from app.kge.graph import Triple
from app.kge.hyper import HakeConfig, TrainConfig
from app.kge.predict import Predictor
from app.kge.state import ModelState, continue_session, train_initial
from app.kge.train import Progress

PAPER = {
    "SI-HAKE": {"ACC_S2_D2": 0.701, "ACC_S3_D3": 0.941, "ACC_S3_D2": 0.963, "FWT_S3": 0.684, "BWT_S3": 0.262, "REM_S3": 1.0},
    "HAKE": {"ACC_S2_D2": 0.684, "ACC_S3_D3": 0.914, "ACC_S3_D2": 0.920, "FWT_S3": 0.663, "BWT_S3": 0.236, "REM_S3": 0.977},
}
STRUCTURE = ("Instantiate_Object", "Is_Component_Of", "Specify_Component", "Make")
PARAMETERS = views.PARAMETER_RELATIONS


def split_sessions(seed_triples: list[Triple], heldout: list[Triple], sessions: int, seed: int):
    """Training triples and test triples per session, by a seeded three-way split of the object classes."""
    obj_class = {t: h for h, r, t in seed_triples if r == "Instantiate_Object"}
    include = {h: t for h, r, t in seed_triples + heldout if r == "Include"}
    task_class_obj = {h: include[t] for h, r, t in seed_triples + heldout if r == "Instantiate_Task"}
    classes = sorted(set(obj_class.values()))
    random.Random(seed).shuffle(classes)
    group = {c: i % sessions for i, c in enumerate(classes)}
    comp_users: dict[str, list[int]] = defaultdict(list)
    for h, r, t in seed_triples:
        if r == "Is_Component_Of":
            comp_users[h].append(group[obj_class[t]])

    def session_of(h: str, r: str, t: str) -> int:
        if r == "Instantiate_Object":
            return group[h]
        if r == "Is_Component_Of":
            return group[obj_class[t]]
        if r in ("Specify_Component", "Make"):
            return min(comp_users[t])
        if r == "Specify_Task":
            return group[obj_class[task_class_obj[t]]]
        if r == "Instantiate_Task":
            return group[obj_class[include[t]]]
        return group[obj_class[include[h]]]  # Include and the parameter relations

    train: list[list[Triple]] = [[] for _ in range(sessions)]
    for x in seed_triples:
        train[session_of(*x)].append(x)
    test: list[list[Triple]] = [[] for _ in range(sessions)]
    for x in heldout:
        test[session_of(*x)].append(x)
    return train, test


def evaluate(state: ModelState, session_train: list[Triple], test: list[Triple]) -> dict[tuple[str, str], bool]:
    """Per test parameter triple (task, relation): whether the model's top answer is the expert's."""
    known = set(state.graph.entity_id)
    structure = [x for x in session_train if x[1] in STRUCTURE] + [x for x in test if x[1] not in PARAMETERS]
    unknown = [x for x in structure if x[0] not in known or x[2] not in known]
    folded = Predictor(state.graph, state.model, state.triples).fold_in(unknown)
    labels = {(h, r): t for h, r, t in test if r in PARAMETERS}
    out = {}
    for task in sorted({h for h, _ in labels}):
        answer = folded.predict(task, PARAMETERS)
        for r in PARAMETERS:
            out[(task, r)] = bool(answer[r].names) and answer[r].names[0] == labels[(task, r)]
    return out


def acc(result: dict) -> float:
    return sum(result.values()) / len(result) if result else 0.0


def run_continual(
    schema: GraphSchema,
    seed_triples: list[Triple],
    heldout: list[Triple],
    hake: HakeConfig,
    training: TrainConfig,
    *,
    seed: int = 0,
    progress: Callable[[str, Progress], None] | None = None,
) -> dict:
    train, test = split_sessions(seed_triples, heldout, 3, seed)
    out: dict = {"sessions": [{"train_triples": len(a), "test_triples": sum(x[1] in PARAMETERS for x in b)}
                              for a, b in zip(train, test)], "paper": PAPER}
    for method, strength in (("SI-HAKE", training.si_strength), ("HAKE", 0.0)):
        cfg = replace(training, si_strength=strength)
        cb = (lambda p, m=method: progress(m, p)) if progress else None
        s1 = train_initial(schema, train[0], hake, cfg, progress=cb)
        s2 = continue_session(s1, train[1], cfg, progress=cb)
        s3 = continue_session(s2, train[2], cfg, progress=cb)
        s2_d2 = evaluate(s2, train[1], test[1])
        s2_d3 = evaluate(s2, train[2], test[2])
        s3_d3 = evaluate(s3, train[2], test[2])
        s3_d2 = evaluate(s3, train[1], test[1])
        kept = [k for k, ok in s2_d2.items() if ok]
        out[method] = {
            "ACC_S2_D2": acc(s2_d2), "ACC_S3_D3": acc(s3_d3), "ACC_S3_D2": acc(s3_d2), "FWT_S3": acc(s2_d3),
            "BWT_S3": max(0.0, acc(s3_d2) - acc(s2_d2)),
            "REM_S3": sum(s3_d2[k] for k in kept) / len(kept) if kept else 0.0,
            "ACC_S1_D1": acc(evaluate(s1, train[0], test[0])),
        }
    return out
