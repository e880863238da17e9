"""The expert labeller on clear physical cases."""

from __future__ import annotations

import pytest

from sim_worker.labelling.expert import applicable_tasks, check, label
from sim_worker.world.catalog import Component, ObjectInstance


def pair(lab):
    return lab.gripper, lab.force


def comp(category, material, shape="box", size=(0.05, 0.05, 0.05), mass=0.2, cls=None, **kw):
    return Component(category, cls or f"{category}_{material}", material, shape, tuple(size), mass, **kw)


def obj(name, *components, cls="Thing", **kw):
    return ObjectInstance(name, cls, tuple(components), **kw)


def test_a_heavy_motor_needs_a_strong_jaw_where_a_light_one_takes_medium():
    light = obj("Nema17", comp("Body", "Metal", size=(0.042, 0.042, 0.04), mass=0.35), cls="Stepper_Motor")
    heavy = obj("Nema23", comp("Body", "Metal", size=(0.057, 0.057, 0.076), mass=1.2), cls="Stepper_Motor")
    assert pair(label("Lift", light)) == ("Parallel_Jaw_Gripper", "Medium")
    assert pair(label("Lift", heavy)) == ("Parallel_Jaw_Gripper", "Strong")
    assert "slips" in check("Parallel_Jaw_Gripper", "Medium", "Lift", heavy, heavy.components[0])


def test_a_glass_lid_is_opened_with_the_soft_gripper_and_a_jaw_at_medium_breaks_it():
    cup = obj(
        "Glass_Lid_Cup",
        comp("Body", "Metal", "cylinder", (0.08, 0.10), 0.25),
        comp("Lid", "Glass", "cylinder", (0.085, 0.012), 0.09, lid="lift", hold_N=3.0),
        cls="Cup",
    )
    assert "Open" in applicable_tasks(cup)
    assert label("Open", cup).gripper == "Soft_Gripper"
    assert label("Open", cup).component == "Lid_Glass"
    assert "damage" in check("Parallel_Jaw_Gripper", "Medium", "Open", cup, cup.components[1])


def test_a_sheet_wider_than_any_stroke_is_lifted_by_suction():
    sheet = obj("Steel_Sheet_1", comp("Body", "Metal", size=(0.5, 0.3, 0.002), mass=2.3), cls="Steel_Sheet")
    lab = label("Lift", sheet)
    assert lab.gripper == "Hard_Suction_Cup"
    assert "beyond" in check("Parallel_Jaw_Gripper", "Strong", "Lift", sheet, sheet.components[0])


def test_paper_takes_the_soft_cup_with_the_least_force():
    box = obj("Carton", comp("Body", "Paper", size=(0.3, 0.2, 0.15), mass=0.3), cls="Cardboard_Box")
    assert pair(label("Lift", box)) == ("Soft_Suction_Cup", "Weak")
    assert "paper" in check("Hard_Suction_Cup", "Strong", "Lift", box, box.components[0])


def test_suction_never_seals_on_fabric():
    rag = obj("Rag", comp("Body", "Fabric", size=(0.3, 0.3, 0.01), mass=0.05), cls="Rag")
    assert "porous" in check("Soft_Suction_Cup", "Strong", "Lift", rag, rag.components[0])


def test_screw_torque_is_the_smallest_that_seats_without_stripping():
    def screw(seat):
        return obj(f"Screw_{seat}", comp("Body", "Metal", "cylinder", (0.004, 0.02), 0.003),
                   comp("Head", "Metal", "cylinder", (0.008, 0.003), 0.001, thread_seat_Nm=seat), cls="Screw")
    assert pair(label("Screw", screw(1.5))) == ("Electric_Screwdriver", "Weak")
    assert label("Screw", screw(4.5)).force == "Medium"
    assert label("Screw", screw(6.5)).force == "Strong"
    s = screw(6.5)
    assert "cannot seat" in check("Electric_Screwdriver", "Medium", "Screw", s, s.components[1])
    s = screw(1.5)
    assert "strips" in check("Electric_Screwdriver", "Strong", "Screw", s, s.components[1])


def test_squeeze_needs_visible_compression_and_grasping_must_not_squash():
    sponge = obj("Sponge_1", comp("Body", "Plastic", size=(0.1, 0.07, 0.03), mass=0.02, stiffness_N_per_m=500.0), cls="Sponge")
    assert "Squeeze" in applicable_tasks(sponge)
    assert label("Squeeze", sponge).force in ("Weak", "Medium", "Strong")
    assert "squash" in check("Parallel_Jaw_Gripper", "Strong", "Grasp", sponge, sponge.components[0])
    rigid = obj("Block", comp("Body", "Wood"), cls="Block")
    assert "Squeeze" not in applicable_tasks(rigid)


def test_tools_are_grasped_by_the_handle_never_the_blade():
    saw = obj("Cross_Saw", comp("Handle", "Wood", size=(0.12, 0.035, 0.11), mass=0.2),
              comp("Blade", "Metal", size=(0.45, 0.0012, 0.11), mass=0.28), cls="Saw")
    assert label("Grasp", saw).component == "Handle_Wood"


def test_an_impossible_task_raises_with_the_reasons():
    boulder = obj("Boulder", comp("Body", "Stone", size=(0.5, 0.5, 0.4), mass=20.0), cls="Rock")
    with pytest.raises(ValueError, match="no gripper can Lift Boulder"):
        label("Lift", boulder)
