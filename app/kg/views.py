"""Reading task instances out of triples as semantic descriptions (`TaskSpec`) and their parameters."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable

from app.kg.semantics import ComponentSpec, ObjectSpec, Parameters, TaskSpec

PARAMETER_RELATIONS = ("Which_Gripper", "Which_Force", "Which_Component")


def task_specs(triples: Iterable[tuple[str, str, str]]) -> dict[str, TaskSpec]:
    """Every task instance that has an Include triple, described by its object's semantics."""
    triples = list(triples)
    include, task_class, category, object_class = {}, {}, {}, {}
    comp_of: dict[str, list[str]] = defaultdict(list)
    comp_cat, comp_mat = {}, {}
    for h, r, t in triples:
        if r == "Include":
            include[h] = t
        elif r == "Instantiate_Task":
            task_class[t] = h
        elif r == "Specify_Task":
            category[t] = h
        elif r == "Instantiate_Object":
            object_class[t] = h
        elif r == "Is_Component_Of":
            comp_of[t].append(h)
        elif r == "Specify_Component":
            comp_cat[t] = h
        elif r == "Make":
            comp_mat[t] = h
    specs = {}
    for task, obj in include.items():
        comps = tuple(ComponentSpec(comp_cat.get(c, "Body"), comp_mat.get(c, ""), c) for c in comp_of.get(obj, []))
        cat = category.get(task_class.get(task, ""), task.split("_", 1)[0])
        specs[task] = TaskSpec(cat, ObjectSpec(object_class.get(obj, ""), comps, obj), task)
    return specs


def parameters(triples: Iterable[tuple[str, str, str]]) -> dict[str, Parameters]:
    """Task instance → its three parameters, for tasks that have all three."""
    found: dict[str, dict[str, str]] = defaultdict(dict)
    for h, r, t in triples:
        if r in PARAMETER_RELATIONS:
            found[h][r] = t
    return {
        task: Parameters(p["Which_Gripper"], p["Which_Force"], p["Which_Component"])
        for task, p in found.items()
        if len(p) == 3
    }
