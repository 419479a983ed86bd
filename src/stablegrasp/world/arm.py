"""The simulated UR5e arm with its 2F-85 gripper (``interfaces.ArmWithGripper``).

Kinematics and the checks a motion passes before it runs (``check_linear``, ``check_joints``) are in
:mod:`stablegrasp.world.kinematics`.

Execution (``SimArm``): joint paths are followed with the UR5e's position actuators, their targets
led by the path velocity (the actuators are PD on absolute velocity and would otherwise lag 0.2 s).
To keep a primitive fast, a path is *kinematic* (qpos set, ``mj_forward``, no time passes) over the
stretch where the robot touches nothing and holds nothing; from 2 cm before the first waypoint at
which the robot would touch an object, and for every motion while the fingers hold an object, it is
simulated at ``TOOL_SPEED_M_S``, in chunks of 4 cm after which the rest of the path is checked again
(objects moved; once the robot is clear of them, the rest is kinematic again). Opening and closing
the fingers is kinematic too up to ``SWEEP_MARGIN_M`` of pad travel before the pads would touch an
object (the finger sweep is recorded once per ``SWEEP_STEP_M`` of pad travel, so no part thicker than
that falls between two frames), and simulated from there at ``FINGER_SPEED_RAD_S``.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from stablegrasp.interfaces import ArmState
from stablegrasp.world.cell import TIMESTEP_S
from stablegrasp.world.cell_index import CellIndex
from stablegrasp.world.kinematics import LINEAR_STEP_M, LINEAR_STEP_RAD, Kinematics, pose_matrix, workspace_reason

TOOL_SPEED_M_S = 0.50  # simulated tool speed
JOINT_SPEED_RAD_S = 2.0  # simulated joint speed limit
CONTROL_STEPS = 5  # physics steps per control update (10 ms)
SETTLE_S = 0.04  # simulated time after a path for the actuators to converge
APPROACH_MARGIN_M = 0.02  # simulate from this far before the first contact
GRIPPER_MOVE_S = 0.6  # most simulated time a finger motion takes
FINGER_STOP_RAD = 0.03  # fingers stopped this far short of closing on nothing: an object is between
CTRL_CLOSED = 255.0  # finger actuator command for fully closed (Menagerie 2F-85 range 0..255)
FINGER_SPEED_RAD_S = 2.0  # driver joint speed of a simulated close: about 0.1 m/s at the pads
SWEEP_STEP_M = 0.001  # pad travel between recorded frames of the finger sweep
SWEEP_MARGIN_M = 0.004  # simulate the fingers from this much pad travel before the first contact
SWEEP_RECORD_S = 0.6  # simulated time of the slow recording close


_SWEEPS: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}  # finger sweeps by gripper model (SimArm._finger_sweep)


class SimArm:
    """The simulated UR5e + 2F-85 behind ``interfaces.ArmWithGripper`` (see the module docstring)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, index: CellIndex) -> None:
        self.model, self.data, self.index = model, data, index
        self.kin = Kinematics(model, index)
        self._gripper_qpos = index.robot_qpos[len(index.arm_qpos):]
        self._gripper_dof = index.robot_dof[len(index.arm_dof):]
        drivers = [list(index.robot_qpos).index(a) - len(index.arm_qpos) for a in index.driver_qpos]
        self._driver_dof = self._gripper_dof[drivers]
        # The actuator maps ctrl 0..CTRL_CLOSED linearly onto this driver angle range (Menagerie).
        self._ctrl_angle = float(model.actuator_gainprm[index.finger_actuator, 0] * CTRL_CLOSED / -model.actuator_biasprm[index.finger_actuator, 1])
        self._sweep, self._sweep_angle = self._finger_sweep()
        self._closed_angle = float(self._sweep_angle[-1])
        self._sweep_margin_frames = int(np.ceil(SWEEP_MARGIN_M / SWEEP_STEP_M))
        act = index.arm_actuators
        self._velocity_lead = model.actuator_biasprm[act, 2] / model.actuator_biasprm[act, 1]  # kv / kp, s
        self._object_detected = False
        self._holding = False  # closed on an object: every motion is simulated
        self.sim_time_s = 0.0  # simulated time spent by this arm (for benchmarks)

    # ---- ArmWithGripper
    def state(self) -> ArmState:
        q = self.data.qpos[self.index.arm_qpos].copy()
        site = self.index.tcp_site
        tcp = pose_matrix(self.data.site_xpos[site], self.data.site_xmat[site])
        return ArmState(q, tcp, self.gripper_opening_m(), self._object_detected)

    def move_joints(self, path: np.ndarray) -> None:
        self._follow(np.atleast_2d(np.asarray(path, float)), linear=False)

    def move_linear(self, tcp_pose: np.ndarray) -> bool:
        path = self.kin.linear_path(self.joints(), tcp_pose)
        if isinstance(path, str):
            return False
        return self._follow(path, linear=True)

    def open_gripper(self) -> None:
        self._set_fingers(open_=True)
        self._object_detected = False
        self._holding = False

    def close_gripper(self) -> bool:
        self._set_fingers(open_=False)
        return self._object_detected

    # ---- what primitives need beyond the protocol
    def wait(self, seconds: float) -> None:
        """Hold still for this long (simulated: the arm keeps its position targets)."""
        self._simulate(int(round(seconds / TIMESTEP_S)))

    def joints(self) -> np.ndarray:
        q: np.ndarray = self.data.qpos[self.index.arm_qpos].copy()
        return q

    def check_linear(self, poses: Sequence[np.ndarray]) -> str | None:
        """Why the chain of straight tool motions from here through these poses can't run, or None."""
        for pose in poses:  # the cheap, clear reasons first
            if reason := workspace_reason(pose):
                return reason
        q = self.joints()
        for pose in poses:
            path = self.kin.linear_path(q, pose)
            if isinstance(path, str):
                return path
            if reason := self._fixture_reason(path):
                return reason
            q = path[-1]
        return None

    def check_joints(self, q_target: np.ndarray, *, along_path: bool = True) -> str | None:
        """Why a joint-space move from here to q_target can't run, or None; ``along_path=False``
        checks q_target alone (a pose reached some other way, e.g. along a planned path)."""
        lo, hi = self.index.arm_range[:, 0], self.index.arm_range[:, 1]
        if np.any(q_target < lo) or np.any(q_target > hi):
            return "joint target outside the joint limits"
        return self._fixture_reason(self.joint_path(q_target) if along_path else q_target[None])

    def joint_path(self, q_target: np.ndarray) -> np.ndarray:
        """Straight joint-space path from here, dense enough for collision checks."""
        q0 = self.joints()
        n = max(1, int(np.ceil(np.max(np.abs(q_target - q0)) / LINEAR_STEP_RAD)))
        path: np.ndarray = q0 + np.linspace(0.0, 1.0, n + 1)[:, None] * (q_target - q0)
        return path

    def gripper_opening_m(self) -> float:
        """Distance between the inner faces of the finger pads."""
        right, left = self.index.pad_geoms[0], self.index.pad_geoms[2]
        centre_gap = float(np.linalg.norm(self.data.geom_xpos[right] - self.data.geom_xpos[left]))
        pad_half_thickness: float = self.model.geom_size[right][1]
        return max(0.0, centre_gap - 2 * pad_half_thickness)

    def teleport(self, q: np.ndarray) -> None:
        """Put the arm at q at rest, with no time passing (free-space moves only)."""
        self.data.qpos[self.index.arm_qpos] = q
        self.data.qvel[self.index.robot_dof] = 0.0
        self.data.ctrl[self.index.arm_actuators] = q
        mujoco.mj_forward(self.model, self.data)

    # ---- internals
    def _fixture_reason(self, path: np.ndarray) -> str | None:
        """Checked with the fingers open and closed: either may happen anywhere along a primitive."""
        qpos = self.data.qpos.copy()
        for q in path:
            for fingers in (self._sweep[0], self._sweep[-1]):
                qpos[self._gripper_qpos] = fingers
                if self.kin.contacts(qpos, q)[0]:
                    tip = np.round(self.kin.fk(q)[:3, 3], 3).tolist()
                    return f"path would hit the table or bin (tool at {tip})"
        return None

    def _follow(self, path: np.ndarray, linear: bool) -> bool:
        """Kinematic over contact-free stretches, simulated from APPROACH_MARGIN_M before contact."""
        if self._holding:
            return self._simulate_path(path)
        step = LINEAR_STEP_M if linear else LINEAR_STEP_RAD / 4  # rough tool metres per waypoint
        back = int(np.ceil(APPROACH_MARGIN_M / step))
        i, ok = 0, True
        while i < len(path) - 1:
            free = self._free_prefix(path[i:])
            if free == len(path) - i:
                self.teleport(path[-1])
                return ok
            j = i + max(0, free - 1 - back)
            if j > i:
                self.teleport(path[j])
            # Simulate a chunk, then look again: objects moved, and contact may have ended.
            end = min(len(path) - 1, j + 2 * back)
            ok = self._simulate_path(path[j:end + 1])
            i = end
        return ok

    def _free_prefix(self, path: np.ndarray) -> int:
        """Number of leading waypoints at which the robot touches no object."""
        qpos = self.data.qpos.copy()
        for i, q in enumerate(path):
            if self.kin.contacts(qpos, q)[1]:
                return i
        return len(path)

    def _simulate_path(self, path: np.ndarray) -> bool:
        """Follow the path at TOOL_SPEED_M_S (JOINT_SPEED_RAD_S at most); False when contact blocked it.

        The UR5e actuators are PD on absolute velocity (force = kp (ctrl - q) - kv qdot), which on a
        moving target lags kv / kp = 0.2 s, 10 cm at tool speed: the target is led by (kv / kp) times
        the path's velocity, so that the arm tracks it (velocity feed-forward).
        """
        if len(path) < 2:
            self._simulate(int(SETTLE_S / TIMESTEP_S))
            return True
        tips = np.array([self.kin.fk(q)[:3, 3] for q in path])
        seg_time = np.maximum(
            np.linalg.norm(np.diff(tips, axis=0), axis=1) / TOOL_SPEED_M_S,
            np.max(np.abs(np.diff(path, axis=0)), axis=1) / JOINT_SPEED_RAD_S,
        )
        seg_time = np.maximum(seg_time, 1e-9)
        velocity = np.diff(path, axis=0) / seg_time[:, None]
        times = np.concatenate([[0.0], np.cumsum(seg_time)])
        dt = CONTROL_STEPS * TIMESTEP_S
        for t in np.arange(dt, times[-1] + dt, dt):
            seg = min(int(np.searchsorted(times, t)) - 1, len(seg_time) - 1)
            lead = self._velocity_lead * velocity[seg] if t < times[-1] else 0.0
            target = np.array([np.interp(t, times, path[:, j]) for j in range(6)])
            self.data.ctrl[self.index.arm_actuators] = target + lead
            self._simulate(CONTROL_STEPS)
        self.data.ctrl[self.index.arm_actuators] = path[-1]
        self._simulate(int(SETTLE_S / TIMESTEP_S))
        error = np.max(np.abs(self.joints() - path[-1]))
        return bool(error < 0.02)  # blocked by contact otherwise

    def _simulate(self, steps: int) -> None:
        mujoco.mj_step(self.model, self.data, nstep=steps)
        self.sim_time_s += steps * TIMESTEP_S

    def _set_fingers(self, open_: bool) -> None:
        """Kinematic up to SWEEP_MARGIN_M of pad travel before the pads would touch an object; from
        there simulated, the finger target moving at FINGER_SPEED_RAD_S (a real 2F-85 closes at
        20-150 mm/s; a position step would slam the pads into the part at over a metre a second)."""
        sweep = self._sweep if not open_ else self._sweep[::-1]
        target = 0.0 if open_ else CTRL_CLOSED
        # Even after a close on an object the pads may be free (it slipped out, or the cell took it
        # away): only a sweep that touches something is simulated.
        start = self._free_sweep_prefix(sweep)
        if start == len(sweep):
            self.data.qpos[self._gripper_qpos] = sweep[-1]
            self.data.qvel[self._gripper_dof] = 0.0
            self.data.ctrl[self.index.finger_actuator] = target
            mujoco.mj_forward(self.model, self.data)
            self._object_detected = False
            return
        if start > 0:
            start = max(0, start - 1 - self._sweep_margin_frames)
            self.data.qpos[self._gripper_qpos] = sweep[start]
            self.data.qvel[self._gripper_dof] = 0.0
            mujoco.mj_forward(self.model, self.data)
        ctrl = self._driver_angle(self.data) * CTRL_CLOSED / self._ctrl_angle  # from where the fingers are
        rate = FINGER_SPEED_RAD_S * CTRL_CLOSED / self._ctrl_angle * CONTROL_STEPS * TIMESTEP_S
        steps = 0
        min_steps = int(0.1 / TIMESTEP_S)
        while steps < GRIPPER_MOVE_S / TIMESTEP_S:
            ctrl = min(ctrl + rate, target) if not open_ else max(ctrl - rate, target)
            self.data.ctrl[self.index.finger_actuator] = ctrl
            self._simulate(CONTROL_STEPS)
            steps += CONTROL_STEPS
            if ctrl == target and steps >= min_steps and np.max(np.abs(self.data.qvel[self._driver_dof])) < 0.05:
                break
        self.data.ctrl[self.index.finger_actuator] = target
        if not open_:
            angle = float(np.mean(self.data.qpos[self.index.driver_qpos]))
            self._object_detected = angle < self._closed_angle - FINGER_STOP_RAD
            self._holding = self._object_detected

    def _free_sweep_prefix(self, sweep: np.ndarray) -> int:
        """Number of leading sweep frames at which the fingers touch no object."""
        qpos = self.data.qpos.copy()
        q = self.joints()
        for i, g in enumerate(sweep):
            qpos[self._gripper_qpos] = g
            if self.kin.contacts(qpos, q)[1]:
                return i
        return len(sweep)

    def _finger_sweep(self) -> tuple[np.ndarray, np.ndarray]:
        """The recorded sweep, once per process for each gripper model: recording it costs 40 ms, most
        of a cached scene reset. The first record comes from the empty cell that every ``SimCell``
        builds first, whose sweep is the same for every set (a cell with free objects in it records
        one about 0.5 mrad different), so that a run's sweep never depends on which scenes came first."""
        bodies = np.unique(self.model.dof_bodyid[self._gripper_dof])
        key = b"".join(np.ascontiguousarray(a).tobytes() for a in (
            self._gripper_qpos, self.model.qpos0[self._gripper_qpos], self.model.body_mass[bodies],
            self.model.body_inertia[bodies], self.model.actuator_gainprm[self.index.finger_actuator],
            self.model.actuator_biasprm[self.index.finger_actuator], self.model.eq_data, np.array([self.model.opt.timestep])))
        if key not in _SWEEPS:
            _SWEEPS[key] = self._record_finger_sweep()
        return _SWEEPS[key]

    def _record_finger_sweep(self) -> tuple[np.ndarray, np.ndarray]:
        """Close the fingers once on nothing (robot only, contacts off), slowly enough to follow the
        linkage quasi-statically; keep a frame per SWEEP_STEP_M of pad travel, so that no object
        thicker than that fits between two frames. (gripper qpos frames (K, n), driver angles (K,))."""
        data = mujoco.MjData(self.model)
        data.qpos[:] = self.data.qpos
        data.qpos[self.index.arm_qpos] = self.joints()
        data.ctrl[:] = self.data.ctrl
        data.ctrl[self.index.finger_actuator] = 0.0
        pads = self.index.pad_geoms
        saved = self.model.opt.disableflags
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        try:
            mujoco.mj_forward(self.model, data)
            frames, angles = [data.qpos[self._gripper_qpos].copy()], [self._driver_angle(data)]
            last = data.geom_xpos[pads].copy()
            steps = int(SWEEP_RECORD_S / TIMESTEP_S)
            for i in range(1, steps + int(0.1 / TIMESTEP_S)):
                data.ctrl[self.index.finger_actuator] = CTRL_CLOSED * min(1.0, i / steps)
                mujoco.mj_step(self.model, data)
                if np.max(np.linalg.norm(data.geom_xpos[pads] - last, axis=1)) >= SWEEP_STEP_M:
                    frames.append(data.qpos[self._gripper_qpos].copy())
                    angles.append(self._driver_angle(data))
                    last = data.geom_xpos[pads].copy()
            frames.append(data.qpos[self._gripper_qpos].copy())
            angles.append(self._driver_angle(data))
        finally:
            self.model.opt.disableflags = saved
        return np.array(frames), np.array(angles)

    def _driver_angle(self, data: mujoco.MjData) -> float:
        return float(np.mean(data.qpos[self.index.driver_qpos]))
