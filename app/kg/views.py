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


def description_triples(task: str, triples: Iterable[tuple[str, str, str]]) -> list[tuple[str, str, str]]:
    """The non-parameter triples that describe a task instance and its object: Include, its task class
    (Instantiate_Task, Specify_Task), the object's class and components (Instantiate_Object,
    Is_Component_Of) and those components' category and material (Specify_Component, Make)."""
    triples = list(triples)
    obj = next((t for h, r, t in triples if h == task and r == "Include"), None)
    task_class = next((h for h, r, t in triples if t == task and r == "Instantiate_Task"), None)
    comps = {h for h, r, t in triples if r == "Is_Component_Of" and t == obj}
    keep = []
    for h, r, t in triples:
        if (r == "Include" and h == task) or (r == "Instantiate_Task" and t == task) or \
           (r == "Specify_Task" and t == task_class) or (r in ("Instantiate_Object", "Is_Component_Of") and t == obj) or \
           (r in ("Specify_Component", "Make") and t in comps):
            keep.append((h, r, t))
    return keep
