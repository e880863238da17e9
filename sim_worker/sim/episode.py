"""One task episode on the hybrid robot: change to the job's tool, drive to the worktable, take the
designated component with the job's force, execute the task, and judge success from the simulated state.

Success criteria (paper §4.3), all measured on the simulated object:
  Grasp    the component is held (object raised with the tool, slip ≤ 1 cm) without altering its shape
  Lift     object raised ≥ 10 cm and still held at the end
  Open     lid raised ≥ 10 cm off its seat (a hinged lid: swung ≥ 60°), body and lid undamaged
  Pour     object raised and tilted ≥ 30°
  Push     object moved ≥ 10 cm away, straight (drift ≤ 3 cm) with its orientation kept (≤ 10°)
  Pull     the same towards the robot
  Rotate   object turned ≥ 30° about the vertical
  Squeeze  the deformable part compressed ≥ 5 mm, undamaged
  Screw    the head turned ≥ 360° and fastened (seated with at least its seating torque, not stripped)
Damage anywhere: the peak contact force of a tool on a component above the component's crush limit × the
tool's load spread (soft pads spread the load), filtered over 20 ms as a force gauge would.

What MuJoCo cannot model itself is decided from the simulated contact, never from the job's parameters:
a suction cup seals only when its lip rests, aligned, on surfaces that are neither porous nor rough, fully
on a face at least as wide as the lip and not curved tighter than the cup tolerates (a hard lip does not
seal on paper fibres); the vacuum then pulls with pressure × effective area through MuJoCo's adhesion.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from sim_worker.sim.objects import PartInfo, grip_axis
from sim_worker.sim.robot import PAD_HALF, PALM_BOTTOM, STATION_BASE, TABLE_TOP_Z, TOOL_BY_NAME, tool_key
from sim_worker.sim.scene import TIMESTEP, Cell, Pose, Stopped, Unreachable, rot_about, rot_down
from sim_worker.world.catalog import ObjectInstance
from sim_worker.world.physics import (
    GRASP_MAX_STRAIN,
    HARD_CUP,
    LEVELS,
    PARALLEL_JAW,
    PLACEMENT_JITTER_M,
    PRESSURE_MPA,
    SCREWDRIVER,
    SOFT_CUP,
    SOFT_GRIPPER,
    SQUEEZE_MIN_M,
    TASKS,
    suction_force_N,
)

LIFT_M, OPEN_M, TILT_DEG, MOVE_M, TURN_DEG = 0.10, 0.10, 30.0, 0.10, 30.0
HINGE_OPEN_DEG = 60.0
DAMAGE_TOLERANCE = 1.02  # a rated crush limit is exceeded beyond the force gauge's 2 % resolution
CUPS = {HARD_CUP.name: HARD_CUP, SOFT_CUP.name: SOFT_CUP}
FINGERS = {PARALLEL_JAW.name: PARALLEL_JAW, SOFT_GRIPPER.name: SOFT_GRIPPER}


@dataclass
class Result:
    success: bool
    failure_reason: str | None
    message: str
    evidence: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"success": self.success, "failure_reason": self.failure_reason, "message": self.message,
                "evidence": self.evidence}


def placement(seed: int) -> tuple[float, float]:
    """Where the job's seed puts the object, as an (x, y) offset from the table centre in m. The physics has
    no noise of its own; the seed is its one source of variation. Seed 0 (the service's default, used by the
    Table 4 suite and the seed check) is the nominal placement; any other seed draws each axis uniformly
    within ±PLACEMENT_JITTER_M, the same for the same seed."""
    if seed == 0:
        return 0.0, 0.0
    dx, dy = np.random.default_rng(seed).uniform(-PLACEMENT_JITTER_M, PLACEMENT_JITTER_M, size=2)
    return float(dx), float(dy)


def setpoint(gripper: str, level: str) -> tuple[float, str]:
    if gripper in FINGERS and gripper == PARALLEL_JAW.name:
        return PARALLEL_JAW.finger_force_N[level], "N"
    if gripper == SCREWDRIVER.name:
        return SCREWDRIVER.torque_Nm[level], "Nm"
    return PRESSURE_MPA[level], "MPa"


class Episode:
    """One task episode. `stop` (e.g. a threading.Event's `is_set`) is asked before each stretch of
    simulation: once it says True the episode ends early with the outcome `cancelled`, saying how far it got."""

    def __init__(self, obj: ObjectInstance, task: str, gripper: str, force: str, component: str, seed: int = 0,
                 stop: Callable[[], bool] | None = None):
        self.obj, self.task, self.gripper, self.force, self.seed = obj, task, gripper, force, seed
        self.placement = placement(seed)
        self.cell = Cell(obj, task, self.placement)
        self.cell.stop = stop
        self.phase = "setting up"  # what the robot is doing, for the message of an episode stopped early
        self.part = self._resolve(component)
        self.ev: dict = {}
        self.peak: dict[int, float] = {}  # component index → filtered peak tool contact force, N
        self._window: dict[int, list[float]] = {}
        self.cup_geoms: set[int] = set()
        self.sealed = False
        self.drv_engaged = False

    def _resolve(self, component: str) -> PartInfo | None:
        parts = self.cell.obj_model.parts
        return (next((p for p in parts if p.comp.component_class == component), None)
                or next((p for p in parts if p.comp.category == component), None))

    # ------------------------------------------------------------------ measurement
    def _geom_part(self) -> dict[int, PartInfo]:
        out = {}
        for p in self.cell.obj_model.parts:
            for g in p.geoms:
                out[self.cell.geom(g)] = p
        return out

    def _observe(self) -> None:
        """Filtered peak contact force of the tool on each component."""
        m, d = self.cell.model, self.cell.data
        force = np.zeros(6)
        per: dict[int, float] = {}
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = c.geom1, c.geom2
            p = self.gp.get(g1) or self.gp.get(g2)
            other = g2 if g1 in self.gp else g1
            if p is None or other not in self.tool_geoms:
                continue
            mujoco.mj_contactForce(m, d, i, force)
            key = (p.index, other)
            per[key] = per.get(key, 0.0) + abs(force[0])
        for p in self.cell.obj_model.parts:
            now = max((f for (idx, _), f in per.items() if idx == p.index), default=0.0)
            w = self._window.setdefault(p.index, [])
            w.append(now)
            if len(w) > 5:
                del w[0]
            self.peak[p.index] = max(self.peak.get(p.index, 0.0), sum(w) / 5)

    def _obj_state(self) -> tuple[np.ndarray, np.ndarray]:
        b = self.cell.body(self.cell.obj_model.root_body)
        d = self.cell.data
        return d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy()

    def _part_world(self, p: PartInfo) -> np.ndarray:
        """Current world centre of a part (from its body's pose and its rest offset)."""
        d = self.cell.data
        b = self.cell.body(p.body)
        g = self.cell.geom(p.geoms[0])
        return d.geom_xpos[g].copy() if b >= 0 else np.array(p.centre)

    # ------------------------------------------------------------------ episode
    def run(self) -> Result:
        t0 = time.perf_counter()
        try:
            result = self._run()
        except Unreachable as exc:
            result = Result(False, "unreachable", str(exc))
        except Stopped as exc:
            self.ev["stopped_during"] = self.phase
            result = Result(False, "cancelled", f"stopped by a cancel request while {self.phase}, after "
                            f"{exc.steps * TIMESTEP:.2f} s of simulated time")
        cell = self.cell
        result.evidence.update(self.ev)
        result.evidence["peak_contact_force_N"] = {
            p.comp.component_class: round(self.peak.get(p.index, 0.0), 2) for p in cell.obj_model.parts}
        sim_t = cell.steps * TIMESTEP
        wall = time.perf_counter() - t0
        result.evidence.update(sim_time_s=round(sim_t, 3), steps=cell.steps, wall_time_s=round(wall, 3),
                               real_time_factor=round(sim_t / wall, 1) if wall > 0 else None)
        value, unit = setpoint(self.gripper, self.force) if self.force in LEVELS and self._known_tool() else (None, None)
        result.evidence["setpoint"] = {"value": value, "unit": unit}
        result.evidence.update(seed=self.seed, placement_offset_m=[round(v, 5) for v in self.placement])
        return result

    def _known_tool(self) -> bool:
        return self.gripper in TOOL_BY_NAME

    def _run(self) -> Result:
        if self.task not in TASKS:
            return Result(False, "unknown_task", f"no task category {self.task!r} (the cell executes "
                          f"{', '.join(TASKS)})")
        if not self._known_tool():
            return Result(False, "unknown_tool", f"the tool changer has no {self.gripper}")
        if self.force not in LEVELS:
            return Result(False, "invalid_force", f"unknown force level {self.force!r}")
        if self.part is None:
            names = ", ".join(p.comp.component_class for p in self.cell.obj_model.parts)
            return Result(False, "no_such_component", f"{self.obj.name} has no such component (it has {names})")
        cell = self.cell
        self.gp = self._geom_part()
        self.phase = f"mounting the {self.gripper}"
        cell.change_tool(self.gripper)
        tool = cell.tool
        assert tool is not None
        k = tool_key(tool.name)
        m = cell.model
        self.tool_geoms = {g for g in range(m.ngeom)
                           if mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) and
                           mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g).startswith(f"{k}_")}
        cell.observers.append(self._observe)
        self._configure(k)
        part = self.part
        grasp = self._grasp_pose(part)
        above = Pose(grasp.pos + [0, 0, 0.10], grasp.rot)
        q_above = cell.ik(STATION_BASE, cell.flange_for_tcp(above), cell.data.ctrl[cell.arm_act])
        if tool.kind == "fingers":
            self._preshape(k)
        self.phase = "driving to the worktable"
        cell.drive_to_station(q_above)
        self.obj_start, self.rot_start = self._obj_state()
        self.ev["component"] = part.comp.component_class
        self.phase = f"approaching {part.comp.component_class}"
        blocked = self._approach(above, grasp)
        if blocked:
            return blocked
        self.phase = f"taking {part.comp.component_class}"
        held = self._take(k)
        if isinstance(held, Result):
            return held
        self.phase = f"executing {self.task}"
        return self._execute(k, grasp)

    def _configure(self, k: str) -> None:
        cell, m = self.cell, self.cell.model
        if self.gripper in FINGERS:
            f = FINGERS[self.gripper].finger_force_N[self.force]
            m.actuator_forcerange[cell.act[f"{k}_grip"]] = [-2 * f, 2 * f]  # shared by two fingers
            self.ev["finger_force_N"] = round(f, 2)
        elif self.gripper in CUPS:
            f = suction_force_N(CUPS[self.gripper], self.force)
            m.actuator_gainprm[cell.act[f"{k}_vacuum"], 0] = f
            self.ev["suction_force_N"] = round(f, 2)
        else:
            t = SCREWDRIVER.torque_Nm[self.force]
            m.actuator_forcerange[cell.act[f"{k}_torque"]] = [-t, t]
            self.ev["torque_limit_Nm"] = t

    def _grasp_pose(self, part: PartInfo) -> Pose:
        cx, cy, cz = self._part_world(part)
        ex, ey, ez = part.extents
        top, bottom = cz + ez / 2, cz - ez / 2
        tool = self.cell.tool
        assert tool is not None
        others = [p for p in self.cell.obj_model.parts if p is not part and self._over(p, cx, cy)]
        if tool.kind == "fingers":
            half = PAD_HALF[2]
            # The pads may not reach below the table or onto a part underneath the one they take.
            floor = max([TABLE_TOP_Z + 0.0002] + [self._part_world(p)[2] + p.extents[2] / 2 + 0.001
                                                 for p in others if self._part_world(p)[2] < cz - 1e-4])
            covered = any(self._part_world(p)[2] > cz + 1e-4 for p in others)
            dragging = self.task in ("Push", "Pull", "Rotate") and ez > 2 * half
            low = bottom + 0.002 if dragging else top - 2 * half - (0.002 if covered else 0)
            # ... nor so low that the palm meets the top of the object.
            uppermost = max([top] + [self._part_world(p)[2] + p.extents[2] / 2 for p in others])
            low = max(low, uppermost + 0.005 - (tool.length + half - PALM_BOTTOM))
            return Pose(np.array([cx, cy, max(floor, low) + half]), rot_down(grip_axis(part.comp)))
        if tool.kind == "cup":
            # The cup goes on the free part of the top: the centre, or a quarter of the way along the face
            # when something else (a carrying handle) stands on the centre. It lands on whatever is uppermost.
            for dx, dy in ((0, 0), (ex / 4, 0), (-ex / 4, 0), (0, ey / 4), (0, -ey / 4)):
                x, y = cx + dx, cy + dy
                above = [p for p in others if self._over(p, x, y) and self._part_world(p)[2] > cz
                         and p.comp.category != "Lid"]
                if not above:
                    break
            else:
                x, y = cx, cy
            covers = [p for p in self.cell.obj_model.parts if p is not part and self._over(p, x, y)]
            top = max([top] + [self._part_world(p)[2] + p.extents[2] / 2 for p in covers])
            return Pose(np.array([x, y, top - 0.0003]), rot_down(grip_axis(part.comp)))
        top = max([top] + [self._part_world(p)[2] + p.extents[2] / 2 for p in others])
        return Pose(np.array([cx, cy, top - 0.0005]), rot_down(0))  # the bit seats 0.5 mm into the drive

    def _over(self, p: PartInfo, x: float, y: float) -> bool:
        px, py, _ = self._part_world(p)
        ex, ey, _ = p.extents
        return abs(px - x) < ex / 2 and abs(py - y) < ey / 2

    def _preshape(self, k: str) -> None:
        """Open the fingers just wider than the part (a real gripper pre-shapes before it descends)."""
        cell = self.cell
        width = self.part.extents[grip_axis(self.part.comp)]
        q = max(0.0, (cell.tool.stroke - width - 0.03) / 2)
        cell.data.ctrl[cell.act[f"{k}_grip"]] = q

    def _approach(self, above: Pose, grasp: Pose) -> Result | None:
        """Guarded descent: stops if the tool meets the object before the grasp height."""
        cell = self.cell
        steps = 12
        for i in range(1, steps + 1):
            s = i / steps
            w = Pose(above.pos + (grasp.pos - above.pos) * s, grasp.rot)
            cell.move_tcp([w], 0.5 / steps)
            if i < steps and self._tool_contact_force() > 15.0:
                tcp = cell.tcp_pose().pos
                self.ev["blocked_at_m"] = round(float(tcp[2] - grasp.pos[2]), 4)
                width = self.part.extents[grip_axis(self.part.comp)] if self.part else 0
                why = (f"{self.part.comp.component_class} ({width * 1000:.0f} mm) does not fit between the open "
                       f"fingers of the {self.gripper}" if cell.tool.kind == "fingers" else
                       f"the {self.gripper} met the object {tcp[2] - grasp.pos[2]:.3f} m above the grasp point")
                return Result(False, "does_not_fit", why)
        cell.run(0.1)
        return None

    def _tool_contact_force(self) -> float:
        m, d = self.cell.model, self.cell.data
        f6, total = np.zeros(6), 0.0
        for i in range(d.ncon):
            c = d.contact[i]
            if c.geom1 in self.tool_geoms or c.geom2 in self.tool_geoms:
                mujoco.mj_contactForce(m, d, i, f6)
                total += abs(f6[0])
        return total

    def _lip_contacts(self) -> list[tuple[int, np.ndarray]]:
        d = self.cell.data
        out = []
        for i in range(d.ncon):
            c = d.contact[i]
            if c.geom1 in self.tool_geoms or c.geom2 in self.tool_geoms:
                other = c.geom2 if c.geom1 in self.tool_geoms else c.geom1
                out.append((other, c.frame[:3].copy()))
        return out

    def _take(self, k: str) -> Result | None:
        """Close the fingers / apply vacuum / engage the bit."""
        cell, d = self.cell, self.cell.data
        tool = cell.tool
        assert tool is not None
        if tool.kind == "fingers":
            # Close at 8 cm/s until just past the expected contact (no impact), then squeeze at the force limit.
            acts = [cell.act[f"{k}_grip"]]
            start = float(d.ctrl[acts[0]])
            contact = max(start, (tool.stroke - self.part.extents[grip_axis(self.part.comp)]) / 2)
            end = min(contact + 0.012, float(cell.model.actuator_ctrlrange[acts[0], 1]))
            n = max(1, int((end - start) / 0.08 / 0.005))
            for i in range(1, n + 1):
                d.ctrl[acts] = start + (end - start) * i / n
                cell.run(0.005)
            d.ctrl[acts] = cell.model.actuator_ctrlrange[acts[0], 1]
            cell.run(0.3)
            return None
        if tool.kind == "cup":
            cell.run(0.05)
            why = self._seal(CUPS[self.gripper])
            self.ev["seal"] = why or "sealed"
            if why is None:
                self.sealed = True
                d.ctrl[cell.act[f"{k}_vacuum"]] = 1.0
            cell.run(0.3)
            return None
        # screwdriver: the bit must sit on a threaded head
        cell.run(0.05)
        heads = {cell.geom(g) for p in cell.obj_model.parts if p.comp.thread_seat_Nm is not None for g in p.geoms}
        touching = {g for g, _ in self._lip_contacts()}
        if self.task == "Screw" and heads & touching and cell.obj_model.root_body == "screw":
            e = cell.eq("bit_coupling")
            d.eq_active[e] = 1
            cell.model.eq_data[e, 0] = cell.joint_q("screw_joint") - cell.joint_q("drv_spin")
            cell.model.eq_data[e, 1] = 1.0
            self.drv_engaged = True
        return None

    def _seal(self, cup) -> str | None:
        """Why the cup does not seal on what its lip touches (None: it seals)."""
        contacts = self._lip_contacts()
        if not contacts:
            return "the lip touches nothing"
        tool_axis = self.cell.tcp_pose().rot[:, 2]
        for g, normal in contacts:
            p = self.gp.get(g)
            if p is None:
                return "the lip rests on the table or fixture"
            c = p.comp
            if abs(float(np.dot(normal, tool_axis))) < math.cos(math.radians(15)):
                return f"the lip is not square to {c.component_class}"
            if c.is_porous or c.is_rough:
                return f"air leaks through the {'porous' if c.is_porous else 'rough'} surface of {c.component_class}"
            if c.material == "Paper" and not cup.seals_on_paper:
                return "a hard lip does not seal on paper fibres"
            face, radius = c.top_face
            if face < cup.diameter_m:
                return (f"the {face * 1000:.0f} mm face of {c.component_class} is narrower than the "
                        f"{cup.diameter_m * 1000:.0f} mm lip")
            if radius < cup.min_radius_m:
                return f"{c.component_class} is curved at r = {radius * 1000:.0f} mm, too tight for the {cup.name}"
        return None

    # ------------------------------------------------------------------ task motions
    def _execute(self, k: str, grasp: Pose) -> Result:
        task, cell = self.task, self.cell
        start_tcp = cell.tcp_pose()
        if task in ("Grasp", "Lift", "Pour"):
            h = 0.03 if task == "Grasp" else 0.13
            in_tool = self._in_tool_frame()
            self._straight(start_tcp, np.array([0, 0, h]), 0.35 + 3 * h)
            if task == "Pour":
                self._tilt(cell.tcp_pose(), 45.0, 0.8)
            obj_hold = self._part_world(self.part)
            cell.run(0.5)
            return self._judge_lifting(h, obj_hold, in_tool)
        if task == "Open":
            return self._open(start_tcp)
        if task in ("Push", "Pull"):
            # Fingers drag along their closing axis, so the pads carry the load by normal force; a tall object
            # dragged across the pads' plane would tip in the grip.
            along = grip_axis(self.part.comp) if cell.tool.kind == "fingers" else 1
            direction = np.zeros(3)
            direction[along] = 1.0 if task == "Push" else -1.0
            if along == 1 and task == "Push":
                direction[1] = 1.0
            self._straight(start_tcp, direction * 0.13 + [0, 0, 0.002], 1.0)
            cell.run(0.3)
            return self._judge_move(direction)
        if task == "Rotate":
            self._turn(start_tcp, 45.0, 1.0)
            cell.run(0.3)
            return self._judge_turn()
        if task == "Squeeze":
            cell.run(0.4)
            return self._judge_squeeze()
        if task == "Screw":
            return self._screw(k)
        raise AssertionError(f"no motion for task {task!r}")  # _run refuses tasks outside TASKS

    def _straight(self, start: Pose, delta: np.ndarray, seconds: float) -> None:
        n = max(2, int(np.linalg.norm(delta) / 0.01))
        self.cell.move_tcp([Pose(start.pos + delta * (i / n), start.rot) for i in range(1, n + 1)], seconds)

    def _tilt(self, start: Pose, deg: float, seconds: float) -> None:
        # Tilt about the horizontal axis across the fingers (the grip resists that moment in the pads'
        # plane), in the sense that raises the object's centre of mass over the grip rather than into the table.
        axis = start.rot[:, 1]
        com = self.cell.data.xipos[self.cell.body(self.cell.obj_model.root_body)] - start.pos
        if np.cross(axis, com)[2] < 0:
            axis = -axis
        n = 9
        self.cell.move_tcp([Pose(start.pos, rot_about(axis, math.radians(deg) * i / n) @ start.rot)
                            for i in range(1, n + 1)], seconds)

    def _turn(self, start: Pose, deg: float, seconds: float) -> None:
        n = 9
        z = np.array([0.0, 0.0, 1.0])
        self.cell.move_tcp([Pose(start.pos + [0, 0, 0.002], rot_about(z, math.radians(deg) * i / n) @ start.rot)
                            for i in range(1, n + 1)], seconds)

    # ------------------------------------------------------------------ judging
    def _damage(self) -> Result | None:
        tool = self.cell.tool
        for p in self.cell.obj_model.parts:
            limit = p.comp.crush_limit_N * tool.crush_spread
            peak = self.peak.get(p.index, 0.0)
            if peak > limit * DAMAGE_TOLERANCE:
                return Result(False, "damage", f"{peak:.1f} N on {p.comp.component_class} exceeds what "
                              f"{p.comp.material.lower()} takes from the {tool.name} ({limit:.0f} N)")
        return None

    def _compression(self) -> float:
        if self.part is None or not self.part.skin_joints:
            return 0.0
        return sum(self.cell.joint_q(j) for j in self.part.skin_joints)

    def _shape_check(self) -> Result | None:
        comp = self._compression()
        if comp > 0:
            self.ev["compression_m"] = round(comp, 4)
            width = self.part.extents[grip_axis(self.part.comp)]
            if comp > GRASP_MAX_STRAIN * width:
                return Result(False, "deformed", f"the grip squashed {self.part.comp.component_class} by "
                              f"{comp * 1000:.0f} mm ({comp / width:.0%} of its width)")
        return None

    def _drop_reason(self) -> str:
        if self.cell.tool.kind == "cup":
            return "no_seal" if not self.sealed else "suction_lost"
        if self.cell.tool.kind == "driver":
            return "wrong_tool"
        return "slip"

    def _in_tool_frame(self) -> np.ndarray:
        """The taken part's centre in the tool centre point's frame, m."""
        tcp = self.cell.tcp_pose()
        return tcp.rot.T @ (self._part_world(self.part) - tcp.pos)

    def _judge_lifting(self, h: float, obj_hold: np.ndarray, in_tool: np.ndarray) -> Result:
        """Evidence: slip_m, how far the part moved relative to the tool from the grip to the end of the hold
        (raise, tilt and hold); hold_drift_m, how far it moved in the world during the 0.5 s hold."""
        pos, rot = self._obj_state()
        raised = float(pos[2] - self.obj_start[2])
        part_now = self._part_world(self.part)
        slip = float(np.linalg.norm(part_now - obj_hold))  # the hold's drift: what the success check bounds
        in_grip = float(np.linalg.norm(self._in_tool_frame() - in_tool))
        up = float(np.dot(rot[:, 2], self.rot_start[:, 2]))  # the object's vertical axis, then and now
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, up))))
        self.ev.update(lift_height_m=round(raised, 4), slip_m=round(in_grip, 4), hold_drift_m=round(slip, 4),
                       tilt_deg=round(tilt, 1))
        bad = self._damage() or self._shape_check()
        if bad:
            return bad
        need = 0.025 if self.task == "Grasp" else LIFT_M
        if raised < need or slip > 0.01 + (0.02 if self.task == "Pour" else 0):
            reason = self._drop_reason()
            what = {"no_seal": f"no suction seal ({self.ev.get('seal')})",
                    "wrong_tool": f"a {self.gripper} cannot hold an object",
                    "suction_lost": "the object came off the cup", "slip": "the object slipped in the grip"}[reason]
            return Result(False, reason, f"{what}: raised {raised * 100:.1f} cm of the tool's {h * 100:.0f} cm, "
                          f"moved {in_grip * 100:.1f} cm against the tool, drifted {slip * 100:.1f} cm in the hold")
        if self.task == "Pour" and tilt < TILT_DEG:
            return Result(False, "not_tilted", f"tilted only {tilt:.0f}°")
        msg = {"Grasp": f"held {self.part.comp.component_class}", "Lift": f"lifted {raised * 100:.1f} cm",
               "Pour": f"poured at {tilt:.0f}° tilt"}[self.task]
        return Result(True, None, msg)

    def _open(self, start: Pose) -> Result:
        cell, part = self.cell, self.part
        lid = next((p for p in cell.obj_model.parts if p.comp.category == "Lid"), None)
        if lid is None:
            return Result(False, "lid_not_opened", f"{self.obj.name} has no lid")
        if cell.obj_model.hinge_lid_axis and part is lid:
            point, axis = cell.obj_model.hinge_lid_axis
            n = 12
            piv = np.array(point)
            ax = np.array(axis)
            for i in range(1, n + 1):  # swing along the lid's arc as far as the arm reaches
                r = rot_about(ax, math.radians(80) * i / n)
                try:
                    cell.move_tcp([Pose(piv + r @ (start.pos - piv), r @ start.rot)], 1.4 / n)
                except Unreachable:
                    self.ev["arc_stopped_deg"] = round(80 * (i - 1) / n, 1)
                    break
        else:
            self._straight(start, np.array([0, 0, 0.15]), 0.9)
        cell.run(0.3)
        q = cell.joint_q(lid.joint)
        bad = self._damage()
        if bad:
            return bad
        if lid.comp.lid == "hinge":
            self.ev["lid_angle_deg"] = round(math.degrees(q), 1)
            if math.degrees(q) >= HINGE_OPEN_DEG:
                return Result(True, None, f"lid swung open {math.degrees(q):.0f}°")
            return Result(False, "lid_not_opened", f"the lid swung only {math.degrees(q):.0f}°" + self._why_not_open(lid))
        self.ev["lid_raise_m"] = round(q, 4)
        if q >= OPEN_M:
            return Result(True, None, f"lid raised {q * 100:.1f} cm")
        return Result(False, "lid_not_opened", f"the lid rose only {q * 100:.1f} cm" + self._why_not_open(lid))

    def _why_not_open(self, lid: PartInfo) -> str:
        if self.part is not lid:
            return f" ({self.part.comp.component_class} was taken, not the lid)"
        if self.cell.tool.kind == "cup" and not self.sealed:
            return f" (no suction seal: {self.ev.get('seal')})"
        return " (the grip slipped)"

    def _judge_move(self, direction: np.ndarray) -> Result:
        pos, rot = self._obj_state()
        delta = pos - self.obj_start
        along = float(np.dot(delta, direction))
        drift = float(np.linalg.norm(delta[:2] - direction[:2] * along))
        yaw = self._yaw_change(rot)
        self.ev.update(displacement_m=round(along, 4), drift_m=round(drift, 4), yaw_change_deg=round(yaw, 1),
                       lift_height_m=round(float(delta[2]), 4))
        bad = self._damage() or self._shape_check()
        if bad:
            return bad
        if along < MOVE_M:
            reason = self._drop_reason()
            return Result(False, reason, f"moved only {along * 100:.1f} cm ({reason.replace('_', ' ')})")
        if drift > 0.03 or abs(yaw) > 10.0:
            return Result(False, "not_straight", f"drifted {drift * 100:.1f} cm, turned {yaw:.0f}°")
        return Result(True, None, f"{self.task.lower()}ed {along * 100:.1f} cm")

    def _yaw_change(self, rot: np.ndarray) -> float:
        r = rot @ self.rot_start.T
        return math.degrees(math.atan2(r[1, 0], r[0, 0]))

    def _judge_turn(self) -> Result:
        pos, rot = self._obj_state()
        yaw = self._yaw_change(rot)
        self.ev.update(turn_deg=round(yaw, 1), displacement_m=round(float(np.linalg.norm((pos - self.obj_start)[:2])), 4))
        bad = self._damage() or self._shape_check()
        if bad:
            return bad
        if abs(yaw) < TURN_DEG:
            reason = self._drop_reason()
            return Result(False, reason, f"turned only {abs(yaw):.0f}° ({reason.replace('_', ' ')})")
        return Result(True, None, f"rotated {abs(yaw):.0f}°")

    def _judge_squeeze(self) -> Result:
        comp = self._compression()
        self.ev["compression_m"] = round(comp, 4)
        bad = self._damage()
        if bad:
            return bad
        if comp >= SQUEEZE_MIN_M:
            return Result(True, None, f"squeezed {comp * 1000:.1f} mm")
        what = "it has no deformable part there" if not self.part.skin_joints else "the grip is too weak"
        if self.cell.tool.kind != "fingers":
            what = f"a {self.gripper} cannot squeeze"
        return Result(False, "not_squeezed", f"compressed {comp * 1000:.1f} mm < {SQUEEZE_MIN_M * 1000:.0f} mm: {what}")

    def _screw(self, k: str) -> Result:
        cell, d = self.cell, self.cell.data
        if cell.obj_model.root_body != "screw":
            return Result(False, "not_fastened", f"{self.obj.name} has no threaded head")
        seat = next(p.comp.thread_seat_Nm for p in cell.obj_model.parts if p.comp.thread_seat_Nm is not None)
        torques = []
        if cell.tool.kind == "driver":
            a = cell.act[f"{k}_torque"]
            d.ctrl[a] = 12.0
            for _ in range(30):
                cell.run(0.1)
                torques.append(abs(float(d.actuator_force[a])))
        else:  # a gripper can only turn the head with its wrist
            q6 = d.ctrl[cell.arm_act[5]]
            for i in range(1, 31):
                d.ctrl[cell.arm_act[5]] = q6 - math.radians(420) * i / 30
                cell.run(0.1)
        turned = cell.joint_q("screw_joint")
        seated = turned >= 4 * math.pi - 0.05
        clamp = float(np.mean(torques[-3:])) if torques and seated else 0.0
        self.ev.update(screw_turn_deg=round(math.degrees(turned), 1), clamp_torque_Nm=round(clamp, 3),
                       seating_torque_Nm=seat)
        if clamp > SCREWDRIVER.strip_ratio * seat:
            return Result(False, "stripped", f"{clamp:.1f} Nm stripped a thread that seats at {seat:.1f} Nm")
        bad = self._damage()
        if bad:
            return bad
        if math.degrees(turned) < 360:
            why = ("the bit did not engage a threaded head" if cell.tool.kind == "driver" and not self.drv_engaged
                   else f"a {self.gripper} cannot turn a thread" if cell.tool.kind != "driver"
                   else "the torque limit stalled on thread friction")
            return Result(False, "not_fastened", f"turned {math.degrees(turned):.0f}° < 360°: {why}")
        if not seated or clamp < 0.97 * seat:
            return Result(False, "not_fastened", f"turned {math.degrees(turned):.0f}° but seated with only "
                          f"{clamp:.1f} Nm of the {seat:.1f} Nm it needs")
        return Result(True, None, f"screwed {math.degrees(turned):.0f}° and seated at {clamp:.1f} Nm")


def run_episode(obj: ObjectInstance, task: str, gripper: str, force: str, component: str, seed: int = 0,
                stop: Callable[[], bool] | None = None) -> Result:
    """One episode; `seed` places the object (see `placement`); `stop` ends it early (see `Episode`)."""
    return Episode(obj, task, gripper, force, component, seed, stop).run()
