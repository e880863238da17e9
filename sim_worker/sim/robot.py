"""The hybrid robot in MJCF: an AGV (planar base joints) carrying a 6-DoF arm with a tool flange, and an
automatic tool changer whose rack holds the five end effectors.

Frames and units: world z up, metres, kilograms, newtons. The arm's tool axis is the flange's +z; working
on the table it points down. Every end effector's tool-centre point (TCP) is a site named `tcp_<tool>`:
between the finger pads for the two finger grippers, on the lip face of the suction cups, at the bit tip of
the screwdriver.

Collision groups (contype / conaffinity): the table, fixtures and objects are group 1; tools are group 2 and
touch only group 1; arm links and the AGV do not collide (the planner keeps them clear of the table).
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_worker.world.physics import HARD_CUP, PARALLEL_JAW, SOFT_CUP, SOFT_GRIPPER

TABLE_TOP_Z = 0.40  # m
TABLE_CENTRE = (0.0, 0.0)
STATION_BASE = (0.0, -0.55)  # where the AGV parks to work on the table (base centre, facing +y)
RACK_BASE = (-1.4, -0.55)  # where it parks at the tool rack
DECK_Z = 0.30  # AGV deck height
SHOULDER_Z = DECK_Z + 0.22
ARM_LINKS = (0.50, 0.46)  # upper arm, forearm
WRIST = (0.08, 0.06, 0.06)  # wrist links to the flange
RACK_Y = 0.45  # rack row ahead of the AGV at the rack
RACK_TOP_Z = 0.55
RACK_SPACING = 0.16

ARM_JOINTS = ("j1", "j2", "j3", "j4", "j5", "j6")
ARM_HOME = (1.5708, 0.35, 1.6, 1.19, 0.0, 0.0)  # tool pointing down ahead of the base


@dataclass(frozen=True)
class ToolSpec:
    name: str  # the Gripper_Type entity it implements
    kind: str  # fingers | cup | driver
    length: float  # flange to TCP, m
    stroke: float = 0.0  # finger grippers: widest opening, m
    cup_diameter: float = 0.0
    pad_friction: float = 0.3
    soft: bool = False  # compliant pads / lip (softer contact)
    crush_spread: float = 1.0  # contact load spread of the pad relative to a rigid jaw (damage threshold ×)


PAD_HALF = (0.006, 0.015, 0.025)  # finger pad half sizes: thickness (closing axis), width, height
PALM_BOTTOM = 0.064  # tool z of the palm's underside; the fingers reach below it to the pad tips
TOOLS: tuple[ToolSpec, ...] = (
    ToolSpec(PARALLEL_JAW.name, "fingers", 0.125, stroke=PARALLEL_JAW.stroke_m, pad_friction=PARALLEL_JAW.min_friction,
             crush_spread=PARALLEL_JAW.crush_spread),
    ToolSpec(SOFT_GRIPPER.name, "fingers", 0.125, stroke=SOFT_GRIPPER.stroke_m, pad_friction=SOFT_GRIPPER.min_friction,
             soft=True, crush_spread=SOFT_GRIPPER.crush_spread),
    # A cup spreads its load over the lip annulus and the sealed face, a jaw over a line: ×6.
    ToolSpec(HARD_CUP.name, "cup", 0.10, cup_diameter=HARD_CUP.diameter_m, pad_friction=0.8, crush_spread=6.0),
    ToolSpec(SOFT_CUP.name, "cup", 0.11, cup_diameter=SOFT_CUP.diameter_m, pad_friction=0.9, soft=True,
             crush_spread=6.0),
    ToolSpec("Electric_Screwdriver", "driver", 0.16),
)
TOOL_BY_NAME = {t.name: t for t in TOOLS}


def tool_key(name: str) -> str:
    return {"Parallel_Jaw_Gripper": "jaw", "Soft_Gripper": "soft", "Hard_Suction_Cup": "hcup",
            "Soft_Suction_Cup": "scup", "Electric_Screwdriver": "drv"}[name]


def rack_slot(i: int) -> tuple[float, float, float]:
    """World position of tool i's coupling in the rack (the flange docks here)."""
    return (RACK_BASE[0] + (i - 2) * RACK_SPACING, RACK_BASE[1] + RACK_Y, RACK_TOP_Z + 0.20)


def _tool_body(spec: ToolSpec, pos: tuple[float, float, float]) -> tuple[str, str]:
    """(body XML, actuator XML) of one end effector, hanging tool-axis-down in its rack slot."""
    k = tool_key(spec.name)
    x, y, z = pos
    solref = 'solref="0.01 1" solimp="0.8 0.95 0.002"' if spec.soft else 'solref="0.002 1" solimp="0.95 0.99 0.0005"'
    # The tool frame's +z is the tool axis; hanging in the rack it points down (rotated 180° about x).
    head = (f'<body name="tool_{k}" pos="{x} {y} {z}" euler="180 0 0" gravcomp="1">'
            f'<freejoint name="tool_{k}_free"/>'
            f'<geom name="{k}_coupling" type="cylinder" size="0.035 0.012" pos="0 0 0.012" mass="0.25" '
            f'contype="0" conaffinity="0" rgba=".3 .3 .35 1"/>')
    act = ""
    if spec.kind == "fingers":
        half_open = spec.stroke / 2
        body = (f'<geom name="{k}_palm" type="box" size="{half_open + 0.02} 0.025 0.02" pos="0 0 {PALM_BOTTOM - 0.02}" mass="0.35" '
                f'contype="2" conaffinity="1" rgba=".5 .5 .55 1"/>')
        for side, sgn in (("l", -1), ("r", 1)):
            px = sgn * (half_open + PAD_HALF[0])
            body += (f'<body name="{k}_finger_{side}" pos="{px} 0 0" gravcomp="1">'
                     f'<joint name="{k}_slide_{side}" type="slide" axis="{-sgn} 0 0" range="0 {half_open}" '
                     f'damping="40" armature="0.01"/>'
                     f'<geom name="{k}_link_{side}" type="box" size="0.004 {PAD_HALF[1]} 0.025" '
                     f'pos="{sgn * 0.002} 0 0.075" mass="0.03" contype="2" conaffinity="1" rgba=".4 .4 .45 1"/>'
                     f'<geom name="{k}_pad_{side}" type="box" size="{PAD_HALF[0]} {PAD_HALF[1]} {PAD_HALF[2]}" '
                     f'pos="0 0 {spec.length}" mass="0.02" friction="{spec.pad_friction} 0.003 0.0001" condim="4" '
                     f'{solref} contype="2" conaffinity="1" rgba="{".9 .5 .2 1" if spec.soft else ".2 .2 .2 1"}"/>'
                     f'</body>')
        # One drive closes both fingers through a rack and pinion (the joint coupling in robot_xml), so a
        # grip cannot float sideways; the drive's force is shared by the two fingers (set to 2 × per finger).
        act += (f'<position name="{k}_grip" joint="{k}_slide_l" kp="12000" '
                f'ctrlrange="0 {half_open + 0.012}" forcerange="-1 1"/>')
        body += f'<site name="tcp_{k}" pos="0 0 {spec.length}" size="0.004"/>'
    elif spec.kind == "cup":
        r = spec.cup_diameter / 2
        body = (f'<geom name="{k}_stem" type="cylinder" size="0.01 0.03" pos="0 0 0.054" mass="0.1" '
                f'contype="0" conaffinity="0" rgba=".5 .5 .55 1"/>'
                f'<body name="{k}_cup" pos="0 0 {spec.length - 0.006}" gravcomp="1">'
                f'<geom name="{k}_lip" type="cylinder" size="{r} 0.006" mass="0.02" '
                f'friction="{spec.pad_friction} 0.003 0.0001" condim="4" {solref} contype="2" conaffinity="1" '
                f'rgba=".15 .35 .8 1"/></body>'
                f'<site name="tcp_{k}" pos="0 0 {spec.length}" size="0.004"/>')
        act = f'<adhesion name="{k}_vacuum" body="{k}_cup" ctrlrange="0 1" gain="1"/>'
    else:  # screwdriver: a torque-limited spindle with a bit
        body = (f'<geom name="{k}_motor" type="cylinder" size="0.025 0.05" pos="0 0 0.074" mass="0.6" '
                f'contype="0" conaffinity="0" rgba=".2 .5 .3 1"/>'
                f'<body name="{k}_spindle" pos="0 0 0.124" gravcomp="1">'
                f'<joint name="{k}_spin" type="hinge" axis="0 0 1" damping="0.02" armature="0.002"/>'
                f'<geom name="{k}_bit" type="cylinder" size="0.002 0.018" pos="0 0 {spec.length - 0.124 - 0.018}" '
                f'mass="0.01" contype="2" conaffinity="1" rgba=".8 .8 .8 1"/></body>'
                f'<site name="tcp_{k}" pos="0 0 {spec.length}" size="0.004"/>')
        act = f'<velocity name="{k}_torque" joint="{k}_spin" kv="2" ctrlrange="-20 20" forcerange="-1 1"/>'
    return head + body + "</body>", act


def robot_xml() -> tuple[str, str, str]:
    """(worldbody XML, actuator XML, equality XML) of the AGV, the arm, the rack and the five tools."""
    bx, by = RACK_BASE
    l1, l2 = ARM_LINKS
    w1, w2, w3 = WRIST
    link = 'contype="0" conaffinity="0"'
    agv = (
        f'<body name="agv" pos="0 0 0">'
        f'<joint name="base_x" type="slide" axis="1 0 0" damping="2000" armature="50"/>'
        f'<joint name="base_y" type="slide" axis="0 1 0" damping="2000" armature="50"/>'
        f'<joint name="base_yaw" type="hinge" axis="0 0 1" damping="500" armature="20"/>'
        f'<geom name="agv_chassis" type="box" size="0.35 0.28 0.11" pos="0 0 0.17" mass="150" {link} rgba=".9 .7 .1 1"/>'
        + "".join(f'<geom type="cylinder" size="0.06 0.02" pos="{sx * 0.25} {sy * 0.2} 0.06" euler="0 90 0" mass="2" {link} '
                  f'rgba=".1 .1 .1 1"/>' for sx in (-1, 1) for sy in (-1, 1))
        + f'<body name="arm_base" pos="0 0 {DECK_Z}" gravcomp="1">'
        f'<geom type="cylinder" size="0.07 0.05" pos="0 0 0.05" mass="4" {link} rgba=".7 .7 .7 1"/>'
        f'<body name="link1" pos="0 0 0.1" gravcomp="1"><joint name="j1" axis="0 0 1" range="-200 200" damping="60" armature="0.5"/>'
        f'<geom type="cylinder" size="0.06 0.06" pos="0 0 0.06" mass="3" {link} rgba=".8 .8 .8 1"/>'
        f'<body name="link2" pos="0 0 0.12" gravcomp="1"><joint name="j2" axis="0 1 0" range="-130 130" damping="60" armature="0.5"/>'
        f'<geom type="capsule" fromto="0 0 0 0 0 {l1}" size="0.05" mass="4" {link} rgba=".8 .8 .8 1"/>'
        f'<body name="link3" pos="0 0 {l1}" gravcomp="1"><joint name="j3" axis="0 1 0" range="-160 160" damping="40" armature="0.3"/>'
        f'<geom type="capsule" fromto="0 0 0 0 0 {l2}" size="0.04" mass="2.5" {link} rgba=".8 .8 .8 1"/>'
        f'<body name="link4" pos="0 0 {l2}" gravcomp="1"><joint name="j4" axis="0 1 0" range="-150 150" damping="20" armature="0.1"/>'
        f'<geom type="cylinder" size="0.035 {w1 / 2}" pos="0 0 {w1 / 2}" mass="1" {link} rgba=".6 .6 .6 1"/>'
        f'<body name="link5" pos="0 0 {w1}" gravcomp="1"><joint name="j5" axis="1 0 0" range="-150 150" damping="20" armature="0.1"/>'
        f'<geom type="cylinder" size="0.035 {w2 / 2}" pos="0 0 {w2 / 2}" mass="0.8" {link} rgba=".6 .6 .6 1"/>'
        f'<body name="link6" pos="0 0 {w2}" gravcomp="1"><joint name="j6" axis="0 0 1" range="-450 450" damping="10" armature="0.05"/>'
        f'<geom type="cylinder" size="0.035 {w3 / 2}" pos="0 0 {w3 / 2}" mass="0.5" {link} rgba=".3 .3 .3 1"/>'
        f'<site name="flange" pos="0 0 {w3}" size="0.005"/>'
        '</body></body></body></body></body></body></body></body>'
    )
    rack = (f'<body name="rack" pos="{bx} {by + RACK_Y} 0">'
            f'<geom type="box" size="{RACK_SPACING * 2.6} 0.08 {RACK_TOP_Z / 2}" pos="0 0 {RACK_TOP_Z / 2}" '
            f'contype="0" conaffinity="0" rgba=".4 .4 .45 1"/></body>')
    tools, acts, eqs = "", "", ""
    for i, spec in enumerate(TOOLS):
        k = tool_key(spec.name)
        body, act = _tool_body(spec, rack_slot(i))
        tools += body
        acts += act
        if spec.kind == "fingers":
            eqs += (f'<joint name="{k}_sync" joint1="{k}_slide_r" joint2="{k}_slide_l" polycoef="0 1 0 0 0" '
                    f'solref="0.002 1"/>')
        eqs += (f'<weld name="rack_{k}" body1="tool_{k}" body2="rack" solref="0.005 1"/>'
                f'<weld name="flange_{k}" body1="tool_{k}" body2="link6" active="false" solref="0.004 1" '
                f'relpose="0 0 {-w3} 1 0 0 0"/>')
    kp = (8000, 8000, 6000, 2500, 2500, 1500)
    for j, g in zip(ARM_JOINTS, kp, strict=True):
        acts += f'<position name="act_{j}" joint="{j}" kp="{g}" forcerange="-400 400" ctrlrange="-8 8"/>'
    for j, g in (("base_x", 2e5), ("base_y", 2e5), ("base_yaw", 5e4)):
        acts += f'<position name="act_{j}" joint="{j}" kp="{g}" ctrlrange="-10 10" forcerange="-1e5 1e5"/>'
    return agv + rack + tools, acts, eqs
