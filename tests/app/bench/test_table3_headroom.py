"""Table 3's headroom: what the methods reach together, and the tasks none of them answers right."""

from __future__ import annotations

from app.bench.table3 import headroom
from app.kg.semantics import Parameters

TRUTH = {"Lift_A": Parameters("Jaw", "Medium", "Body"), "Lift_B": Parameters("Jaw", "Strong", "Body"),
         "Push_C": Parameters("Cup", "Weak", "Lid")}


def test_a_task_counts_as_reached_when_any_method_answers_it_right_row_by_row():
    answers = {
        "one": {"Lift_A": Parameters("Jaw", "Weak", "Body"), "Lift_B": Parameters("Jaw", "Medium", "Body"),
                "Push_C": Parameters("Jaw", "Weak", "Lid")},
        "two": {"Lift_A": Parameters("Cup", "Medium", "Body"), "Lift_B": Parameters("Jaw", "Medium", "Handle"),
                "Push_C": Parameters("Jaw", "Medium", "Lid")},
    }
    result = headroom(answers, TRUTH)
    assert result["methods"] == ["one", "two"]
    assert result["any_right"] == {"gripper": 2 / 3, "force": 2 / 3, "component": 1.0, "all": 0.0}
    # Lift_A's gripper and force are each right by one method, but no method has all three right
    assert result["none_right"] == {"gripper": ["Push_C"], "force": ["Lift_B"], "component": [],
                                    "all": ["Lift_A", "Lift_B", "Push_C"]}


def test_one_method_alone_reaches_its_own_accuracy():
    exact = {"only": dict(TRUTH)}
    assert headroom(exact, TRUTH)["any_right"] == {"gripper": 1.0, "force": 1.0, "component": 1.0, "all": 1.0}
