"""What the graph's tasks of a new task's category did on the part it is predicted to take, counted on the
labelled task instances (`PartPeers`).

The expert picks the gripper and the force for the component a task takes: its material, its size, its crush
limit (`sim_worker/labelling/expert.py`). A new task's siblings (`app.kge.siblings`) are tasks on its own object
and instances of its own task class; neither need have touched that part. Tasks of the same category on the
same component class, on other objects, have: an Arduino's and an ultrasonic sensor's PCB is lifted at Weak
wherever it sits, a lag screw's hex head takes the bolts' Strong, an egg carton's body the soft suction cup.
So once a new task's component is predicted, the labelled tasks of its category that took that component class
vote for the gripper and force they took, beside its siblings (`FoldedIn.evidence`), each with the odds that
two labelled tasks of that category on one component class share all three parameters, by Laplace's rule:
(agreeing pairs + 1) / (disagreeing pairs + 1).

A part peer's object may be handled unlike the new task's: a sandwich box's body takes the hard suction cup
where a smaller container's takes the jaw, and the two boxes' Opens already differ. So where the two objects
both have labelled tasks of other categories, a peer's odds are scaled by the share of those categories on
which the two objects' tasks took the same gripper and force; an object with no labelled task (one never
shown) keeps its peers' odds whole. Without that scaling, on the §4.3 suite the sandwich box's Lift, Push,
Pull and Rotate went to the jaw (docs/measurements.md, "The part's peers").
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from itertools import combinations
from typing import TYPE_CHECKING

from app.kge.graph import IndexedGraph

if TYPE_CHECKING:
    from app.kge.predict import CandidateIndex

ON_OBJECT = "Include"  # task instance → the object instance it is on


class PartPeers:
    """The graph's labelled task instances per (task category, component class taken), with the odds that two
    of them share their parameters and what each object's labelled tasks took."""

    def __init__(self, graph: IndexedGraph, index: CandidateIndex, task_category: Callable[[int], int | None]) -> None:
        """`index`: the graph's adjacency; `task_category`: a task instance's category id."""
        self.index, self.task_category = index, task_category
        parameters = graph.schema.parameter_relations
        parameter_ids = [graph.relation_id[r.name] for r in parameters]
        # the part: the tail of the parameter relation whose candidates are the task's object's own (the component)
        self.part = next((graph.relation_id[r.name] for r in parameters if r.candidates_via), None)
        # what a peer votes for and what "handled alike" compares: the parameters whose candidates do not depend
        # on the task (the gripper, the force)
        self.voted = [graph.relation_id[r.name] for r in parameters if not r.candidates_via]
        self.on_object = graph.relation_id[ON_OBJECT]
        self.on_part: dict[tuple[int | None, int], list[int]] = defaultdict(list)
        if self.part is not None:
            for (task, r), parts in index.out.items():
                if r == self.part:
                    for p in parts:
                        self.on_part[(task_category(task), p)].append(task)
        self.pairs: dict[int | None, list[int]] = defaultdict(lambda: [0, 0])  # category → [agreeing, pairs]
        for (category, _), tasks in self.on_part.items():
            for a, b in combinations(tasks, 2):
                count = self.pairs[category]
                count[0] += all(index.out.get((a, p)) == index.out.get((b, p)) for p in parameter_ids)
                count[1] += 1
        self._handled: dict[int, dict[int | None, tuple]] = {}

    def odds(self, category: int | None) -> float:
        """Laplace's odds that two labelled tasks of `category` on one component class share all parameters."""
        agree, pairs = self.pairs.get(category, (0, 0))
        return (agree + 1) / (pairs - agree + 1)

    def handled(self, obj: int) -> dict[int | None, tuple]:
        """Per task category, the gripper and force the graph's labelled tasks on object `obj` took."""
        if obj not in self._handled:
            out = self.index.out
            self._handled[obj] = {
                self.task_category(t): tuple(tuple(out[(t, r)]) for r in self.voted)
                for t in self.index.inc.get((obj, self.on_object), []) if all(out.get((t, r)) for r in self.voted)}
        return self._handled[obj]

    def peers(self, category: int | None, part: int, obj: int | None, exclude: set[int]) -> dict[int, float]:
        """The labelled tasks of `category` that took component class `part`, but those in `exclude` (the new
        task's siblings, which vote already), each with its odds of sharing a new task's parameters, scaled by
        how alike its object and the new task's object `obj` were handled (module docstring)."""
        found = [t for t in self.on_part.get((category, part), ()) if t not in exclude]
        if not found:
            return {}
        base = self.odds(category)
        mine = self.handled(obj) if obj is not None else {}
        out = {}
        for t in found:
            objects = self.index.out.get((t, self.on_object), [])
            theirs = self.handled(objects[0]) if objects else {}
            shared = [k for k in mine if k in theirs and k != category]
            alike = sum(mine[k] == theirs[k] for k in shared) / len(shared) if shared else 1.0
            out[t] = base * alike
        return out
