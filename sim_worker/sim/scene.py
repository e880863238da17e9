"""One episode's MuJoCo world (floor, worktable, object, hybrid robot, tool rack) and the robot's motion
control: inverse kinematics for the flange and joint-space trajectories tracked by the position servos."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from sim_worker.sim.objects import ObjectModel, build_object
from sim_worker.sim.robot import (
    ARM_HOME,
    ARM_JOINTS,
    RACK_BASE,
    STATION_BASE,
    TABLE_CENTRE,
    TABLE_TOP_Z,
    TOOLS,
    ToolSpec,
    rack_slot,
    robot_xml,
    tool_key,
)
from sim_worker.world.catalog import ObjectInstance
from sim_worker.world.physics import TABLE_FRICTION

TIMESTEP = 0.001  # s
DOWN = np.array([0.0, 0.0, -1.0])


def scene_xml(obj_model: ObjectModel) -> str:
    bodies, acts, eqs = robot_xml()
    tx, ty = TABLE_CENTRE
    # The screwdriver's bit engages a threaded head: a joint coupling switched on when the bit sits on it.
    coupling = ('<joint name="bit_coupling" joint1="screw_joint" joint2="drv_spin" active="false" '
                'polycoef="0 1 0 0 0" solref="0.02 1"/>' if obj_model.root_body == "screw" else "")
    # Finger pads skim the worktable when they take flat parts: their tips do not catch on it.
    excludes = "".join(f'<exclude body1="world" body2="{k}_finger_{side}"/>' for k in ("jaw", "soft") for side in "lr")
    return f"""<mujoco model="irmkg_cell">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="{TIMESTEP}" integrator="implicitfast" cone="elliptic" impratio="5"/>
  <size memory="20M"/>
  <visual><global offwidth="960" offheight="720"/></visual>
  <worldbody>
    <light pos="0 -1 3" dir="0 0.3 -1"/>
    <geom name="floor" type="plane" size="4 4 0.1" contype="0" conaffinity="0" rgba=".8 .8 .8 1"/>
    <geom name="table" type="box" size="0.5 0.25 {TABLE_TOP_Z / 2}" pos="{tx} {ty} {TABLE_TOP_Z / 2}"
          friction="{TABLE_FRICTION} 0.001 0.0001" priority="1" solref="0.002 1" solimp="0.95 0.99 0.0005" contype="1" conaffinity="1" rgba=".55 .55 .6 1"/>
    {bodies}
    {obj_model.xml}
  </worldbody>
  <contact>{excludes}</contact>
  <equality>{eqs}{coupling}</equality>
  <actuator>{acts}</actuator>
</mujoco>"""


def rot_down(axis: int, yaw: float = 0.0) -> np.ndarray:
    """Tool-down orientation with the tool's x (the fingers' closing direction) along world x (axis 0) or y
    (axis 1), turned by `yaw` about the vertical."""
    a = (axis * math.pi / 2) + yaw
    x = np.array([math.cos(a), math.sin(a), 0.0])
    z = DOWN
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def rot_about(axis: np.ndarray, angle: float) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, float), angle)
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, q)
    return m.reshape(3, 3)


@dataclass
class Pose:
    pos: np.ndarray
    rot: np.ndarray


class Cell:
    """The compiled world plus handles; `run()` advances physics while the servos follow a plan, and raises
    Stopped instead once `stop()` says so (the job was cancelled)."""

    def __init__(self, obj: ObjectInstance, task: str, placement: tuple[float, float] = (0.0, 0.0)):
        """`placement`: the object's offset from the table centre in x and y, m."""
        tx, ty = TABLE_CENTRE
        self.obj_model = build_object(obj, task, (tx + placement[0], ty + placement[1]), TABLE_TOP_Z)
        self.model = mujoco.MjModel.from_xml_string(scene_xml(self.obj_model))
        self.data = mujoco.MjData(self.model)
        self.kin = mujoco.MjData(self.model)  # scratch data for inverse kinematics
        m = self.model
        jid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)  # noqa: E731
        self.arm_qadr = np.array([m.jnt_qposadr[jid(j)] for j in ARM_JOINTS])
        self.arm_dadr = np.array([m.jnt_dofadr[jid(j)] for j in ARM_JOINTS])
        self.base_qadr = np.array([m.jnt_qposadr[jid(j)] for j in ("base_x", "base_y", "base_yaw")])
        self.act = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i): i for i in range(m.nu)}
        self.arm_act = np.array([self.act[f"act_{j}"] for j in ARM_JOINTS])
        self.base_act = np.array([self.act[f"act_{j}"] for j in ("base_x", "base_y", "base_yaw")])
        self.flange = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "flange")
        self.tool: ToolSpec | None = None
        # Start parked at the rack, arm at home, nothing in hand.
        self.data.qpos[self.base_qadr] = [RACK_BASE[0], RACK_BASE[1], 0.0]
        self.data.qpos[self.arm_qadr] = ARM_HOME
        self.data.ctrl[self.base_act] = self.data.qpos[self.base_qadr]
        self.data.ctrl[self.arm_act] = ARM_HOME
        mujoco.mj_forward(m, self.data)
        self.observers: list = []
        self.steps = 0
        self.stop: Callable[[], bool] | None = None

    # ------------------------------------------------------------------ ids
    def body(self, name: str) -> int:
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)

    def geom(self, name: str) -> int:
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, name)

    def joint_q(self, name: str) -> float:
        j = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, name)
        return float(self.data.qpos[self.model.jnt_qposadr[j]])

    def eq(self, name: str) -> int:
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_EQUALITY, name)

    # ------------------------------------------------------------------ kinematics
    def ik(self, base_xy: tuple[float, float], flange: Pose, guess: np.ndarray) -> np.ndarray:
        """Arm joint angles putting the flange at `flange` with the AGV base at `base_xy`: damped least
        squares from the warm start, then from the home pose. Raises Unreachable when neither converges."""
        for start in (guess, np.array(ARM_HOME)):
            q = self._ik_from(base_xy, flange, start)
            if q is not None:
                return q
        raise Unreachable(f"no arm pose puts the flange at {np.round(flange.pos, 3).tolist()}")

    def _ik_from(self, base_xy: tuple[float, float], flange: Pose, guess: np.ndarray) -> np.ndarray | None:
        m, d = self.model, self.kin
        d.qpos[:] = self.data.qpos
        d.qpos[self.base_qadr] = [base_xy[0], base_xy[1], 0.0]
        q = np.array(guess, float)
        jac_p, jac_r = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        target_q = np.zeros(4)
        mujoco.mju_mat2Quat(target_q, flange.rot.flatten())
        cur_q, err_q = np.zeros(4), np.zeros(4)
        err_r = np.zeros(3)
        lo = m.jnt_range[[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in ARM_JOINTS]]
        for _ in range(300):
            d.qpos[self.arm_qadr] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            e_p = flange.pos - d.site_xpos[self.flange]
            mujoco.mju_mat2Quat(cur_q, d.site_xmat[self.flange])
            mujoco.mju_negQuat(err_q, cur_q)
            mujoco.mju_mulQuat(err_q, target_q, err_q)
            mujoco.mju_quat2Vel(err_r, err_q, 1.0)
            if np.linalg.norm(e_p) < 2e-5 and np.linalg.norm(err_r) < 2e-4:
                return q
            mujoco.mj_jacSite(m, d, jac_p, jac_r, self.flange)
            J = np.vstack([jac_p[:, self.arm_dadr], jac_r[:, self.arm_dadr]])
            e = np.concatenate([e_p, err_r])
            dq = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), e)
            step = np.linalg.norm(dq)
            if step > 0.3:
                dq *= 0.3 / step
            q = np.clip(q + dq, lo[:, 0], lo[:, 1])
        return None

    def flange_for_tcp(self, tcp: Pose) -> Pose:
        assert self.tool is not None
        return Pose(tcp.pos - tcp.rot[:, 2] * self.tool.length, tcp.rot)

    def tcp_pose(self) -> Pose:
        """The current TCP pose, from the flange (the tool is welded to it)."""
        d = self.data
        rot = d.site_xmat[self.flange].reshape(3, 3).copy()
        length = self.tool.length if self.tool else 0.0
        return Pose(d.site_xpos[self.flange] + rot[:, 2] * length, rot)

    # ------------------------------------------------------------------ motion
    def run(self, seconds: float) -> None:
        # Every motion is a series of short runs (5 to 10 steps, 0.3 s at most): checked here, a stop is
        # seen within a few ms of simulated time, and the check is one call per run, not per step.
        if self.stop is not None and self.stop():
            raise Stopped(self.steps)
        m, d = self.model, self.data
        n = max(1, int(round(seconds / TIMESTEP)))
        obs = self.observers
        for i in range(n):
            mujoco.mj_step(m, d)
            if i % 4 == 0:
                for f in obs:
                    f()
        self.steps += n

    def move_joints(self, q_to: np.ndarray, seconds: float, base_to: np.ndarray | None = None) -> None:
        """Follow a straight joint-space line (smoothstep timing) to `q_to`, optionally driving the base."""
        d = self.data
        q_from = d.ctrl[self.arm_act].copy()
        b_from = d.ctrl[self.base_act].copy()
        n = max(1, int(round(seconds / TIMESTEP / 10)))
        for i in range(1, n + 1):
            s = i / n
            s = s * s * (3 - 2 * s)
            d.ctrl[self.arm_act] = q_from + (q_to - q_from) * s
            if base_to is not None:
                d.ctrl[self.base_act] = b_from + (base_to - b_from) * s
            self.run(10 * TIMESTEP)

    def move_tcp(self, waypoints: list[Pose], seconds: float, base_xy=STATION_BASE) -> None:
        """Move the TCP through dense Cartesian waypoints (IK at each), evenly in time."""
        q = self.data.ctrl[self.arm_act].copy()
        qs = []
        for w in waypoints:
            q = self.ik(base_xy, self.flange_for_tcp(w), q)
            qs.append(q)
        per = seconds / len(qs)
        for qi in qs:
            self.move_linear(qi, per)

    def move_linear(self, q_to: np.ndarray, seconds: float) -> None:
        d = self.data
        q_from = d.ctrl[self.arm_act].copy()
        n = max(1, int(round(seconds / TIMESTEP / 5)))
        for i in range(1, n + 1):
            d.ctrl[self.arm_act] = q_from + (q_to - q_from) * (i / n)
            self.run(5 * TIMESTEP)

    # ------------------------------------------------------------------ tool changer
    def change_tool(self, name: str) -> None:
        """Dock the flange on the tool's coupling in the rack, switch the welds, lift it out."""
        idx = next(i for i, t in enumerate(TOOLS) if t.name == name)
        spec = TOOLS[idx]
        k = tool_key(name)
        slot = np.array(rack_slot(idx))
        rot = rot_down(0)  # the tool frame as it hangs in the rack
        above = Pose(slot + [0, 0, 0.06], rot)
        q = self.ik(RACK_BASE, above, np.array(ARM_HOME))
        self.move_joints(q, 0.6)
        q_dock = self.ik(RACK_BASE, Pose(slot, rot), q)
        self.move_joints(q_dock, 0.25)
        self.run(0.05)
        d = self.data
        d.eq_active[self.eq(f"rack_{k}")] = 0
        d.eq_active[self.eq(f"flange_{k}")] = 1
        self.tool = spec
        self.run(0.05)
        self.move_joints(q, 0.25)

    def drive_to_station(self, q_arm: np.ndarray, seconds: float = 1.2) -> None:
        """Drive the AGV from the rack to the worktable while the arm moves to `q_arm`."""
        base_to = np.array([STATION_BASE[0], STATION_BASE[1], 0.0])
        self.move_joints(q_arm, seconds, base_to=base_to)
        self.run(0.1)


class Unreachable(Exception):
    pass


class Stopped(Exception):
    """The episode was asked to stop (its job was cancelled) after `steps` simulation steps."""

    def __init__(self, steps: int):
        super().__init__(f"stopped after {steps} steps")
        self.steps = steps
