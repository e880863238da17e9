"""What a failure rules out of a job's ranked alternatives (`app.jobs.retries`), row by row of its table,
and the joint ranking itself."""

from __future__ import annotations

import itertools

import pytest

from app.jobs import retries
from app.kg.semantics import Parameters
from app.kge.predict import Ranked

JAW, CUP, SOFT = "Parallel_Jaw_Gripper", "Hard_Suction_Cup", "Soft_Gripper"
HANDLE, BLADE = "Saw_Handle", "Saw_Blade"
FAILED = Parameters(JAW, "Medium", HANDLE)
ALL = [{"gripper": g, "force": f, "component": c}
       for g, f, c in itertools.product((JAW, CUP), ("Weak", "Medium", "Strong"), (HANDLE, BLADE))]


def left(schema, reason):
    return {(a["gripper"], a["force"], a["component"]) for a in retries.remaining(schema, ALL, FAILED, reason)}


def everything_but(*out):
    return {(a["gripper"], a["force"], a["component"]) for a in ALL} - set(out)


@pytest.mark.parametrize("reason", ["damage", "deformed", "stripped"])
def test_too_strong_rules_out_the_same_grip_at_the_same_or_a_stronger_level(schema, reason):
    assert left(schema, reason) == everything_but((JAW, "Medium", HANDLE), (JAW, "Strong", HANDLE))


@pytest.mark.parametrize("reason", ["slip", "suction_lost"])
def test_too_weak_rules_out_the_same_grip_at_the_same_or_a_weaker_level(schema, reason):
    assert left(schema, reason) == everything_but((JAW, "Medium", HANDLE), (JAW, "Weak", HANDLE))


@pytest.mark.parametrize("reason", ["no_seal", "does_not_fit"])
def test_a_grip_that_cannot_work_there_rules_out_that_tool_on_that_component(schema, reason):
    assert left(schema, reason) == everything_but(*((JAW, f, HANDLE) for f in ("Weak", "Medium", "Strong")))


@pytest.mark.parametrize("reason", ["wrong_tool", "unknown_tool"])
def test_a_wrong_tool_rules_out_the_tool_everywhere(schema, reason):
    assert {g for g, _, _ in left(schema, reason)} == {CUP} and len(left(schema, reason)) == 6


def test_an_invalid_level_and_a_missing_component_rule_out_what_they_name(schema):
    assert left(schema, "invalid_force") == everything_but((JAW, "Medium", HANDLE), (JAW, "Medium", BLADE))
    assert {c for _, _, c in left(schema, "no_such_component")} == {BLADE} and len(left(schema, "no_such_component")) == 6


@pytest.mark.parametrize("reason", ["not_tilted", "lid_not_opened", "not_fastened", "unreachable"])
def test_other_failures_rule_out_only_the_choice_that_failed(schema, reason):
    assert left(schema, reason) == everything_but((JAW, "Medium", HANDLE))


def test_an_under_torqued_screw_rules_out_the_same_and_weaker_levels_of_that_driver_there(schema):
    drv, head, shank = "Electric_Screwdriver", "Screw_Head", "Screw_Shank"
    failed = Parameters(drv, "Medium", head)
    every = [{"gripper": g, "force": f, "component": c}
             for g, f, c in itertools.product((drv, JAW), ("Weak", "Medium", "Strong"), (head, shank))]

    def after(evidence):
        return {(a["gripper"], a["force"], a["component"])
                for a in retries.remaining(schema, every, failed, "not_fastened", evidence)}

    everything = {(a["gripper"], a["force"], a["component"]) for a in every}
    under = {"torque_limit_Nm": 5.0, "seating_torque_Nm": 6.5, "screw_turn_deg": 720.0}
    assert after(under) == everything - {(drv, "Medium", head), (drv, "Weak", head)}
    # the limit was enough (the bit missed, the thread jammed), or a gripper's wrist turned it: only the choice
    for evidence in ({**under, "torque_limit_Nm": 8.0}, {"seating_torque_Nm": 6.5, "screw_turn_deg": 40.0}, None,
                     {"torque_limit_Nm": True, "seating_torque_Nm": 6.5}):
        assert after(evidence) == everything - {(drv, "Medium", head)}


def test_the_joint_ranking_multiplies_the_probabilities_and_leaves_out_the_first_choice():
    grip = Ranked([JAW, SOFT], [0, 0], [0.6, 0.4])
    force = Ranked(["Medium", "Strong", "Weak"], [0, 0, 0], [0.5, 0.3, 0.2])
    part = Ranked([HANDLE, BLADE], [0, 0], [0.9, 0.1])
    got = retries.ranked(grip, force, part)
    assert len(got) == 2 * 3 * 2 - 1
    assert [(a["gripper"], a["force"], a["component"]) for a in got[:3]] == [
        (SOFT, "Medium", HANDLE), (JAW, "Strong", HANDLE), (JAW, "Weak", HANDLE)]  # 0.18, 0.162, 0.108 (a tie,
    assert got[0]["probability"] == pytest.approx(0.4 * 0.5 * 0.9)                # the better gripper first)
    assert got[1]["probabilities"] == {"gripper": 0.6, "force": 0.3, "component": 0.9}
    assert [a["probability"] for a in got] == sorted((a["probability"] for a in got), reverse=True)
    assert len(retries.ranked(grip, force, part, limit=4)) == 4
