"""RULE (paper §4.3) applied verbatim, rule by rule."""

from __future__ import annotations

import pytest

from app.baselines.rule import rule_parameters
from app.kg.semantics import ComponentSpec, ObjectSpec, TaskSpec


def task(category, object_class, *components):
    comps = tuple(ComponentSpec(cat, mat, f"{object_class}_{cat}_{mat}") for cat, mat in components)
    return TaskSpec(category, ObjectSpec(object_class, comps))


@pytest.mark.parametrize(
    ("t", "gripper"),
    [
        (task("Grasp", "Mug", ("Body", "Ceramic"), ("Handle", "Ceramic")), "Soft_Gripper"),
        (task("Grasp", "Bread", ("Body", "Food")), "Soft_Gripper"),
        (task("Lift", "Beaker", ("Body", "Glass")), "Soft_Gripper"),
        (task("Lift", "Cardboard_Box", ("Body", "Paper")), "Soft_Suction_Cup"),
        (task("Lift", "Steel_Sheet", ("Body", "Metal")), "Hard_Suction_Cup"),
        (task("Lift", "Glass_Sheet", ("Body", "Glass")), "Hard_Suction_Cup"),
        (task("Lift", "Wrench", ("Body", "Metal")), "Parallel_Jaw_Gripper"),
        (task("Screw", "Screw", ("Head", "Metal"), ("Body", "Metal")), "Electric_Screwdriver"),
        # the object's material is its body's: a glass lid on a metal cup does not make it glass
        (task("Open", "Cup", ("Body", "Metal"), ("Lid", "Glass")), "Parallel_Jaw_Gripper"),
        # no body: the first component stands for the object
        (task("Grasp", "Saw", ("Handle", "Wood"), ("Blade", "Metal")), "Parallel_Jaw_Gripper"),
    ],
)
def test_rule_one_gripper(t, gripper):
    assert rule_parameters(t).gripper == gripper


@pytest.mark.parametrize(
    ("t", "component"),
    [
        (task("Open", "Jar", ("Body", "Glass"), ("Lid", "Metal")), "Jar_Lid_Metal"),
        (task("Lift", "Mug", ("Body", "Ceramic"), ("Handle", "Ceramic")), "Mug_Handle_Ceramic"),
        (task("Pour", "Jug", ("Body", "Plastic"), ("Handle", "Plastic")), "Jug_Handle_Plastic"),
        (task("Grasp", "Mug", ("Body", "Ceramic"), ("Handle", "Ceramic")), "Mug_Body_Ceramic"),
        (task("Push", "Saw", ("Handle", "Wood"), ("Blade", "Metal")), "Saw_Handle_Wood"),
        (task("Screw", "Bolt", ("Body", "Metal"), ("Head", "Metal")), "Bolt_Head_Metal"),
    ],
)
def test_rule_two_component(t, component):
    assert rule_parameters(t).component == component


@pytest.mark.parametrize(
    ("t", "force"),
    [
        (task("Squeeze", "Sponge", ("Body", "Plastic")), "Strong"),
        (task("Push", "Brick", ("Body", "Stone")), "Medium"),
        (task("Rotate", "Valve", ("Body", "Metal")), "Medium"),
        (task("Lift", "Notebook", ("Body", "Paper")), "Weak"),
        (task("Grasp", "Sandwich_Box", ("Body", "Plastic"), ("Lid", "Food")), "Weak"),
        (task("Squeeze", "Bread", ("Body", "Food")), "Weak"),  # damage avoidance comes first
    ],
)
def test_rule_three_force(t, force):
    assert rule_parameters(t).force == force
