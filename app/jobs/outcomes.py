"""What an outcome may say: the failure-reason vocabulary (the one list the service holds; the sim worker
reports from it) and the shape of evidence. Checked before anything is stored, so the history, its
summaries and the CSV export only ever hold outcomes a summary can count."""

from __future__ import annotations

import math
from collections.abc import Mapping

from app.errors import IrmkgError

# Why a task failed, by what the simulated cell measured (README "Running tasks on the simulated robot").
MANIPULATION_FAILURES = (
    "slip", "damage", "no_seal", "suction_lost", "does_not_fit", "deformed", "wrong_tool", "lid_not_opened",
    "not_tilted", "not_straight", "not_squeezed", "not_fastened", "stripped", "unreachable",
    # the job's parameters name a tool, force level or component the cell does not have: the method's answer failed
    "unknown_tool", "invalid_force", "no_such_component",
)
# The task was never tried, whatever the method chose: left out of success rates, counted as `not_run`
# (`unknown_task`: a task category the cell has no motion for).
NOT_RUN = ("object_not_in_cell", "simulator_error", "unknown_task")
# The worker stopped the episode because the job was cancelled while it ran: not a verdict on the parameters.
CANCELLED = ("cancelled",)
FAILURE_REASONS = MANIPULATION_FAILURES + NOT_RUN + CANCELLED
# Left out of success rates and counted as `not_run`: the task was never tried, or not to its end.
NOT_JUDGED = NOT_RUN + CANCELLED

UNIT_SUFFIXES = ("_m", "_deg", "_N", "_Nm", "_MPa", "_s")  # a measurement named with its unit is a number
NUMBER_KEYS = ("steps",)
MAX_DEPTH = 3  # evidence → per-component map → value


class InvalidOutcome(IrmkgError):
    """A failure reason outside the vocabulary, one that contradicts `success`, or evidence that is not
    finite numbers, text, booleans or null (nested in objects or lists)."""

    code = "invalid_outcome"


class OutcomeConflict(IrmkgError):
    """An outcome posted again under the lease it was recorded with, but saying something else."""

    code = "outcome_conflict"


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _evidence_problems(value, path: str, depth: int, measured: bool) -> list[str]:
    if value is None or (isinstance(value, str | bool) and not measured):
        return []
    if _is_number(value):
        return [] if math.isfinite(value) else [f"{path}: {value!r} is not a finite number"]
    if measured and not isinstance(value, Mapping | list):
        return [f"{path}: a measurement in the unit its name gives must be a number, not {value!r}"[:300]]
    if depth >= MAX_DEPTH:
        return [f"{path}: nested deeper than {MAX_DEPTH} levels"]
    if isinstance(value, Mapping):
        found = []
        for k, v in value.items():
            found += _evidence_problems(v, f"{path}.{k}", depth + 1, measured)
        return found
    if isinstance(value, list):
        return [p for i, v in enumerate(value) for p in _evidence_problems(v, f"{path}[{i}]", depth + 1, measured)]
    return [f"{path}: {type(value).__name__} is not a number, text, boolean or null"]


def _measured(key: str) -> bool:
    return key.endswith(UNIT_SUFFIXES) or key in NUMBER_KEYS


def check(success: bool, failure_reason: str | None, evidence: Mapping | None) -> None:
    """Raise InvalidOutcome naming every problem: a success has no failure reason; a failure has one of
    FAILURE_REASONS; evidence values are finite numbers, text, booleans or null, in objects or lists at
    most MAX_DEPTH deep, and a key named with a unit (`lift_height_m`, `peak_contact_force_N`, `steps`)
    holds numbers (or an object of them, e.g. per component)."""
    problems = []
    if success and failure_reason is not None:
        problems.append(f"failure_reason: must be null when success is true, not {failure_reason!r}")
    elif not success and failure_reason not in FAILURE_REASONS:
        given = "required when success is false" if failure_reason is None else f"{failure_reason!r} is not known"
        problems.append(f"failure_reason: {given}; one of {', '.join(FAILURE_REASONS)}")
    for key, value in (evidence or {}).items():
        problems += _evidence_problems(value, f"evidence.{key}", 1, _measured(str(key)))
    if problems:
        raise InvalidOutcome("the outcome does not fit what an outcome may say", details=problems[:50])
