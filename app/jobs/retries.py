"""Trying the model's next choice after a physical failure.

A method-irmkg job may ask for `retries`: when its execution fails for a manipulation reason, the service
queues a follow-up job with the best alternative the failure has not ruled out. The alternatives are the
joint choices (gripper, force level, component) ranked by the product of the model's three probabilities;
they are fixed at submission with the job, so a model activated later never changes what a chain tries.

What a failure rules out follows from what the cell measured, not only the choice itself:

| failure reason                  | ruled out (besides the choice that failed)                             |
|---------------------------------|------------------------------------------------------------------------|
| damage, deformed, stripped      | the same gripper on the same component at the same or a stronger level |
| slip, suction_lost              | the same gripper on the same component at the same or a weaker level   |
| not_fastened, under-torqued (*) | the same gripper on the same component at the same or a weaker level   |
| no_seal, does_not_fit           | the same gripper on the same component, at any level                   |
| wrong_tool, unknown_tool        | the same gripper, anywhere                                             |
| invalid_force                   | the same gripper at the same level                                     |
| no_such_component               | the same component, with any gripper                                   |
| anything else                   | only the choice that failed                                            |

Force levels compare by their order in the schema's closed vocabulary (weakest first: Weak, Medium,
Strong); a gripper's setpoints rise with it. (*) An under-torqued screw is told apart from one the tool could
not turn at all (a gripper's wrist, a bit that missed the head) by the outcome's evidence: the driver's torque
limit at the level tried (`torque_limit_Nm`) is below what the thread needs to seat (`seating_torque_Nm`), and a
weaker level's limit is lower still. A task that was never tried or was stopped (`outcomes.NOT_JUDGED`) rules nothing out and is
not retried: it says nothing about the parameters."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from app.kg.schema import GraphSchema
from app.kg.semantics import Parameters
from app.kge.predict import Ranked

MAX_RETRIES = 5
MAX_STORED = 24  # alternatives kept with a job: enough for MAX_RETRIES after failures that rule out many

TOO_STRONG = ("damage", "deformed", "stripped")
TOO_WEAK = ("slip", "suction_lost")
NOT_HERE = ("no_seal", "does_not_fit")
NOT_THIS_TOOL = ("wrong_tool", "unknown_tool")


def ranked(gripper: Ranked, force: Ranked, component: Ranked, limit: int = MAX_STORED) -> list[dict]:
    """The joint choices best first by the product of the three probabilities, leaving out the first
    choice itself (the job executes it): [{"gripper", "force", "component", "probability" (the product),
    "probabilities" (each choice's own)}]. Ties keep the order of the single rankings."""
    joint = [(pg * pf * pc, i, j, k)
             for i, pg in enumerate(gripper.probabilities)
             for j, pf in enumerate(force.probabilities)
             for k, pc in enumerate(component.probabilities)]
    joint.sort(key=lambda x: (-x[0], x[1], x[2], x[3]))
    return [{"gripper": gripper.names[i], "force": force.names[j], "component": component.names[k],
             "probability": round(p, 6),
             "probabilities": {"gripper": round(gripper.probabilities[i], 6), "force": round(force.probabilities[j], 6),
                               "component": round(component.probabilities[k], 6)}}
            for p, i, j, k in joint if (i, j, k) != (0, 0, 0)][:limit]


def _level(schema: GraphSchema, force: str) -> int:
    members = schema.entity_types[schema.relation("Which_Force").range].members or ()
    return members.index(force) if force in members else -1


def _under_torqued(reason: str, evidence: Mapping | None) -> bool:
    """A screw left unfastened by a driver whose torque limit is below what the thread needs to seat."""
    limit, needed = (evidence or {}).get("torque_limit_Nm"), (evidence or {}).get("seating_torque_Nm")
    numbers = all(isinstance(v, int | float) and not isinstance(v, bool) for v in (limit, needed))
    return reason == "not_fastened" and numbers and limit < needed


def rules_out(schema: GraphSchema, failed: Parameters, reason: str, candidate: dict,
              evidence: Mapping | None = None) -> bool:
    """Whether a failure of `failed` for `reason`, with the outcome's `evidence`, rules `candidate` out (the
    table above)."""
    g, f, c = candidate["gripper"], candidate["force"], candidate["component"]
    if (g, f, c) == (failed.gripper, failed.force, failed.component):
        return True
    same_grip, same_part = g == failed.gripper, c == failed.component
    if reason in TOO_STRONG:
        return same_grip and same_part and _level(schema, f) >= _level(schema, failed.force)
    if reason in TOO_WEAK or _under_torqued(reason, evidence):
        return same_grip and same_part and _level(schema, f) <= _level(schema, failed.force)
    if reason in NOT_HERE:
        return same_grip and same_part
    if reason in NOT_THIS_TOOL:
        return same_grip
    if reason == "invalid_force":
        return same_grip and f == failed.force
    if reason == "no_such_component":
        return same_part
    return False


def remaining(schema: GraphSchema, alternatives: Sequence[dict], failed: Parameters, reason: str,
              evidence: Mapping | None = None) -> list[dict]:
    """The alternatives a failure leaves, best first."""
    return [a for a in alternatives if not rules_out(schema, failed, reason, a, evidence)]
