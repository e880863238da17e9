"""The expert labeller: a physically reasoned policy for gripper type, force level and component.

It reasons from facts the graph never sees (mass, size, friction, crush limits, seal surfaces, thread
torques) with the constants in `sim_worker.world.physics`, which the simulator uses too:

1. Which component. Open → the lid; Screw → the threaded head; Squeeze → the deformable part;
   Lift and Pour → a handle if there is one, else the body; Grasp → a handle (never a blade) else the body;
   Push, Pull, Rotate → the body (at the centre of mass), else a handle. If no gripper can take the preferred
   component, the next one is tried.
2. Which gripper, in order of preference for that component: brittle (glass, ceramic) or food →
   soft gripper, then a suction cup; paper → soft suction cup (a hard lip does not seal on fibres);
   a deformable part held without squeezing → soft gripper; everything else → parallel jaw, then suction
   (hard cup on flat faces, soft cup on curved ones), then the soft gripper. A gripper is feasible at a level
   when it spans the part (jaw stroke 85 mm, soft fingers 130 mm), the cup seals (non-porous, not rough, a flat
   face at least the lip wide or, for the soft cup, curved no tighter than its limit), the grip holds the load
   with the safety factor (2·μ·F ≥ S·load; suction p·A ≥ S·load) and nothing is damaged (finger force under
   the crush limit; compression ≤ 25 % of the width unless squeezing).
3. Which force. The nominal level is Medium (a robust grip), Weak for delicate goods (paper, food,
   crush-limited parts); the first feasible level in [nominal, the other gentle one, Strong] is taken.
   Screws: the smallest torque that seats the thread without exceeding 2.5× the seating torque.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_worker.world.catalog import Component, ObjectInstance
from sim_worker.world.physics import (
    GRASP_MAX_STRAIN,
    GRIP_SAFETY,
    HARD_CUP,
    LEVELS,
    MATERIALS,
    PARALLEL_JAW,
    SCREWDRIVER,
    SOFT_CUP,
    SOFT_GRIPPER,
    SQUEEZE_MIN_M,
    TABLE_FRICTION,
    FingerGripper,
    G,
    SuctionCup,
    suction_force_N,
)

LIFTING_TASKS = ("Grasp", "Lift", "Pour")
DRAGGING_TASKS = ("Push", "Pull", "Rotate")
FINGERS = {g.name: g for g in (PARALLEL_JAW, SOFT_GRIPPER)}
CUPS = {c.name: c for c in (HARD_CUP, SOFT_CUP)}


@dataclass(frozen=True)
class Label:
    gripper: str
    force: str
    component: str  # component class
    reason: str


def applicable_tasks(obj: ObjectInstance) -> list[str]:
    """The task categories that make physical sense on an object."""
    tasks = ["Grasp", "Lift"]
    if obj.lid is not None:
        tasks.append("Open")
    if obj.pourable:
        tasks.append("Pour")
    tasks += ["Push", "Pull", "Rotate"]
    if obj.deformable is not None:
        tasks.append("Squeeze")
    if obj.thread_head is not None:
        tasks.append("Screw")
    return tasks


def load_N(task: str, obj: ObjectInstance, comp: Component) -> float:
    """The force the grip must carry for the task (before the safety factor)."""
    if task in LIFTING_TASKS:
        return obj.mass_kg * G
    if task == "Open":
        return comp.mass_kg * G + (comp.hold_N or 0.0)
    if task in DRAGGING_TASKS:
        return TABLE_FRICTION * obj.mass_kg * G
    return 0.0  # Squeeze: the object rests on the table between the fingers


def finger_check(g: FingerGripper, level: str, task: str, obj: ObjectInstance, comp: Component) -> str | None:
    """None when the fingers do the task at this level, else why not."""
    width = comp.grip_width_m
    if width > g.stroke_m:
        return f"{comp.component_class} is {width * 1000:.0f} mm wide, beyond the {g.stroke_m * 1000:.0f} mm stroke"
    force = g.finger_force_N[level]
    limit = comp.crush_limit_N * g.crush_spread
    if force > limit:
        return f"{force:.0f} N per finger would damage {comp.material.lower()} (limit {limit:.0f} N)"
    k = comp.stiffness_N_per_m
    if task == "Squeeze":
        if k is None or force / k < SQUEEZE_MIN_M:
            squeeze = 0.0 if k is None else force / k * 1000
            return f"{force:.0f} N compresses only {squeeze:.1f} mm"
        return None
    if k is not None and force / k > GRASP_MAX_STRAIN * width:
        return f"{force:.0f} N would squash {comp.component_class} by {force / k * 1000:.0f} mm"
    mu = max(MATERIALS[comp.material].friction, g.min_friction)
    capacity, need = 2 * mu * force, GRIP_SAFETY * load_N(task, obj, comp)
    if capacity < need:
        return f"grip {capacity:.1f} N < {need:.1f} N needed (μ {mu:.2f}, {obj.mass_kg:.2f} kg): slips"
    return None


def seal_check(cup: SuctionCup, comp: Component) -> str | None:
    if comp.is_porous or comp.is_rough:
        return f"no seal on {'porous' if comp.is_porous else 'rough'} {comp.component_class}"
    if comp.material == "Paper" and not cup.seals_on_paper:
        return "a hard lip does not seal on paper fibres"
    face, radius = comp.top_face
    if face < cup.diameter_m:
        return f"top face {face * 1000:.0f} mm is narrower than the {cup.diameter_m * 1000:.0f} mm lip"
    if radius < cup.min_radius_m:
        return f"surface curved at r = {radius * 1000:.0f} mm, too tight for the {cup.name}"
    return None


def cup_check(cup: SuctionCup, level: str, task: str, obj: ObjectInstance, comp: Component) -> str | None:
    if task == "Squeeze":
        return "a suction cup cannot squeeze"
    seal = seal_check(cup, comp)
    if seal:
        return seal
    force, need = suction_force_N(cup, level), cup.safety * load_N(task, obj, comp)
    if force < need:
        return f"suction {force:.0f} N < {need:.1f} N needed: drops"
    return None


def check(gripper: str, level: str, task: str, obj: ObjectInstance, comp: Component) -> str | None:
    """None when `gripper` at `level` does `task` on `comp` physically, else the reason it fails."""
    if gripper == SCREWDRIVER.name:
        if task != "Screw" or comp.thread_seat_Nm is None:
            return "a screwdriver can only turn a threaded head"
        torque = SCREWDRIVER.torque_Nm[level]
        if torque < comp.thread_seat_Nm:
            return f"{torque:.0f} Nm cannot seat a thread that needs {comp.thread_seat_Nm:.1f} Nm"
        if torque > SCREWDRIVER.strip_ratio * comp.thread_seat_Nm:
            return f"{torque:.0f} Nm strips a thread seated at {comp.thread_seat_Nm:.1f} Nm"
        return None
    if task == "Screw":
        return "turning a thread needs the screwdriver"
    if gripper in FINGERS:
        return finger_check(FINGERS[gripper], level, task, obj, comp)
    return cup_check(CUPS[gripper], level, task, obj, comp)


def component_order(task: str, obj: ObjectInstance) -> list[Component]:
    by = lambda *cats: [c for cat in cats for c in obj.components if c.category == cat]  # noqa: E731
    if task == "Open":
        return by("Lid")
    if task == "Screw":
        return [c for c in obj.components if c.thread_seat_Nm is not None]
    if task == "Squeeze":
        return [c for c in obj.components if c.stiffness_N_per_m is not None]
    if task in LIFTING_TASKS:
        order = by("Handle", "Body", "Head", "Lid", "Blade")
    else:
        order = by("Body", "Handle", "Head", "Lid", "Blade")
    return list(dict.fromkeys(order))


def gripper_order(task: str, comp: Component) -> list[str]:
    if task == "Screw":
        return [SCREWDRIVER.name]
    mat = MATERIALS[comp.material]
    flat = comp.top_face[1] == float("inf")
    cups = [HARD_CUP.name, SOFT_CUP.name] if flat else [SOFT_CUP.name, HARD_CUP.name]
    if mat.brittle or comp.material == "Food" or comp.crush_limit_N < PARALLEL_JAW.finger_force_N["Weak"]:
        return [SOFT_GRIPPER.name, *cups, PARALLEL_JAW.name]
    if comp.material == "Paper":
        return [SOFT_CUP.name, SOFT_GRIPPER.name, PARALLEL_JAW.name]
    if comp.stiffness_N_per_m is not None and task != "Squeeze":
        return [SOFT_GRIPPER.name, PARALLEL_JAW.name, *cups]
    return [PARALLEL_JAW.name, *cups, SOFT_GRIPPER.name]


def level_order(task: str, comp: Component) -> list[str]:
    if task == "Screw":
        return list(LEVELS)  # the smallest torque that seats it
    delicate = MATERIALS[comp.material].delicate or comp.crush_limit_N <= 40.0
    return ["Weak", "Medium", "Strong"] if delicate else ["Medium", "Weak", "Strong"]


def label(task: str, obj: ObjectInstance) -> Label:
    """The expert's parameters for `task` on `obj`; raises ValueError if nothing can do it."""
    failures: list[str] = []
    for comp in component_order(task, obj):
        for gripper in gripper_order(task, comp):
            for level in level_order(task, comp):
                why = check(gripper, level, task, obj, comp)
                if why is None:
                    note = "; ".join(failures[-3:])
                    return Label(gripper, level, comp.component_class, note or "preferred choice")
                failures.append(f"{gripper} {level} on {comp.component_class}: {why}")
    raise ValueError(f"no gripper can {task} {obj.name}: " + "; ".join(failures[-6:]))
