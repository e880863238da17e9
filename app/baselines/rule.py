"""RULE: the expert workers' three rules of the paper's §4.3, implemented verbatim.

1. Gripper: a soft gripper for objects made of ceramics, food and glass; a parallel jaw for other objects;
   a soft suction cup for paper; a hard suction cup for metal and glass sheets; an electric screwdriver for
   the screw task.
2. Component: for the open task the lid; the handle, where there is one, for lift and pour; the body or an
   identifiable component for other tasks; for the screw task the screw head.
3. Force: strong for squeeze, medium for the others; low for tasks involving paper or food.

Reading needed to apply them to a description (the rules are a worker's, not a program's):
- "the object is made of" is the material of its body (the first component when it has no body): the
  rules look at the object as a whole, not at the part that is grasped — which is why they misjudge a cup
  with a glass lid on a metal body.
- "sheets" are objects whose class is named a sheet (`..._Sheet`).
- rule 1's specific cases (screw task, paper, sheets) take precedence over the material groups;
  rule 3's damage clause (paper, food) takes precedence over squeeze.
"""

from __future__ import annotations

from app.kg.semantics import ComponentSpec, Parameters, TaskSpec


def _main_material(task: TaskSpec) -> str:
    body = task.object.first("Body") or task.object.components[0]
    return body.material


def _name(comp: ComponentSpec) -> str:
    return comp.component_class or comp.category


def rule_gripper(task: TaskSpec) -> str:
    material = _main_material(task)
    is_sheet = task.object.object_class.endswith("_Sheet")
    if task.task == "Screw":
        return "Electric_Screwdriver"
    if material == "Paper":
        return "Soft_Suction_Cup"
    if is_sheet and material in ("Metal", "Glass"):
        return "Hard_Suction_Cup"
    if material in ("Ceramic", "Food", "Glass"):
        return "Soft_Gripper"
    return "Parallel_Jaw_Gripper"


def rule_component(task: TaskSpec) -> str:
    obj = task.object
    if task.task == "Open" and obj.first("Lid"):
        return _name(obj.first("Lid"))
    if task.task in ("Lift", "Pour") and obj.first("Handle"):
        return _name(obj.first("Handle"))
    if task.task == "Screw" and obj.first("Head"):
        return _name(obj.first("Head"))
    return _name(obj.first("Body") or obj.components[0])


def rule_force(task: TaskSpec) -> str:
    if any(c.material in ("Paper", "Food") for c in task.object.components):
        return "Weak"
    if task.task == "Squeeze":
        return "Strong"
    return "Medium"


def rule_parameters(task: TaskSpec) -> Parameters:
    return Parameters(rule_gripper(task), rule_force(task), rule_component(task))
