"""What a task's category says of its parameters, counted on the graph's labelled task instances: which
category of component it takes when its object offers a choice (`CategoryOdds`), and which gripper and force
when little else speaks for a new task (`CategoryPrior`).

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

The odds say what a task of its category usually takes; an object's own labelled tasks say where that object
is unusual (`CategoryExceptions`).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable
from typing import TYPE_CHECKING

from app.kg.schema import PathStep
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
            for (task, r), taken in index.out.items():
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


class CategoryPrior:
    """How often the graph's labelled task instances of each task category took each tail of a relation with
    a `prior_via` (the gripper, the force), per entity of their context (their object's materials).

    A new task whose object and class have no other labelled task has only its description to go by, and the
    model carries its task category two hops away, behind a task class it trained on without any parameter. On
    10-fold Table 3 the five such tasks (a Pull on the one utility knife, a Rotate on the one glue gun, ...)
    mostly took the soft gripper at Weak, which a Pull or a Rotate on metal or plastic almost never does. And a
    Squeeze's labelled siblings hardly ever share its gripper (they hold the foam block with the soft gripper,
    the Squeeze takes the jaw), yet lend it their scores in full (`Predictor.rank`). So a new task's gripper and
    force take a vote in which the prior is one more sibling at even odds (`FoldedIn.prior_mass`), spread
    over the candidates by `shares`: the mean over the task's context entities of the log of the candidate's
    share among the category's tasks in that context (Laplace: (n + 1) / (N + candidates)), exponentiated and
    normalised; without a context, among all the category's tasks. In context, because for an object of a
    new class its materials are what the expert decides from (a Lift on paper takes the soft cup at Weak where
    a Lift in general takes the jaw at Medium); on the measured sets the context is nearly neutral. Given in
    full to every task, the prior lost on the dev set (gripper 0.983 → 0.971): where siblings speak, they know
    the object. Measured: docs/measurements.md, "How a new task is answered"."""

    # The tasks on the instances of a task's object's class: a new task with a labelled one among them has
    # its object's class-mates to go by (the KGE places it near them), and no prior. A new paper cup's Lift
    # takes the soft gripper at Weak like the known paper cup's, where the materials' prior says the soft cup.
    CLASSMATES = (PathStep("Include", False), PathStep("Instantiate_Object", True),
                  PathStep("Instantiate_Object", False), PathStep("Include", True))

    def __init__(self, graph: IndexedGraph, index: CandidateIndex, task_category: Callable[[int], int | None]) -> None:
        """`index`: the graph's adjacency; `task_category`: a task instance's category id."""
        relations = {graph.relation_id[r.name]: r.prior_via for r in graph.schema.parameter_relations if r.prior_via}
        self.taken: dict[tuple[int, int | None, int | None, int], int] = defaultdict(int)
        self.total: dict[tuple[int, int | None, int | None], int] = defaultdict(int)
        self._shares: dict[tuple, list[float]] = {}
        for (task, r), tails in index.out.items():
            if r not in relations:
                continue
            category = task_category(task)
            for context in (None, *index.walk(task, relations[r])):
                self.total[(r, category, context)] += len(tails)
                for t in tails:
                    self.taken[(r, category, context, t)] += 1

    def log_prior(self, relation: int, task_category: int | None, context: tuple[int, ...], tail: int,
                  candidates: int) -> float:
        """The mean over `context` (or, without one, the category's whole share) of log P(`tail` | the task
        category, the context entity) among `candidates` tails, by Laplace's rule of succession."""
        def share(c: int | None) -> float:
            return math.log((self.taken.get((relation, task_category, c, tail), 0) + 1)
                            / (self.total.get((relation, task_category, c), 0) + candidates))
        return sum(map(share, context)) / len(context) if context else share(None)

    def shares(self, relation: int, task_category: int | None, context: tuple[int, ...], tails: tuple[int, ...]) -> list[float]:
        """The prior over `tails` (a relation's candidates): `log_prior` of each, exponentiated and normalised
        to sum to 1 (the mean of logs over a context is a geometric mean, which does not). Kept per query: the
        counts never change, and the combinations of category and materials are few."""
        key = (relation, task_category, context, tails)
        if (found := self._shares.get(key)) is None:
            weights = [math.exp(self.log_prior(relation, task_category, context, t, len(tails))) for t in tails]
            total = sum(weights)
            found = self._shares[key] = [w / total for w in weights]
        return found


class CategoryExceptions:
    """The labelled task instances that took a category their task category does not usually take among the
    ones their object offers, and what that says of the object's other tasks.

    A task that took what the category odds favour says nothing of its object they do not already say. One
    that took something else tells of the object: a canvas tool bag's Push and Rotate take its handle, where a
    Push or a Rotate offered a body and a handle usually takes the body (fabric: no cup seals on it, and it is
    wider than the jaw opens), and so does its Pull — which the odds alone gave the body (10-fold Table 3,
    docs/measurements.md). So a new task's component takes a vote of the exceptional labelled tasks on its
    object (the tasks with the same candidates), each for the candidate it took, with the odds that a task of
    the new one's category took the same categories as an exceptional one of the sibling's category on the
    same object: Laplace's rule, (agreeing pairs + 1) / (disagreeing pairs + 1), over the graph's pairs
    (`Predictor.rank` adds it as it adds the gripper's vote, against one even-handed voter). A task is
    exceptional when every category it took has lower `CategoryOdds.log_odds` among its offered ones than
    the best."""

    def __init__(self, graph: IndexedGraph, index: CandidateIndex, task_category: Callable[[int], int | None],
                 odds: CategoryOdds) -> None:
        """`index`: the graph's candidates and categories; `task_category`: a task instance's category id;
        `odds`: the graph's `CategoryOdds`."""
        self.task_category = task_category
        self.taken: dict[tuple[int, int], list[int]] = {}  # (relation id, exceptional task) → the candidates it took
        # (relation id, a task's category, an exceptional same-object task's category) → [took the same, pairs]
        self.pairs: dict[tuple[int, int | None, int | None], list[int]] = defaultdict(lambda: [0, 0])
        # (relation id, candidates) → the labelled tasks offered them: an object's tasks, for the component
        self.tasks_on: dict[tuple[int, tuple[int, ...]], list[int]] = defaultdict(list)
        for relation in graph.schema.parameter_relations:
            if relation.category_via is None:
                continue
            rid = graph.relation_id[relation.name]
            took: dict[int, frozenset[int]] = {}
            offered: dict[int, set[int]] = {}
            for (task, r), taken in index.out.items():
                if r != rid:
                    continue
                candidates = tuple(index.candidates(task, relation.name))
                self.tasks_on[(rid, candidates)].append(task)
                took[task] = frozenset(k for c in taken for k in index.categories(c, relation.name))
                offered[task] = {k for c in candidates for k in index.categories(c, relation.name)}
                if len(offered[task]) > 1:
                    says = {k: odds.log_odds(rid, task_category(task), (k,), offered[task]) for k in offered[task]}
                    if max((says[k] for k in took[task]), default=math.inf) < max(says.values()):
                        self.taken[(rid, task)] = list(taken)
            for (r, _), tasks in self.tasks_on.items():
                if r != rid:
                    continue
                for a in tasks:
                    if len(offered[a]) < 2:
                        continue
                    for b in tasks:
                        if b != a and (rid, b) in self.taken:
                            count = self.pairs[(rid, task_category(a), task_category(b))]
                            count[0] += took[a] == took[b]
                            count[1] += 1

    def votes(self, relation: int, task_category: int | None, candidates: list[int]) -> dict[int, float]:
        """Per candidate, the summed odds of the exceptional labelled tasks offered exactly `candidates` (the
        same object's) that took it, for a new task of `task_category`."""
        out: dict[int, float] = defaultdict(float)
        for s in self.tasks_on.get((relation, tuple(candidates)), ()):
            if (taken := self.taken.get((relation, s))) is not None:
                agree, pairs = self.pairs.get((relation, task_category, self.task_category(s)), (0, 0))
                for c in taken:
                    out[c] += (agree + 1) / (pairs - agree + 1)
        return dict(out)
