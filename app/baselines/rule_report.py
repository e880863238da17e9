"""How the RULE baseline compares with the expert labels, and why it differs (for `irmkg kg build-seed`)."""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Callable, Iterable

from app.baselines.rule import rule_parameters
from app.kg.semantics import ComponentSpec, ObjectSpec, TaskSpec

FAILURE_CLASSES = (
    ("slips", r"slips|drops"),
    ("damages the part", r"damage|strips|squash"),
    ("too wide for the gripper", r"beyond the .* stroke"),
    ("no suction seal", r"no seal|does not seal|narrower than|curved at"),
    ("torque too low to seat", r"cannot seat"),
    ("wrong tool", r"screwdriver"),
    ("squeeze too weak", r"compresses only"),
)


def failure_class(reason: str) -> str:
    return next((name for name, pattern in FAILURE_CLASSES if re.search(pattern, reason)), "other")


def task_spec(item: dict) -> TaskSpec:
    comps = tuple(ComponentSpec(c["category"], c["material"], c["class"]) for c in item["components"])
    return TaskSpec(item["task"], ObjectSpec(item["object_class"], comps, item["object_instance"]), item["task_instance"])


def compare(items: Iterable[dict], judge: Callable[[dict, str, str, str], str | None]) -> str:
    """A text report: per parameter how often RULE disagrees, and the physics verdict on its choices."""
    items = list(items)
    differs = Counter()
    any_diff = 0
    failures: Counter[str] = Counter()
    examples: dict[str, str] = {}
    for item in items:
        rule = rule_parameters(task_spec(item))
        exp = item["expert"]
        diff = [p for p, v in (("gripper", rule.gripper), ("force", rule.force), ("component", rule.component)) if exp[p] != v]
        differs.update(diff)
        any_diff += bool(diff)
        if diff:
            verdict = judge(item, rule.gripper, rule.force, rule.component)
            cls = failure_class(verdict) if verdict else "still works"
            failures[cls] += 1
            examples.setdefault(
                cls,
                f"{item['task_instance']}: RULE {rule.gripper}/{rule.force}/{rule.component} vs expert "
                f"{exp['gripper']}/{exp['force']}/{exp['component']}" + (f" — {verdict}" if verdict else ""),
            )
    n = len(items)
    lines = [f"RULE vs expert on {n} task instances: differs on {any_diff} ({any_diff / n:.1%})"]
    lines += [f"  {p}: {differs[p]} ({differs[p] / n:.1%})" for p in ("gripper", "force", "component")]
    lines.append("  physics verdict on RULE's differing choices:")
    lines += [f"    {cls}: {k} — e.g. {examples[cls]}" for cls, k in failures.most_common()]
    return "\n".join(lines)
