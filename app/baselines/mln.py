"""MLN: a Markov logic network baseline (paper §4.1; pracmln does not install on Python 3.11).

Formulas, each with one learned weight per grounding of its `+` variables (pracmln's notation):
    Q(t, +v)                                       (prior of each answer)
    TaskCategory(t, +c)                  ⇒ Q(t, +v)
    ObjectClass(t, +o)                   ⇒ Q(t, +v)
    HasMaterial(t, +m)                   ⇒ Q(t, +v)
    HasComponent(t, +k)                  ⇒ Q(t, +v)
    ComponentMaterial(t, +k, +m)         ⇒ Q(t, +v)
    TaskCategory(t, +c) ∧ HasMaterial(t, +m)  ⇒ Q(t, +v)
    TaskCategory(t, +c) ∧ ObjectClass(t, +o)  ⇒ Q(t, +v)
    TaskCategory(t, +c) ∧ HasComponent(t, +k) ⇒ Q(t, +v)
for each query predicate Q ∈ {Gripper, Force, GraspCategory}, declared functional (exactly one v per t);
GraspCategory(t, k) ⇒ HasComponent(t, k) is a hard constraint.

With the evidence atoms given and the query atoms of different tasks independent, the pseudo-likelihood
of the query atoms equals their conditional likelihood, and exact inference over a query atom is a
softmax over its values of the summed weights of the satisfied groundings. Weights are learned by
maximising the pseudo-log-likelihood with a Gaussian prior (σ = 1), by L-BFGS.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from app.baselines.statistical import FORCES, GRIPPERS, Baseline, component_category, pick_component
from app.kg.semantics import Parameters, TaskSpec

CATEGORIES = ("Body", "Head", "Blade", "Handle", "Lid")


def groundings(task: TaskSpec) -> list[str]:
    """The antecedents that hold for a task (one string per true grounding)."""
    c, o = task.task, task.object.object_class
    mats = sorted({x.material for x in task.object.components})
    cats = sorted({x.category for x in task.object.components})
    out = ["prior", f"task={c}", f"class={o}", f"task={c}&class={o}"]
    out += [f"mat={m}" for m in mats] + [f"task={c}&mat={m}" for m in mats]
    out += [f"comp={k}" for k in cats] + [f"task={c}&comp={k}" for k in cats]
    out += [f"compmat={x.category}:{x.material}" for x in task.object.components]
    return sorted(set(out))


class _QueryPredicate:
    def __init__(self, values: Sequence[str], sigma: float) -> None:
        self.values, self.sigma = list(values), sigma

    def fit(self, rows: list[list[str]], answers: list[str], allowed: list[list[str]] | None) -> None:
        vocab = sorted({g for r in rows for g in r})
        self.index = {g: i for i, g in enumerate(vocab)}
        x = self._design(rows)
        y = torch.tensor([self.values.index(a) for a in answers])
        mask = self._mask(allowed, len(rows))
        self.w = torch.zeros(len(vocab), len(self.values), requires_grad=True)
        opt = torch.optim.LBFGS([self.w], max_iter=200, line_search_fn="strong_wolfe")

        def closure():
            opt.zero_grad()
            logits = (x @ self.w).masked_fill(~mask, -1e9)
            loss = torch.nn.functional.cross_entropy(logits, y, reduction="sum") + (self.w**2).sum() / (2 * self.sigma**2)
            loss.backward()
            return loss

        opt.step(closure)

    def _design(self, rows: list[list[str]]) -> torch.Tensor:
        x = torch.zeros(len(rows), len(self.index))
        for i, r in enumerate(rows):
            for g in r:
                j = self.index.get(g)
                if j is not None:
                    x[i, j] = 1.0
        return x

    def _mask(self, allowed: list[list[str]] | None, n: int) -> torch.Tensor:
        if allowed is None:
            return torch.ones(n, len(self.values), dtype=torch.bool)
        return torch.tensor([[v in a for v in self.values] for a in allowed])

    @torch.no_grad()
    def ranked(self, row: list[str], allowed: list[str] | None = None) -> list[str]:
        logits = (self._design([row]) @ self.w)[0].masked_fill(~self._mask(None if allowed is None else [allowed], 1)[0], -1e9)
        return [self.values[i] for i in torch.argsort(logits, descending=True).tolist()
                if allowed is None or self.values[i] in allowed]


class MarkovLogicNetwork(Baseline):
    name = "MLN"

    def __init__(self, sigma: float = 1.0) -> None:
        self.sigma = sigma

    def fit(self, train):
        rows = [groundings(t) for t, _ in train]
        self.gripper = _QueryPredicate(GRIPPERS, self.sigma)
        self.gripper.fit(rows, [p.gripper for _, p in train], None)
        self.force = _QueryPredicate(FORCES, self.sigma)
        self.force.fit(rows, [p.force for _, p in train], None)
        self.component = _QueryPredicate(CATEGORIES, self.sigma)
        allowed = [[c.category for c in t.object.components] for t, _ in train]
        self.component.fit(rows, [component_category(t, p.component) for t, p in train], allowed)
        return self

    def predict(self, task):
        row = groundings(task)
        cats = [c.category for c in task.object.components]
        return Parameters(self.gripper.ranked(row)[0], self.force.ranked(row)[0],
                          pick_component(task, self.component.ranked(row, cats)))
