"""The guess every "unknown …" error offers: the name meant when the input misspells, miscases or inflects one."""

from __future__ import annotations

import pytest

from app.errors import did_you_mean

REASONS = ("slip", "damage", "stripped", "deformed", "no_seal")


@pytest.mark.parametrize(("name", "known", "guess"), [
    ("slipped", REASONS, "slip"),  # an inflection of slip, not the look-alike stripped
    ("damaged", REASONS, "damage"),
    ("Slip", REASONS, "slip"),
    ("stripd", REASONS, "stripped"),
    ("lift_plier_1", ("Lift_Plier_1", "Lift_Plier_12"), "Lift_Plier_1"),
    ("Lifts", ("Lift", "Grasp"), "Lift"),
    ("wobble", REASONS, None),
    ("x" * 201, ("x" * 201,), None),  # no guess for a long input
])
def test_the_guess(name, known, guess):
    assert did_you_mean(name, known) == (f"did you mean {guess}?" if guess else None)
