"""Which category of component a task takes when its object offers a choice, learned from the graph.

A task's component is one of its object's own (`candidates_via`), and what decides it is mostly its category:
an Open takes the lid, a Grasp the handle where there is one, the body otherwise. The model carries that only
through its rows — the task's class, the class's category, the component classes' categories, two or three hops
away — and a new task whose class has no other labelled instance (most Open classes on the seed graph have one)
has nothing but its object's other tasks to go by, which take the body. On 10-fold Table 3 that cost 18 of 21
component errors (an Open taking the body or handle 11 times, a Grasp, Lift or Pour the body beside a handle 7).

So for each parameter relation with a `category_via` (Which_Component: Specify_Component), the graph's labelled
task instances are counted head to head: of those of task category T whose candidates offered categories K and
K', how many took K over K'. A candidate of category K among the offered categories A gets the sum over the
other K' in A of the log odds of K beating K' — Laplace's rule of succession, log((wins + 1) / (losses + 1)) —
added to its model score. Between two categories each side gets its own log odds, so they differ by twice it:
the odds enter squared against the model's softmax. The Bradley–Terry reading (the sum over |A|, the odds to the
power one) measured worse on the dev set (component 0.994 against 1.000). Pairs, not each category's share: a
body is what most Grasps take, but only because most objects have no handle.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable
from typing import TYPE_CHECKING

from app.kge.graph import IndexedGraph

if TYPE_CHECKING:
    from app.kge.predict import CandidateIndex

Key = tuple[int, int | None, int, int]  # (relation id, task category, category taken, category passed over)


class CategoryOdds:
    """Head-to-head counts of the categories the graph's labelled task instances took, per task category."""

    def __init__(self, graph: IndexedGraph, index: CandidateIndex, task_category: Callable[[int], int | None]) -> None:
        """`index`: the graph's candidates and categories; `task_category`: a task instance's category id."""
        self.wins: dict[Key, int] = defaultdict(int)
        for relation in graph.schema.parameter_relations:
            if relation.category_via is None:
                continue
            rid = graph.relation_id[relation.name]
            for (task, r), taken in list(index.out.items()):
                if r != rid:
                    continue
                took = {k for c in taken for k in index.categories(c, relation.name)}
                offered = {k for c in index.candidates(task, relation.name) for k in index.categories(c, relation.name)}
                category = task_category(task)
                for k in took:
                    for other in offered - took:
                        self.wins[(rid, category, k, other)] += 1

    def log_odds(self, relation: int, task_category: int | None, categories: tuple[int, ...], offered: set[int]) -> float:
        """What a candidate of `categories` among the `offered` ones gets for a task of `task_category`: the
        best over its categories of the summed log odds against each other offered category (0 alone)."""
        def against(k: int) -> float:
            return sum(math.log((self.wins.get((relation, task_category, k, o), 0) + 1)
                                / (self.wins.get((relation, task_category, o, k), 0) + 1)) for o in offered - set(categories))
        return max((against(k) for k in categories), default=0.0)
