"""Physical constants of materials and end effectors, shared by the expert labeller and the simulator.

Units: m, kg, N, Nm, MPa, N/m. Friction coefficients are against the robot's hard jaw pads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

G = 9.81  # m/s²
TABLE_FRICTION = 0.4  # object on the steel worktable
PLACEMENT_JITTER_M = 0.003  # a seeded job's object lies up to this far off the table centre in x and in y (m)
LEVELS = ("Weak", "Medium", "Strong")
MATERIALS_ORDER = ("Ceramic", "Fabric", "Food", "Glass", "Leather", "Metal", "Paper", "Plastic", "Rubber", "Stone", "Wood")
CATEGORIES = ("Body", "Head", "Blade", "Handle", "Lid")
TASKS = ("Grasp", "Lift", "Open", "Pour", "Push", "Pull", "Rotate", "Squeeze", "Screw")


@dataclass(frozen=True)
class Material:
    friction: float  # μ against the jaw pads
    crush_N: float  # per-finger force of a rigid jaw that damages it (inf: not crushable at our forces)
    density: float  # kg/m³, for reference and inertia checks
    porous: bool = False  # air leaks through: no suction seal
    rough: bool = False  # a cup lip cannot seal on it
    brittle: bool = False  # point loads chip or crack it
    delicate: bool = False  # handled with the least force that works


MATERIALS: dict[str, Material] = {
    "Ceramic": Material(0.50, 30.0, 2400, brittle=True),
    "Fabric": Material(0.60, math.inf, 300, porous=True),
    "Food": Material(0.50, 12.0, 900, porous=True, delicate=True),
    "Glass": Material(0.40, 20.0, 2500, brittle=True),
    "Leather": Material(0.60, math.inf, 900, porous=True),
    "Metal": Material(0.40, math.inf, 7800),
    "Paper": Material(0.45, 20.0, 700, delicate=True),
    "Plastic": Material(0.45, 60.0, 1100),
    "Rubber": Material(0.90, math.inf, 1200),
    "Stone": Material(0.60, math.inf, 2300, rough=True),
    "Wood": Material(0.50, math.inf, 650),
}


@dataclass(frozen=True)
class FingerGripper:
    """Two fingers closing horizontally on a component."""

    name: str
    stroke_m: float  # widest grip
    finger_force_N: dict[str, float]  # normal force per finger at each level
    min_friction: float  # the pad's own friction (MuJoCo takes the larger of the two)
    crush_spread: float  # how much more force the contact spreads before damage than a rigid pad


@dataclass(frozen=True)
class SuctionCup:
    name: str
    diameter_m: float  # lip diameter: the flat face must be at least this wide
    effective_area_m2: float  # calibration: holding force = setpoint pressure × effective area
    min_radius_m: float  # smallest surface curvature radius it still seals on (inf: flat only)
    seals_on_paper: bool
    safety: float  # holding force / load required (Schmalz: ≥ 1.5 smooth, ≥ 2 porous or rough)


@dataclass(frozen=True)
class Screwdriver:
    name: str
    torque_Nm: dict[str, float]
    strip_ratio: float  # torque above strip_ratio × seating torque strips the thread


PRESSURE_MPA = {"Weak": 1.0, "Medium": 1.5, "Strong": 2.0}
# Soft pneumatic fingers: normal force per finger = pressure × effective area (8 mm²).
SOFT_FINGER_AREA_M2 = 8e-6

PARALLEL_JAW = FingerGripper("Parallel_Jaw_Gripper", 0.14, {"Weak": 15.0, "Medium": 25.0, "Strong": 35.0}, 0.3, 1.0)
SOFT_GRIPPER = FingerGripper(
    "Soft_Gripper", 0.15, {lv: p * 1e6 * SOFT_FINGER_AREA_M2 for lv, p in PRESSURE_MPA.items()}, 0.8, 3.0
)
HARD_CUP = SuctionCup("Hard_Suction_Cup", 0.040, 4.0e-5, math.inf, False, 2.0)
SOFT_CUP = SuctionCup("Soft_Suction_Cup", 0.050, 3.0e-5, 0.02, True, 2.0)
SCREWDRIVER = Screwdriver("Electric_Screwdriver", {"Weak": 3.0, "Medium": 5.0, "Strong": 8.0}, 2.5)

GRIP_SAFETY = 2.0  # friction grip: 2·μ·F ≥ S·load (DESIGN: typical S 2–4; accelerations of a moving arm)
SQUEEZE_MIN_M = 0.005  # a squeeze must visibly alter the shape
GRASP_MAX_STRAIN = 0.25  # a grasp "without altering the shape": compression ≤ 25 % of the grip width


def suction_force_N(cup: SuctionCup, level: str) -> float:
    return PRESSURE_MPA[level] * 1e6 * cup.effective_area_m2
