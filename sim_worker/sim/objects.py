"""Objects of the object world in MJCF: one geom per component with its material's friction and its own mass,
placed by a simple assembly rule; lids on slide or hinge joints with the opening force as joint friction,
deformable parts as spring-loaded skins, threaded heads on a screw joint in a tapped fixture.

Assembly (object frame: origin on the table top under the base part, x along the object):
- the base part is the Body, else the Handle, else the first component; it rests on the table;
- a Lid sits on top of the base; a threaded Head sits on top of its shank;
- containers come closed: only for the Open task is the lid on its joint (a slide, or a hinge at the far
  edge) with the opening force as joint friction; for every other task it is latched and moves with the body;
- a Handle beside a Body goes to −x; other Heads and Blades go to +x; parts that do not fit under the base's
  top rest on the table.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sim_worker.world.catalog import Component, ObjectInstance
from sim_worker.world.physics import MATERIALS, TABLE_FRICTION

OBJ_GROUP = 'contype="1" conaffinity="1"'
# Stiff contacts for everything on the table: MuJoCo's default contact softness scales with the body's
# mass, so a 1 g nut under a 25 N grip would sink millimetres into the table.
STIFF = 'solref="0.002 1" solimp="0.95 0.99 0.0005"'
HAND_GAP = 0.035  # m between a side handle and its body, for a finger
SKIN_T = 0.01  # m, thickness of a deformable part's skin plates (thinner ones let a pad tunnel through)
RGBA = {"Metal": ".6 .62 .66 1", "Wood": ".6 .4 .2 1", "Plastic": ".2 .5 .8 1", "Glass": ".7 .9 .95 .6",
        "Ceramic": ".95 .95 .9 1", "Rubber": ".15 .15 .15 1", "Paper": ".85 .75 .55 1", "Fabric": ".5 .3 .6 1",
        "Leather": ".45 .25 .1 1", "Food": ".9 .6 .3 1", "Stone": ".5 .5 .5 1"}


def extents(c: Component) -> tuple[float, float, float]:
    """Full extents (x, y, z) of a component as it rests."""
    if c.shape == "box":
        return c.size  # type: ignore[return-value]
    if c.shape == "sphere":
        return (c.size[0],) * 3
    d, length = c.size
    return (length, d, d) if c.axis == "x" else (d, d, length)


def grip_axis(c: Component) -> int:
    """The horizontal axis (0 = x, 1 = y) two fingers close along: across a side handle (towards the body,
    so the object's weight acts in the pads' plane), else the narrower one, y on a tie."""
    ex, ey, _ = extents(c)
    if c.category == "Handle" and c.mount == "side" and ex <= 0.06:
        return 0
    if c.lid == "hinge" and ex <= 0.135:  # fingers at the lid's sides swing with it, clear of the body
        return 0
    return 0 if ex < ey - 1e-9 else 1


@dataclass
class PartInfo:
    """Where a component is and how it is modelled; positions in the object frame at rest."""

    comp: Component
    index: int
    centre: tuple[float, float, float]
    body: str
    geoms: list[str] = field(default_factory=list)
    skin_joints: list[str] = field(default_factory=list)
    joint: str | None = None  # lid slide/hinge or screw joint

    @property
    def extents(self) -> tuple[float, float, float]:
        return extents(self.comp)

    @property
    def top_z(self) -> float:
        return self.centre[2] + self.extents[2] / 2


@dataclass
class ObjectModel:
    xml: str
    parts: list[PartInfo]
    free: bool  # on a free joint (else clamped in a fixture)
    root_body: str
    hinge_lid_axis: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None  # (point, axis)


def _geom(name: str, c: Component, pos: tuple[float, float, float], *, size_override=None, mass=None) -> str:
    mat = MATERIALS[c.material]
    px, py, pz = pos
    m = c.mass_kg if mass is None else mass
    common = (f'name="{name}" pos="{px:.5f} {py:.5f} {pz:.5f}" mass="{m:.6f}" friction="{mat.friction} 0.001 0.0001" '
              f'condim="4" {STIFF} {OBJ_GROUP} rgba="{RGBA[c.material]}"')
    if size_override is not None:
        sx, sy, sz = size_override
        return f'<geom type="box" size="{sx / 2:.5f} {sy / 2:.5f} {sz / 2:.5f}" {common}/>'
    if c.shape == "box":
        sx, sy, sz = c.size
        return f'<geom type="box" size="{sx / 2:.5f} {sy / 2:.5f} {sz / 2:.5f}" {common}/>'
    if c.shape == "sphere":
        return f'<geom type="sphere" size="{c.size[0] / 2:.5f}" {common}/>'
    d, length = c.size
    euler = ' euler="0 90 0"' if c.axis == "x" else ""
    return f'<geom type="cylinder" size="{d / 2:.5f} {length / 2:.5f}"{euler} {common}/>'


def _layout(obj: ObjectInstance) -> tuple[int, list[tuple[float, float, float]]]:
    comps = list(obj.components)
    cats = [c.category for c in comps]
    base = cats.index("Body") if "Body" in cats else cats.index("Handle") if "Handle" in cats else 0
    bx, by, bz = extents(comps[base])
    centres: list[tuple[float, float, float] | None] = [None] * len(comps)
    centres[base] = (0.0, 0.0, bz / 2)
    left, right = -bx / 2, bx / 2
    stack = bz + sum(extents(c)[2] for c in comps if c.category == "Lid")
    for i, c in enumerate(comps):
        if i == base:
            continue
        ex, ey, ez = extents(c)
        if c.category == "Lid" or (c.thread_seat_Nm is not None and comps[base].category == "Body"):
            centres[i] = (0.0, 0.0, bz + ez / 2)
        elif c.category == "Handle" and c.mount == "top" and comps[base].category == "Body":
            centres[i] = (0.0, 0.0, stack + ez / 2)
        elif c.category == "Handle" and comps[base].category == "Body":
            gap = HAND_GAP
            centres[i] = (left - gap - ex / 2, 0.0, max(ez / 2, bz - ez / 2))  # its top flush with the body's
            left -= gap + ex
        elif c.category == "Handle":
            centres[i] = (left - ex / 2, 0.0, ez / 2)
            left -= ex
        else:
            centres[i] = (right + ex / 2, 0.0, ez / 2 if ez >= bz else max(ez / 2, bz / 2))
            right += ex
    return base, centres  # type: ignore[return-value]


def build_object(obj: ObjectInstance, task: str, pos: tuple[float, float], table_z: float) -> ObjectModel:
    """The object's MJCF body for `task`: free on the table, clamped for Open, mounted in a tapped fixture
    for Screw."""
    base, centres = _layout(obj)
    ox, oy = pos
    screw = task == "Screw" and obj.thread_head is not None
    free = task not in ("Open",) and not screw
    root = "obj"
    parts: list[PartInfo] = []
    inner, hinge = "", None
    screw_parts = ""
    for i, c in enumerate(obj.components):
        cx, cy, cz = centres[i]
        info = PartInfo(c, i, (cx, cy, cz), root)
        name = f"part{i}"
        if c.category == "Lid" and c.lid is not None and task == "Open":
            ex, ey, ez = extents(c)
            info.body = f"lid{i}"
            info.joint = f"lid{i}_joint"
            info.geoms = [name]
            if c.lid == "lift":
                joint = (f'<joint name="{info.joint}" type="slide" axis="0 0 1" range="0 0.3" '
                         f'frictionloss="{c.hold_N or 0.0}" damping="0.5"/>')
            else:  # hinged at the edge facing the robot (-y), so the arm swings it up and away from itself;
                # torque to open = the hold force at the lid centre × half its depth
                joint = (f'<joint name="{info.joint}" type="hinge" axis="1 0 0" pos="0 {-ey / 2:.5f} 0" range="0 130" '
                         f'frictionloss="{(c.hold_N or 0.0) * ey / 2:.5f}" damping="0.02"/>')
                hinge = ((ox + cx, oy + cy - ey / 2, table_z + cz), (1.0, 0.0, 0.0))
            inner += (f'<body name="{info.body}" pos="{cx:.5f} {cy:.5f} {cz:.5f}">{joint}'
                      f'{_geom(name, c, (0, 0, 0))}</body>')
        elif screw and (c.thread_seat_Nm is not None or c is obj.components[base]):
            info.body = "screw"
            info.joint = "screw_joint"
            info.geoms = [name]
            screw_parts += _geom(name, c, (0, 0, cz))
            if c.thread_seat_Nm is None:  # the shank, inside the tapped block
                screw_parts = screw_parts.replace(OBJ_GROUP, 'contype="0" conaffinity="0"')
        elif c.stiffness_N_per_m is not None:
            inner += _deformable(info, name, c, (cx, cy, cz))
        else:
            info.geoms = [name]
            inner += _geom(name, c, (cx, cy, cz))
        parts.append(info)
    if screw:
        seat = obj.thread_head.thread_seat_Nm  # type: ignore[union-attr]
        # Two turns of free running (thread friction half the seating torque), then the head seats at the limit.
        xml = (f'<body name="fixture" pos="{ox} {oy} {table_z}">'
               f'<geom name="fixture_block" type="box" size="0.03 0.03 0.004" pos="0 0 0.004" {OBJ_GROUP} '
               f'friction="{TABLE_FRICTION}" priority="1" rgba=".3 .3 .3 1"/>'
               f'<body name="screw" pos="0 0 0.008">'
               f'<joint name="screw_joint" type="hinge" axis="0 0 -1" range="0 720" solreflimit="0.002 1" solimplimit="0.99 0.999 0.0005" '
               f'frictionloss="{0.5 * seat:.4f}" damping="0.002" armature="1e-5"/>'
               f'{screw_parts}</body>{inner}</body>')
        for p in parts:  # the fixture lifts everything by its block
            p.centre = (p.centre[0], p.centre[1], p.centre[2] + 0.008)
            if p.body != "screw":
                p.body = "fixture"
        return ObjectModel(xml, parts, False, "screw")
    joint = '<freejoint name="obj_free"/>' if free else ""
    xml = f'<body name="{root}" pos="{ox} {oy} {table_z}">{joint}{inner}</body>'
    return ObjectModel(xml, parts, free, root, hinge)


def _deformable(info: PartInfo, name: str, c: Component, centre: tuple[float, float, float]) -> str:
    """A core with two skin plates on springs across the grip axis: each plate 2k, so a finger force F
    compresses the part by F/k in all (the expert's model)."""
    ax = grip_axis(c)
    ext = list(extents(c))
    width = ext[ax]
    skin = min(SKIN_T, 0.2 * width)
    travel = 0.3 * width / 2
    core = list(ext)
    core[ax] = max(width - 2 * (skin + travel), 0.1 * width)
    cx, cy, cz = centre
    xml = _geom(name, c, centre, size_override=tuple(core), mass=c.mass_kg * 0.6)
    info.geoms = [name]
    k = 2 * (c.stiffness_N_per_m or 0.0)
    for side, sgn in (("a", -1), ("b", 1)):
        off = [0.0, 0.0, 0.0]
        off[ax] = sgn * (width / 2 - skin / 2)
        axis = [0, 0, 0]
        axis[ax] = -sgn  # positive travel = inwards
        plate = list(ext)
        plate[ax] = skin
        plate[2 if ax != 2 else 0] *= 0.8
        jn = f"{name}_skin_{side}"
        gname = f"{name}_{side}"
        info.skin_joints.append(jn)
        info.geoms.append(gname)
        xml += (f'<body name="{gname}_body" pos="{cx + off[0]:.5f} {cy + off[1]:.5f} {cz:.5f}">'
                f'<joint name="{jn}" type="slide" axis="{axis[0]} {axis[1]} 0" range="0 {travel:.5f}" '
                f'stiffness="{k:.1f}" damping="{max(2.0, 0.02 * k):.2f}" armature="0.01" solreflimit="0.004 1"/>'
                f'{_geom(gname, c, (0, 0, 0), size_override=tuple(plate), mass=c.mass_kg * 0.2)}</body>')
    return xml
