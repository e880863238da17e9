"""The activation gate: REM below the threshold, or held-out losses against the parent beyond chance."""

import pytest

from app.trainer import GATE_SIGNIFICANCE, gate, sign_test_p


def test_sign_test_p_by_hand():
    assert sign_test_p(0, 0) == 1.0
    assert sign_test_p(1, 0) == 0.5                     # one coin
    assert sign_test_p(3, 0) == 1 / 8
    assert sign_test_p(5, 0) == 1 / 32                  # the fewest clean losses that are significant
    assert sign_test_p(5, 1) == pytest.approx(7 / 64)   # P(X ≥ 5 | n = 6) = (6 + 1) / 64
    assert sign_test_p(0, 4) == 1.0


def heldout(losses: int, wins: int, child: float, parent: float) -> dict:
    return {"heldout_losses": losses, "heldout_wins": wins, "heldout_accuracy": child, "heldout_accuracy_parent": parent}


def test_one_lost_answer_of_a_tiny_heldout_set_does_not_refuse():
    # a 3-triple held-out set, 0.000 against the parent's 0.333: one discordant answer, p = 0.5
    assert gate({"rem": 1.0, **heldout(1, 0, 0.0, 1 / 3)}, min_rem=0.95) == []


def test_losses_beyond_chance_refuse_and_say_why():
    reasons = gate({"rem": 1.0, **heldout(6, 0, 0.4, 0.8)}, min_rem=0.95)
    assert len(reasons) == 1 and "6 answers lost, 0 won" in reasons[0] and "p = 0.016" in reasons[0]
    assert sign_test_p(6, 0) < GATE_SIGNIFICANCE


def test_as_many_wins_as_losses_do_not_refuse():
    assert gate({"rem": 0.99, **heldout(7, 7, 0.7, 0.7)}, min_rem=0.95) == []


def test_forgetting_refuses_whatever_the_heldout_set_says():
    reasons = gate({"rem": 0.90, **heldout(0, 3, 1.0, 0.5)}, min_rem=0.95)
    assert reasons == ["forgets: REM 0.900 < 0.95"]


def test_a_session_without_heldout_triples_is_gated_by_rem_alone():
    assert gate({"rem": 0.96}, min_rem=0.95) == []
    assert gate({}, min_rem=0.95) == []
