"""The paper's statistical baselines (§4.1): RD, DRD, TM and NBC.

Every method answers a task instance from its semantic description; the component is always chosen among
the components of the task's own object (the same candidates SI-HAKE ranks), by predicting a component
category and taking the object's component of that category.
"""

from __future__ import annotations

import math
import random
from collections import Counter, defaultdict
from collections.abc import Sequence

from app.kg.semantics import Parameters, TaskSpec

GRIPPERS = ("Parallel_Jaw_Gripper", "Soft_Gripper", "Hard_Suction_Cup", "Soft_Suction_Cup", "Electric_Screwdriver")
FORCES = ("Weak", "Medium", "Strong")


def component_category(task: TaskSpec, component_class: str) -> str:
    return next((c.category for c in task.object.components if c.component_class == component_class), "Body")


def pick_component(task: TaskSpec, ranked_categories: Sequence[str]) -> str:
    """The object's component of the best-ranked category it has (its first component otherwise)."""
    for cat in ranked_categories:
        for c in task.object.components:
            if c.category == cat:
                return c.component_class or c.category
    first = task.object.components[0]
    return first.component_class or first.category


class Baseline:
    name = "baseline"

    def fit(self, train: Sequence[tuple[TaskSpec, Parameters]]) -> Baseline:
        return self

    def predict(self, task: TaskSpec) -> Parameters:
        raise NotImplementedError


class RandomPrediction(Baseline):
    """RD: uniformly random gripper, force and component (among the object's components)."""

    name = "RD"

    def __init__(self, seed: int = 0) -> None:
        self.rng = random.Random(seed)

    def predict(self, task: TaskSpec) -> Parameters:
        comp = self.rng.choice(task.object.components)
        return Parameters(self.rng.choice(GRIPPERS), self.rng.choice(FORCES), comp.component_class or comp.category)


class DistributionRandom(Baseline):
    """DRD: random, with the training set's frequencies (components: of their categories)."""

    name = "DRD"

    def __init__(self, seed: int = 0) -> None:
        self.rng = random.Random(seed)

    def fit(self, train):
        self.grippers = Counter(p.gripper for _, p in train)
        self.forces = Counter(p.force for _, p in train)
        self.categories = Counter(component_category(t, p.component) for t, p in train)
        return self

    def _draw(self, counts: Counter, allowed: Sequence[str] | None = None) -> str:
        items = [(k, v) for k, v in sorted(counts.items()) if allowed is None or k in allowed]
        if not items:
            return self.rng.choice(list(allowed)) if allowed else ""
        keys, weights = zip(*items)
        return self.rng.choices(keys, weights=weights)[0]

    def predict(self, task):
        cats = [c.category for c in task.object.components]
        return Parameters(self._draw(self.grippers), self._draw(self.forces), pick_component(task, [self._draw(self.categories, cats)]))


class TrainingSetMemory(Baseline):
    """TM: no inference — the main grasping method of the task's object class in the training set
    (the most frequent gripper, force and component category over that class's task instances), falling
    back to the training set's overall most frequent answer for a class it has not seen."""

    name = "TM"

    def fit(self, train):
        self.by_class: dict[str, list[Counter]] = defaultdict(lambda: [Counter(), Counter(), Counter()])
        self.overall = [Counter(), Counter(), Counter()]
        for t, p in train:
            for counts in (self.by_class[t.object.object_class], self.overall):
                counts[0][p.gripper] += 1
                counts[1][p.force] += 1
                counts[2][component_category(t, p.component)] += 1
        return self

    def predict(self, task):
        counts = self.by_class.get(task.object.object_class, self.overall)
        top = lambda c, fallback: sorted(c.items(), key=lambda kv: (-kv[1], kv[0]))[0][0] if c else fallback  # noqa: E731
        cats = [k for k, _ in sorted(counts[2].items(), key=lambda kv: (-kv[1], kv[0]))]
        cats += [k for k, _ in sorted(self.overall[2].items(), key=lambda kv: (-kv[1], kv[0]))]
        return Parameters(top(counts[0], top(self.overall[0], GRIPPERS[0])), top(counts[1], "Medium"), pick_component(task, cats))


def features(task: TaskSpec) -> list[tuple[str, str]]:
    """The object and task characteristics the NBC and MLN condition on."""
    feats = [("task", task.task), ("class", task.object.object_class)]
    feats += [("material", c.material) for c in task.object.components]
    feats += [("component", c.category) for c in task.object.components]
    feats += [("component_material", f"{c.category}:{c.material}") for c in task.object.components]
    return sorted(set(feats))


class NaiveBayes(Baseline):
    """NBC: argmax_y P(y) Π P(f | y) over the task's features, with m-estimate smoothing
    P(f | y) = (n(f, y) + m·p) / (n(y) + m), p = 1 / |values of the feature kind| (Cestnik 1990)."""

    name = "NBC"

    def __init__(self, m: float = 1.0) -> None:
        self.m = m

    def fit(self, train):
        self.models = []
        targets = (lambda t, p: p.gripper, lambda t, p: p.force, lambda t, p: component_category(t, p.component))
        kinds: dict[str, set[str]] = defaultdict(set)
        for t, _ in train:
            for kind, value in features(t):
                kinds[kind].add(value)
        self.kinds = {k: len(v) for k, v in kinds.items()}
        for target in targets:
            prior, joint = Counter(), defaultdict(Counter)
            for t, p in train:
                y = target(t, p)
                prior[y] += 1
                for f in features(t):
                    joint[y][f] += 1
            self.models.append((prior, joint))
        return self

    def _ranked(self, model, task: TaskSpec, allowed: Sequence[str] | None = None) -> list[str]:
        prior, joint = model
        total = sum(prior.values())
        scores = {}
        for y, ny in prior.items():
            if allowed is not None and y not in allowed:
                continue
            s = math.log(ny / total)
            for kind, value in features(task):
                p = 1.0 / (self.kinds.get(kind, 1) + 1)
                s += math.log((joint[y][(kind, value)] + self.m * p) / (ny + self.m))
            scores[y] = s
        return [y for y, _ in sorted(scores.items(), key=lambda kv: (-kv[1], kv[0]))]

    def predict(self, task):
        cats = [c.category for c in task.object.components]
        g = self._ranked(self.models[0], task)
        f = self._ranked(self.models[1], task)
        return Parameters(g[0] if g else GRIPPERS[0], f[0] if f else "Medium", pick_component(task, self._ranked(self.models[2], task, cats)))
