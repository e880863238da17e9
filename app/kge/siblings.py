"""How much a labelled sibling's parameters say about a new task instance's, learned from the graph.

A new task instance takes on what training put into its labelled siblings beyond their descriptions
(`FoldedIn._sibling_residual`), and its gripper and force candidates their scores (`Predictor.rank`).
Siblings are not equally telling: on the seed graph an object's Lift takes exactly its Grasp's gripper, force
and component, its Pull exactly its Push's, while its Open or Squeeze shares all three with none of its other
tasks; two instances of one task class on different objects agree on all three about half the time. So
each sibling is weighted by the odds that its three parameters equal the new task's, estimated from the pairs
of labelled task instances in the graph that are siblings in the same way (the relation through which they
meet, and the two task categories), weight p / (1 − p). Odds let a sibling that has never disagreed in many
pairs speak for the new task almost alone, and one that always disagreed almost not at all.

Many such keys have few pairs or none: a Screw and its object's Pull meet in 4 pairs on the seed graph. Their
estimate is backed off to what the new task's category does with all its siblings met that way (empirical
Bayes): p = (agreeing pairs + k·m) / (pairs + k), with m = (agreeing + 1) / (pairs + 2) over the category's
pairs of every sibling category, and k = `SiblingOdds.PSEUDO_PAIRS`. A Screw shares its parameters with
none of the 31 other tasks on its objects in the seed graph: its object's Pull (4 pairs) now weighs 1/165
where Laplace's rule (m = 1/2, k = 2) gave it 1/5, and an unseen pairing 1/32 instead of even odds. Before,
the Grasp, Lift and Rotate of a held-out lag screw's Screw carried its vote to their jaw gripper against
every Screw's screwdriver (10-fold Table 3, docs/measurements.md).

Agreeing is not the whole of what a sibling says. A sibling votes for the new task's gripper and force
(`Predictor.rank`) with what its own answer implies for a task of the new one's category, counted on the same
pairs (`SiblingOdds.implied`): on the seed graph a Push never takes Strong where its object's Grasp does — the
drag carries a fraction of the load the lift does (Medium 5 times, Weak once) — so a Grasp at Strong votes for a
Push at Medium, where agreeing would have it vote for Strong.
"""

from __future__ import annotations

from collections import defaultdict
from itertools import permutations

from app.kge.graph import IndexedGraph

# A task instance's category: the head of its task class's Specify_Task; its class: the head of its
# Instantiate_Task. The key of a pair's agreement is (relation id, the tasks are its heads, category, category).
CLASS_OF, CATEGORY_OF = "Instantiate_Task", "Specify_Task"
Key = tuple[int, bool, int | None, int | None]
# The key of what a sibling's answer implies: a pair's key, the parameter relation and the sibling's tail.
ImpliedKey = tuple[int, bool, int | None, int | None, int, int]


class SiblingOdds:
    """Agreement counts of sibling pairs of labelled task instances in one graph, and the odds they give."""

    def __init__(self, graph: IndexedGraph, out: dict[tuple[int, int], list[int]], inc: dict[tuple[int, int], list[int]]) -> None:
        """`out`/`inc`: the graph's adjacency, (head, relation) → tails and (tail, relation) → heads."""
        self.graph, self.inc = graph, inc
        self.class_of, self.category_of = graph.relation_id[CLASS_OF], graph.relation_id[CATEGORY_OF]
        task_type = graph.schema.relations[CLASS_OF].range
        parameters = [r.name for r in graph.schema.parameter_relations]
        parameter_ids = [graph.relation_id[name] for name in parameters]
        # what the vote is for (`implied`): the parameters whose candidates do not depend on the task
        voted = [(i, graph.relation_id[r.name]) for i, r in enumerate(graph.schema.parameter_relations) if not r.candidates_via]

        def labels(task: int) -> tuple | None:  # its parameters' tails; None without any
            found = tuple(tuple(out.get((task, p), ())) for p in parameter_ids)
            return found if any(found) else None

        # The relations through which two task instances can be siblings: a task as head (Include: the same
        # object) or as tail (Instantiate_Task: the same class); parameter relations are what is predicted.
        roles = {(graph.relation_id[name], rel.domain == task_type) for name, rel in graph.schema.relations.items()
                 if name not in parameters and task_type in (rel.domain, rel.range)}
        self.counts: dict[Key, list[int]] = defaultdict(lambda: [0, 0])
        self.pooled: dict[tuple[int, bool, int | None], list[int]] = defaultdict(lambda: [0, 0])  # over sibling categories
        # per ImpliedKey (and pooled over sibling categories), how often each tail was the task's
        self.implies: dict[ImpliedKey, dict[int, int]] = defaultdict(lambda: defaultdict(int))
        self.implies_pooled: dict[tuple[int, bool, int | None, int, int], dict[int, int]] = defaultdict(lambda: defaultdict(int))
        self._known: dict[int, int | None] = {}  # the graph's task instances' categories, once looked up
        for table, is_head in ((inc, True), (out, False)):
            for (_, r), members in table.items():
                if (r, is_head) not in roles:
                    continue
                labelled = [(m, lab) for m in members if (lab := labels(m)) is not None]
                for (a, la), (b, lb) in permutations(labelled, 2):
                    ca, cb = self.category(a), self.category(b)
                    count = self.counts[(r, is_head, ca, cb)]
                    count[0] += la == lb
                    count[1] += 1
                    pooled = self.pooled[(r, is_head, ca)]
                    pooled[0] += la == lb
                    pooled[1] += 1
                    for i, p in voted:
                        for tb in lb[i]:
                            for ta in la[i]:
                                self.implies[(r, is_head, ca, cb, p, tb)][ta] += 1
                                self.implies_pooled[(r, is_head, ca, p, tb)][ta] += 1

    def category(self, task: int, extra: list[tuple[int, int, int]] = ()) -> int | None:
        """The task category of a task instance, looked up in the graph and then in `extra` (id triples of
        a fold-in, where the task, its class or both may be new)."""
        if not extra and task in self._known:
            return self._known[task]
        classes = self.inc.get((task, self.class_of)) or [h for h, r, t in extra if r == self.class_of and t == task]
        found = classes and (self.inc.get((classes[0], self.category_of))
                             or [h for h, r, t in extra if r == self.category_of and t == classes[0]])
        category = found[0] if found else None
        if not extra and task < self.graph.num_entities:
            self._known[task] = category
        return category

    # The back-off's strength, in pairs: on 10-fold Table 3 (training seeds 0 and 1) 0.25 to 1 gave the gripper
    # 0.978 and 2 (Laplace's strength) 0.976–0.978, against 0.968–0.970 with Laplace's rule.
    PSEUDO_PAIRS = 1.0

    def odds(self, relation: int, is_head: bool, category: int | None, sibling_category: int | None) -> float:
        """The weight of a labelled sibling met through (`relation`, the new task is its head) for a new task
        of `category`: p / (1 − p) of the backed-off estimate (module docstring)."""
        agree, pairs = self.counts.get((relation, is_head, category, sibling_category), (0, 0))
        pooled_agree, pooled_pairs = self.pooled.get((relation, is_head, category), (0, 0))
        mean = (pooled_agree + 1) / (pooled_pairs + 2)
        return (agree + self.PSEUDO_PAIRS * mean) / (pairs - agree + self.PSEUDO_PAIRS * (1 - mean))

    def implied(self, relation: int, is_head: bool, category: int | None, sibling_category: int | None,
                parameter: int, tail: int, candidates: list[int]) -> list[float]:
        """P(the new task's `parameter` is each of `candidates` | a sibling met through (`relation`, `is_head`)
        took `tail`), counted on the graph's sibling pairs of the two categories and backed off, like `odds`,
        to the new task's category's pairs with every sibling category:
        (n(tail → c) + k · m(c)) / (n(tail) + k), m(c) = (pooled n(tail → c) + 1/C) / (pooled n(tail) + 1)
        over the C candidates, k = `PSEUDO_PAIRS`."""
        seen = self.implies.get((relation, is_head, category, sibling_category, parameter, tail), {})
        pooled = self.implies_pooled.get((relation, is_head, category, parameter, tail), {})
        n, n_pooled, k = sum(seen.values()), sum(pooled.values()), self.PSEUDO_PAIRS
        return [(seen.get(c, 0) + k * (pooled.get(c, 0) + 1 / len(candidates)) / (n_pooled + 1)) / (n + k) for c in candidates]
