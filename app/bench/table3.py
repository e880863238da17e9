"""Table 3 (paper §4.1): k-fold cross-validation over task instances. A fold holds out the three
parameter triples of a k-th of the task instances; every method is trained on the rest and answers the
held-out ones (the component among the task's object's components).

The same cross-validation over objects (`holdout="objects"`) answers the product's own question — a task on an
object nobody has shown the robot: a fold holds out a k-th of the object instances with everything about them
(their tasks, the object, the component classes and task classes nothing else uses), and each of their tasks is
described as a client would send it (`app.kg.describe.task_triples`) and folded in."""

from __future__ import annotations

import random
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from app.baselines.mln import MarkovLogicNetwork
from app.baselines.rule import rule_parameters
from app.baselines.statistical import DistributionRandom, NaiveBayes, RandomPrediction, TrainingSetMemory
from app.bench.calibration import Calibration
from app.kg import views
from app.kg.describe import task_triples
from app.kg.schema import GraphSchema
from app.kg.semantics import Parameters, TaskSpec
from app.kge.graph import Triple
from app.kge.hyper import HakeConfig, TrainConfig
from app.kge.predict import Predictor
from app.kge.state import train_initial
from app.kge.train import Progress

PAPER = {
    "SI-HAKE": {"gripper": 0.957, "force": 0.981, "component": 0.949, "all": 0.891},
    "RD": {"gripper": 0.157, "force": 0.288, "component": 0.173, "all": 0.009},
    "DRD": {"gripper": 0.571, "force": 0.602, "component": 0.536, "all": 0.175},
    "TM": {"gripper": 0.675, "force": 0.716, "component": 0.643, "all": 0.332},
    "NBC": {"gripper": 0.721, "force": 0.747, "component": 0.698, "all": 0.371},
    "MLN": {"gripper": 0.754, "force": 0.808, "component": 0.727, "all": 0.455},
}
ROWS = ("gripper", "force", "component", "all")
PARAMETERS = views.PARAMETER_RELATIONS
HOLDOUTS = ("tasks", "objects")


def folds(tasks: Sequence[str], k: int, seed: int) -> list[set[str]]:
    order = sorted(tasks)
    random.Random(seed).shuffle(order)
    return [set(order[i::k]) for i in range(k)]


def right(got: Parameters, want: Parameters) -> dict[str, bool]:
    """Per row of Table 3, whether the answer is the expert's."""
    ok = (got.gripper == want.gripper, got.force == want.force, got.component == want.component)
    return dict(zip(ROWS, (*ok, all(ok))))


def score(predicted: dict[str, Parameters], truth: dict[str, Parameters]) -> dict[str, float]:
    hits = {row: 0 for row in ROWS}
    for task, want in truth.items():
        for row, v in right(predicted[task], want).items():
            hits[row] += v
    return {row: hits[row] / len(truth) for row in ROWS}


def headroom(answers: dict[str, dict[str, Parameters]], truth: dict[str, Parameters]) -> dict:
    """What the methods reach together: per row, the share of tasks at least one of them answers right, and the
    tasks none of them does. Where none does, the graph most likely lacks what decides the answer."""
    any_right = {row: 0 for row in ROWS}
    none_right: dict[str, list[str]] = {row: [] for row in ROWS}
    for task, want in sorted(truth.items()):
        judged = [right(got[task], want) for got in answers.values()]
        for row in ROWS:
            if any(j[row] for j in judged):
                any_right[row] += 1
            else:
                none_right[row].append(task)
    return {"methods": sorted(answers), "any_right": {row: any_right[row] / len(truth) for row in ROWS},
            "none_right": none_right}


@dataclass
class Method:
    name: str
    run: Callable[[list[Triple], dict[str, TaskSpec], dict[str, Parameters], set[str]], dict[str, Parameters]]
    calibration: Calibration | None = None  # a method with probabilities collects its held-out answers here
    train_seconds: list[float] = field(default_factory=list)  # a trained model's wall time per fold
    guesses: bool = False  # draws its answers at random (RD, DRD): left out of the headroom


def _baseline(factory) -> Callable:
    def run(train_triples, specs, labels, test):
        train = [(specs[t], labels[t]) for t in sorted(labels) if t not in test]
        model = factory().fit(train)
        return {t: model.predict(specs[t]) for t in sorted(test)}
    return run


def _rule(train_triples, specs, labels, test):
    return {t: rule_parameters(specs[t]) for t in sorted(test)}


def sihake_method(schema: GraphSchema, hake: HakeConfig, training: TrainConfig,
                  progress: Callable[[Progress], None] | None = None, name: str = "SI-HAKE") -> Method:
    calibration, seconds = Calibration(), []

    def run(train_triples, specs, labels, test):
        t0 = time.perf_counter()
        state = train_initial(schema, train_triples, hake, training, progress=progress)
        seconds.append(time.perf_counter() - t0)
        predictor = Predictor(state.graph, state.model, train_triples)
        known = state.graph.entity_id
        out = {}
        for t in sorted(test):
            if t in known:
                answer = predictor.predict(t, PARAMETERS)
            else:  # on an object held out whole: described from its spec, as the service describes one
                name, _, new = task_triples(specs[t], is_known=known.__contains__, component_class_for=lambda *_: None)
                answer = predictor.fold_in(new).predict(name, PARAMETERS)
            out[t] = Parameters(*(answer[r].names[0] if answer[r].names else "" for r in PARAMETERS))
            for r, row in zip(PARAMETERS, ROWS):  # the "all" row has no probability
                calibration.add(row, answer[r].names, answer[r].probabilities, getattr(labels[t], row))
        return out
    return Method(name, run, calibration, seconds)


def peer_methods(schema: GraphSchema, seed: int = 0) -> list[Method]:
    """PyKEEN's TransE, RotatE, DistMult and ComplEx, when the `bench` extra is installed."""
    from app.baselines import pykeen_peers

    if not pykeen_peers.available():
        return []
    return [Method(name, pykeen_peers.peer_runner(schema, name, seed=seed)) for name in pykeen_peers.PEERS]


def baseline_methods() -> list[Method]:
    return [
        Method("RD", _baseline(RandomPrediction), guesses=True),
        Method("DRD", _baseline(DistributionRandom), guesses=True),
        Method("TM", _baseline(TrainingSetMemory)),
        Method("NBC", _baseline(NaiveBayes)),
        Method("MLN", _baseline(MarkovLogicNetwork)),
        Method("RULE", _rule),
    ]


def without_objects(triples: list[Triple], objects: set[str]) -> tuple[list[Triple], set[str]]:
    """The graph with `objects` and everything only they bring (their task instances, component classes no other
    object has, task classes with no other instance) taken out, and the task instances taken out."""
    on = {h: t for h, r, t in triples if r == "Include"}
    tasks = {t for t, o in on.items() if o in objects}
    users: dict[str, set[str]] = {}  # a component class's objects, a task class's instances
    for h, r, t in triples:
        if r in ("Is_Component_Of", "Instantiate_Task"):
            users.setdefault(h, set()).add(t)
    gone = objects | tasks | {c for c, used in users.items() if used <= objects or used <= tasks}
    return [x for x in triples if x[0] not in gone and x[2] not in gone], tasks


def run_table3(
    triples: list[Triple],
    methods: Sequence[Method],
    *,
    k: int = 10,
    seed: int = 0,
    holdout: str = "tasks",
    only_folds: Sequence[int] | None = None,
    on_fold: Callable[[str, int, dict[str, float]], None] | None = None,
) -> dict:
    """k-fold cross-validation of `methods`; a fold holds out a k-th of the task instances' parameters
    (`holdout="tasks"`, the paper's) or a k-th of the object instances whole (`"objects"`, `without_objects`)."""
    if holdout not in HOLDOUTS:
        raise ValueError(f"holdout must be one of {HOLDOUTS}, not {holdout!r}")
    specs = views.task_specs(triples)
    labels = views.parameters(triples)
    if holdout == "tasks":
        split = folds(list(labels), k, seed)
    else:
        split = folds(sorted({specs[t].object.name for t in labels}), k, seed)
    per_method: dict[str, list[dict[str, float]]] = {m.name: [] for m in methods}
    answers: dict[str, dict[str, Parameters]] = {m.name: {} for m in methods if not m.guesses}
    truth: dict[str, Parameters] = {}
    for i, held in enumerate(split):
        if only_folds is not None and i not in only_folds:
            continue
        if holdout == "tasks":
            test, train_triples = held, [x for x in triples if not (x[0] in held and x[1] in PARAMETERS)]
        else:
            train_triples, test = without_objects(triples, held)
        fold_truth = {t: labels[t] for t in test}
        truth.update(fold_truth)
        for m in methods:
            predicted = m.run(train_triples, specs, labels, test)
            result = score(predicted, fold_truth)
            per_method[m.name].append(result)
            if m.name in answers:
                answers[m.name].update(predicted)
            if on_fold:
                on_fold(m.name, i, result)
    summary = {}
    for name, results in per_method.items():
        summary[name] = {row: statistics.fmean(r[row] for r in results) for row in ROWS}
        summary[name]["std"] = {row: statistics.pstdev([r[row] for r in results]) for row in ROWS}
        summary[name]["per_fold"] = results
    for m in methods:
        if m.calibration is not None and m.calibration.answers:
            summary[m.name]["calibration"] = m.calibration.summary()
        if m.train_seconds:
            summary[m.name]["train_seconds_mean"] = statistics.fmean(m.train_seconds)
    return {"folds": k, "folds_run": len(next(iter(per_method.values()))), "seed": seed, "holdout": holdout,
            "methods": summary, "headroom": headroom(answers, truth) if answers else None, "paper": PAPER}
