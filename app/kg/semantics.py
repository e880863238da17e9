"""What the service knows about a task on an object: semantics only (class, components, materials), as
the Recognition step of the paper delivers them. Physical facts (mass, size) never appear here."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ComponentSpec:
    category: str  # Component_Category: Body, Head, Blade, Handle, Lid
    material: str  # Material_Class
    component_class: str | None = None  # known component class, if any


@dataclass(frozen=True)
class ObjectSpec:
    object_class: str
    components: tuple[ComponentSpec, ...]
    name: str | None = None  # Object_Instance, if known

    def first(self, category: str) -> ComponentSpec | None:
        return next((c for c in self.components if c.category == category), None)


@dataclass(frozen=True)
class TaskSpec:
    task: str  # Task_Category
    object: ObjectSpec
    task_instance: str | None = None


@dataclass(frozen=True)
class Parameters:
    gripper: str
    force: str
    component: str  # a component class, or a category when the class is unknown
