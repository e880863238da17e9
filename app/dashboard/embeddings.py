"""The paper's Fig. 3: entity embeddings of the active model in polar coordinates.

HAKE splits an entity row into [phase | modulus] (d each); a phase is scaled to radians by ÷ embedding
range × π and wrapped to (−π, π]. The modulus places entities on levels of the semantic hierarchy (an
object class and its instances sit on different circles), the phase tells apart entities on one level.
Two views: one point per entity (radius = RMS modulus, angle = circular mean phase), or, as in the paper,
one point per dimension (radius = |modulus_i|, angle = phase_i)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from app.kge.functional import split_entity
from app.models.serving import Loaded

CHILDREN_MAX = 200  # children per hierarchy (one point per entity)
PAIRS_MAX = 6  # children drawn one point per dimension


@dataclass(frozen=True)
class PolarEntity:
    name: str
    theta_deg: list[float]  # per dimension, in (−180, 180]
    radius: list[float]  # per dimension: |modulus|
    rms_modulus: float  # ‖modulus‖₂ / √d: the entity's level in one number
    mean_theta_deg: float  # the circular mean of its phases


@dataclass(frozen=True)
class Hierarchy:
    """An entity and some of its children under one relation, e.g. (Saw, Instantiate_Object, Cross_Saw)."""

    key: str
    title: str
    relation: str
    parent: PolarEntity
    children: list[PolarEntity]
    more: int  # children left out (over CHILDREN_MAX)

    @property
    def children_rms(self) -> float | None:
        """The children's mean level (RMS modulus)."""
        return round(sum(c.rms_modulus for c in self.children) / len(self.children), 5) if self.children else None


def polar(loaded: Loaded, name: str) -> PolarEntity:
    """Where the entity's embedding dimensions lie in the plane (Fig. 3)."""
    row = loaded.state.model.entity[loaded.state.graph.entity_id[name]].detach()
    phase, modulus = split_entity(row)
    radians = torch.remainder(phase / loaded.state.hake.embedding_range * math.pi + math.pi, 2 * math.pi) - math.pi
    mean = math.atan2(float(torch.sin(radians).mean()), float(torch.cos(radians).mean()))
    return PolarEntity(name, [round(math.degrees(a), 2) for a in radians.tolist()],
                       [round(abs(m), 5) for m in modulus.tolist()],
                       round(float(torch.linalg.vector_norm(modulus) / math.sqrt(modulus.numel())), 5),
                       round(math.degrees(mean), 2))


def _children(triples: list[tuple[str, str, str]], relations: tuple[str, ...]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for h, r, t in triples:
        if r in relations:
            out.setdefault(h, []).append(t)
    return out


def hierarchies(loaded: Loaded, *, object_class: str | None = None, task_category: str | None = None) -> list[Hierarchy]:
    """Fig. 3's pictures for the filters: (a) an object class and its instances, (b) a task instance on
    one of them and its parameters, (c) the category of one of its components and that category's
    component classes, (d) a task category and its task classes. Defaults: Saw and Grasp, as in the
    paper; an unknown class or category falls back to the first one the model knows."""
    triples = loaded.state.triples
    known = loaded.state.graph.entity_id
    instances = _children(triples, ("Instantiate_Object",))
    task_classes = _children(triples, ("Specify_Task",))
    task_instances = _children(triples, ("Instantiate_Task",))
    component_classes = _children(triples, ("Specify_Component",))
    parameters = _children(triples, ("Which_Gripper", "Which_Force", "Which_Component"))
    acts_on = {h: t for h, r, t in triples if r == "Include"}
    cls = _pick(object_class, "Saw", instances)
    category = _pick(task_category, "Grasp", task_classes)
    mine = set(instances.get(cls, []))
    out: list[Hierarchy] = []

    def add(key: str, title: str, relation: str, parent: str | None, children: list[str], first=()) -> None:
        if parent is None or parent not in known:
            return
        ordered = list(dict.fromkeys([c for c in first if c in children] + sorted(children)))
        shown = [c for c in ordered if c in known][:CHILDREN_MAX]
        out.append(Hierarchy(key, title, relation, polar(loaded, parent), [polar(loaded, c) for c in shown],
                             len(ordered) - len(shown)))

    add("object", f"Object class {cls} and its instances", "Instantiate_Object", cls, sorted(mine))
    # The paper's (b): a task of the chosen category on an instance of the class (any category if none).
    on_mine = sorted(t for c in task_classes.get(category, []) for t in task_instances.get(c, []) if acts_on.get(t) in mine)
    on_mine = on_mine or sorted(t for t, o in acts_on.items() if o in mine)
    task = on_mine[0] if on_mine else None
    add("task", f"Task instance {task} and its parameters", "Which_Gripper · Which_Force · Which_Component",
        task, parameters.get(task, []))
    parts = sorted(h for h, r, t in triples if r == "Is_Component_Of" and t in mine)
    part_category = next((c for c, kids in sorted(component_classes.items()) if set(kids) & set(parts)), None)
    add("component", f"Component category {part_category} and its component classes", "Specify_Component",
        part_category, component_classes.get(part_category, []), first=parts)
    add("task_category", f"Task category {category} and its task classes", "Specify_Task", category,
        task_classes.get(category, []), first=[f"{category}_{cls}"])
    return out


def _pick(wanted: str | None, default: str, parents: dict[str, list[str]]) -> str | None:
    for name in (wanted, default):
        if name and name in parents:
            return name
    return min(parents) if parents else None
