"""The calibration figures of `irmkg bench table3` and `bench foldin`, on answers worked out by hand."""

from __future__ import annotations

import math

import pytest

from app.bench.calibration import Calibration


def test_figures_on_four_answers_worked_out_by_hand():
    cal = Calibration()
    cal.add("gripper", ["Jaw", "Cup"], [0.95, 0.05], "Jaw")  # right at 0.95
    cal.add("gripper", ["Jaw", "Cup"], [0.95, 0.05], "Cup")  # wrong at 0.95: the truth had 0.05
    cal.add("gripper", ["Cup", "Jaw"], [0.6, 0.4], "Cup")  # right at 0.6
    cal.add("gripper", ["Cup", "Jaw"], [0.8, 0.2], "Soft")  # the truth not offered at all
    c = cal.summary()["gripper"]
    assert c["n"] == 4 and c["accuracy"] == 0.5 and c["wrong"] == 2
    assert c["mean_probability"] == pytest.approx((0.95 + 0.95 + 0.6 + 0.8) / 4)
    assert c["log_loss"] == pytest.approx(-(math.log(0.95) + math.log(0.05) + math.log(0.6) + math.log(1e-12)) / 4)
    # bins: [0.9, 1.0) holds the two at 0.95, one right: |1 − 1.9|; [0.6, 0.7) one right at 0.6: |1 − 0.6|;
    # [0.8, 0.9) one wrong at 0.8: |0 − 0.8|
    assert c["ece"] == pytest.approx((0.9 + 0.4 + 0.8) / 4)
    # under 0.9: the answers at 0.6 (right) and 0.8 (wrong)
    assert c["flagged_share"] == 0.5 and c["wrong_flagged"] == 1


def test_rows_are_kept_apart_and_a_probability_of_one_falls_in_the_top_bin():
    cal = Calibration()
    cal.add("force", ["Medium", "Weak"], [1.0, 0.0], "Medium")
    cal.add("component", ["Body"], [1.0], "Body")
    s = cal.summary()
    assert set(s) == {"force", "component"}
    assert s["force"]["ece"] == 0.0 and s["force"]["log_loss"] == 0.0 and s["force"]["flagged_share"] == 0.0
