"""The simulated robot on clear cases: each end effector's physics and each task's success criterion are
decided by what MuJoCo does to the object."""

from __future__ import annotations

import pytest

from sim_worker.sim.episode import run_episode
from sim_worker.world.catalog import load_world

WORLD = load_world()


def episode(obj: str, task: str, gripper: str, force: str, component: str):
    return run_episode(WORLD.instances[obj], task, gripper, force, component)


def test_a_weak_jaw_lets_a_heavy_motor_slip_that_a_strong_jaw_holds():
    weak = episode("Stepper_Motor_NEMA23_76", "Lift", "Parallel_Jaw_Gripper", "Weak", "Stepper_Motor_Body")
    strong = episode("Stepper_Motor_NEMA23_76", "Lift", "Parallel_Jaw_Gripper", "Strong", "Stepper_Motor_Body")
    assert not weak.success and weak.failure_reason == "slip"
    assert weak.evidence["lift_height_m"] < 0.05
    assert strong.success, strong.message
    assert strong.evidence["lift_height_m"] >= 0.10 and strong.evidence["slip_m"] < 0.01


def test_slip_is_reported_against_the_tool_over_the_raise_and_the_hold():
    """The weak jaw's motor stays on the table while the jaw rises 13 cm: it slipped 13 cm in the grip even
    though it did not move during the hold afterwards (hold_drift_m)."""
    weak = episode("Stepper_Motor_NEMA23_76", "Lift", "Parallel_Jaw_Gripper", "Weak", "Stepper_Motor_Body")
    assert weak.failure_reason == "slip"
    assert weak.evidence["slip_m"] > 0.12 and weak.evidence["hold_drift_m"] < 0.01
    assert "moved 13.0 cm against the tool" in weak.message
    poured = episode("Water_Bottle", "Pour", "Parallel_Jaw_Gripper", "Medium", "Bottle_Body_Plastic")
    assert poured.success and poured.evidence["slip_m"] < 0.005  # measured in the tool's frame: the tilt is no slip


def test_a_suction_cup_does_not_seal_on_fabric():
    r = episode("Canvas_Tool_Bag", "Lift", "Hard_Suction_Cup", "Strong", "Bag_Body")
    assert not r.success and r.failure_reason == "no_seal"
    assert "porous" in r.evidence["seal"] or "narrower" in r.evidence["seal"]


def test_suction_holds_a_flat_sheet_of_metal():
    r = episode("Steel_Sheet_1", "Lift", "Hard_Suction_Cup", "Medium", "Steel_Sheet_Body")
    assert r.success, r.message
    assert r.evidence["seal"] == "sealed"


def test_a_strong_rigid_jaw_damages_glass_that_a_soft_gripper_takes():
    jaw = episode("Glass_Bottle", "Lift", "Parallel_Jaw_Gripper", "Strong", "Bottle_Body_Glass")
    soft = episode("Glass_Bottle", "Lift", "Soft_Gripper", "Medium", "Bottle_Body_Glass")
    assert not jaw.success and jaw.failure_reason == "damage"
    assert jaw.evidence["peak_contact_force_N"]["Bottle_Body_Glass"] > 20.0
    assert soft.success, soft.message


def test_the_screwdriver_at_3_Nm_cannot_seat_a_screw_that_needs_5_Nm():
    weak = episode("M6_Screw", "Screw", "Electric_Screwdriver", "Weak", "Screw_Head")
    medium = episode("M6_Screw", "Screw", "Electric_Screwdriver", "Medium", "Screw_Head")
    assert not weak.success and weak.failure_reason == "not_fastened"
    assert weak.evidence["clamp_torque_Nm"] < 5.0
    # what the service's retry rule reads to rule out the weaker levels too (app.jobs.retries)
    assert weak.evidence["torque_limit_Nm"] < weak.evidence["seating_torque_Nm"]
    assert medium.success, medium.message
    assert medium.evidence["screw_turn_deg"] >= 360 and medium.evidence["clamp_torque_Nm"] >= 4.85


def test_too_much_torque_strips_a_small_thread():
    r = episode("M3_Screw", "Screw", "Electric_Screwdriver", "Strong", "Screw_Head")
    assert not r.success and r.failure_reason == "stripped"


def test_a_gripper_cannot_turn_a_thread():
    r = episode("M6_Screw", "Screw", "Parallel_Jaw_Gripper", "Strong", "Screw_Head")
    assert not r.success and r.failure_reason == "not_fastened"
    assert abs(r.evidence["screw_turn_deg"]) < 360
    assert "torque_limit_Nm" not in r.evidence  # no driver's limit: the retry rule rules out only this choice


@pytest.mark.parametrize(("obj", "task", "gripper", "force", "component", "measure", "at_least"), [
    ("Cross_Saw", "Grasp", "Parallel_Jaw_Gripper", "Medium", "Saw_Handle", "lift_height_m", 0.025),
    ("Cross_Saw", "Lift", "Parallel_Jaw_Gripper", "Medium", "Saw_Handle", "lift_height_m", 0.10),
    ("Glass_Jar", "Open", "Soft_Gripper", "Medium", "Jar_Lid", "lid_raise_m", 0.10),
    ("Cardboard_Box_Large", "Open", "Soft_Suction_Cup", "Weak", "Carton_Lid", "lid_angle_deg", 60.0),
    ("Water_Bottle", "Pour", "Parallel_Jaw_Gripper", "Medium", "Bottle_Body_Plastic", "tilt_deg", 30.0),
    ("Claw_Hammer", "Push", "Parallel_Jaw_Gripper", "Medium", "Hammer_Handle", "displacement_m", 0.10),
    ("Claw_Hammer", "Pull", "Parallel_Jaw_Gripper", "Medium", "Hammer_Handle", "displacement_m", 0.10),
    ("Claw_Hammer", "Rotate", "Parallel_Jaw_Gripper", "Medium", "Hammer_Handle", "turn_deg", 30.0),
    ("Kitchen_Sponge", "Squeeze", "Parallel_Jaw_Gripper", "Medium", "Sponge_Body", "compression_m", 0.005),
    ("M6_Bolt", "Screw", "Electric_Screwdriver", "Strong", "Hex_Head", "screw_turn_deg", 360.0),
])
def test_each_task_succeeds_by_its_measured_criterion(obj, task, gripper, force, component, measure, at_least):
    r = episode(obj, task, gripper, force, component)
    assert r.success, f"{r.failure_reason}: {r.message}"
    assert abs(r.evidence[measure]) >= at_least


def test_opening_fails_when_the_body_is_taken_instead_of_the_lid():
    r = episode("Glass_Jar", "Open", "Soft_Gripper", "Medium", "Jar_Body_Glass")
    assert not r.success and r.failure_reason == "lid_not_opened"
    assert r.evidence["lid_raise_m"] < 0.10


def test_a_suction_cup_cannot_squeeze():
    r = episode("Kitchen_Sponge", "Squeeze", "Soft_Suction_Cup", "Strong", "Sponge_Body")
    assert not r.success and r.failure_reason in ("not_squeezed", "no_seal")
    assert r.evidence.get("compression_m", 0.0) < 0.005


def test_a_screwdriver_cannot_lift_an_object():
    r = episode("Cross_Saw", "Lift", "Electric_Screwdriver", "Medium", "Saw_Handle")
    assert not r.success and r.failure_reason == "wrong_tool"


def test_an_unknown_component_or_tool_fails_without_simulating():
    assert episode("Cross_Saw", "Lift", "Parallel_Jaw_Gripper", "Medium", "Motor_Shaft").failure_reason == "no_such_component"
    assert episode("Cross_Saw", "Lift", "Vacuum_Hand", "Medium", "Saw_Handle").failure_reason == "unknown_tool"


def test_episodes_are_deterministic():
    a = episode("Claw_Hammer", "Rotate", "Parallel_Jaw_Gripper", "Medium", "Hammer_Handle")
    b = episode("Claw_Hammer", "Rotate", "Parallel_Jaw_Gripper", "Medium", "Hammer_Handle")
    strip = lambda e: {k: v for k, v in e.items() if k not in ("wall_time_s", "real_time_factor")}  # noqa: E731
    assert strip(a.evidence) == strip(b.evidence) and a.message == b.message


def test_evidence_reports_time_and_units():
    r = episode("Cross_Saw", "Lift", "Parallel_Jaw_Gripper", "Medium", "Saw_Handle")
    ev = r.evidence
    assert ev["setpoint"] == {"value": 25.0, "unit": "N"}
    assert ev["sim_time_s"] > 1.0 and ev["steps"] > 1000 and ev["wall_time_s"] > 0


@pytest.mark.parametrize("task", ["Fly", "lift", ""])
def test_a_task_category_the_cell_does_not_know_fails_as_unknown_task_without_simulating(task):
    r = episode("M6_Screw", task, "Electric_Screwdriver", "Medium", "Screw_Head")  # not executed as a Screw
    assert not r.success and r.failure_reason == "unknown_task"
    assert repr(task) in r.message and "Grasp, Lift" in r.message and r.evidence["steps"] == 0


def test_the_seed_places_the_object_within_3_mm_and_the_same_seed_repeats_the_episode():
    def run(seed: int):
        r = run_episode(WORLD.instances["Claw_Hammer"], "Rotate", "Parallel_Jaw_Gripper", "Medium", "Hammer_Handle", seed)
        return r, {k: v for k, v in r.evidence.items() if k not in ("wall_time_s", "real_time_factor")}

    (nominal, a), (seeded, b), (_, again) = run(0), run(12345), run(12345)
    assert a["placement_offset_m"] == [0.0, 0.0] and a["seed"] == 0
    assert b["placement_offset_m"] != [0.0, 0.0] and all(abs(v) <= 0.003 for v in b["placement_offset_m"])
    assert b == again  # deterministic under a seed
    assert {k: v for k, v in a.items() if k not in ("seed", "placement_offset_m")} != \
        {k: v for k, v in b.items() if k not in ("seed", "placement_offset_m")}  # the physics saw the difference


def test_an_episode_asked_to_stop_before_it_starts_ends_cancelled_without_simulating():
    r = run_episode(WORLD.instances["Stepper_Motor_NEMA23_76"], "Lift", "Parallel_Jaw_Gripper", "Strong",
                    "Stepper_Motor_Body", stop=lambda: True)
    assert (r.success, r.failure_reason, r.evidence["steps"]) == (False, "cancelled", 0)
    assert r.evidence["stopped_during"] == "mounting the Parallel_Jaw_Gripper" and r.evidence["wall_time_s"] < 1.0
    assert "stopped by a cancel request while mounting the Parallel_Jaw_Gripper" in r.message


def test_an_episode_stops_where_the_stop_finds_it_and_says_how_far_it_got():
    full = episode("Stepper_Motor_NEMA23_76", "Lift", "Parallel_Jaw_Gripper", "Strong", "Stepper_Motor_Body")
    asked = iter(range(10**6))
    r = run_episode(WORLD.instances["Stepper_Motor_NEMA23_76"], "Lift", "Parallel_Jaw_Gripper", "Strong",
                    "Stepper_Motor_Body", stop=lambda: next(asked) >= 400)  # set after 400 stretches of simulation
    assert full.success and r.failure_reason == "cancelled"
    assert 0 < r.evidence["steps"] < full.evidence["steps"]
    assert r.evidence["stopped_during"] == "executing Lift"
    assert f"after {r.evidence['sim_time_s']:.2f} s of simulated time" in r.message
    assert r.evidence["stopped_during"] in r.message
