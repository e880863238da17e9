"""Turning a semantic description of a task on an object into IRMKG triples (for fold-in of objects and
tasks the graph has never seen): class, components with categories and materials, task category and class."""

from __future__ import annotations

import re
from collections.abc import Callable

from app.kg.semantics import TaskSpec

Triple = tuple[str, str, str]


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_")


def task_triples(
    spec: TaskSpec,
    *,
    is_known: Callable[[str], bool],
    component_class_for: Callable[[str, str, str], str | None],
) -> tuple[str, str, list[Triple]]:
    """(task instance name, object instance name, triples) for `spec`.

    `component_class_for(object_class, category, material)` names a known component class to reuse (the
    same kind of part on the same kind of object), or None to mint `<Object>_<Category>_<Material>`."""
    obj = spec.object
    name = obj.name or f"{_slug(obj.object_class)}_{'_'.join(_slug(c.category + c.material) for c in obj.components)}"
    triples: list[Triple] = []
    if not is_known(name):
        triples.append((obj.object_class, "Instantiate_Object", name))
        for comp in obj.components:
            cls = comp.component_class or component_class_for(obj.object_class, comp.category, comp.material)
            if cls is None:
                cls = f"{name}_{comp.category}_{comp.material}"
            if not is_known(cls):
                triples += [(comp.category, "Specify_Component", cls), (comp.material, "Make", cls)]
            triples.append((cls, "Is_Component_Of", name))
    task_class = f"{spec.task}_{obj.object_class}"
    task_instance = spec.task_instance or f"{spec.task}_{name}"
    if not is_known(task_class):
        triples.append((spec.task, "Specify_Task", task_class))
    if not is_known(task_instance):
        triples += [(task_class, "Instantiate_Task", task_instance), (task_instance, "Include", name)]
    return task_instance, name, triples
