"""UR5e kinematics on the cell model: forward and inverse kinematics, straight tool paths, and the
checks a motion must pass before it runs (see :mod:`stablegrasp.world.arm`, which executes them).

IK: the closed-form UR solver of ``ur-analytic-ik`` gives all (up to 8) solutions in microseconds; the
one nearest the current joints is then refined by a few Gauss-Newton steps on the MuJoCo model itself,
because the Menagerie UR5e's link offsets differ from the DH parameters by about a millimetre.

A pose with no IK solution within the joint limits, a TCP leaving ``WORKSPACE_MIN``..``WORKSPACE_MAX``,
a straight line that passes a singularity (a joint jumping between dense waypoints), or a path along
which any robot geom would penetrate the table, bin or drop tray gives a reason string; nothing raises.
"""

from __future__ import annotations

import mujoco
import numpy as np
import ur_analytic_ik

from stablegrasp.world.cell_index import CellIndex

WORKSPACE_MIN = np.array([-0.42, -0.45, -0.02])  # TCP box, world metres
WORKSPACE_MAX = np.array([0.42, 0.75, 0.80])
LINEAR_STEP_M = 0.01  # dense waypoint spacing of a straight tool motion
LINEAR_STEP_RAD = 0.08
ROBOT_ONLY_BIT = 2  # a contact bit no geom of the cell uses (they all use bit 1)
PATH_MEMO = 16  # straight-line paths remembered (a primitive checks, then runs, at most four)
MAX_JOINT_JUMP_RAD = 0.25  # between two dense waypoints: more means a singularity or branch flip
PENETRATION_TOLERANCE_M = 0.001  # fingertips resting on the table top (z = surface) are fine


def pose_matrix(pos: np.ndarray, mat: np.ndarray) -> np.ndarray:
    """The 4x4 pose of a position (3,) metres and a rotation matrix (3, 3) or its 9 numbers row by row."""
    pose = np.eye(4)
    pose[:3, :3] = np.asarray(mat).reshape(3, 3)
    pose[:3, 3] = pos
    return pose


class Kinematics:
    """Forward and inverse kinematics of the TCP site, and contact queries, on a scratch MjData."""

    def __init__(self, model: mujoco.MjModel, index: CellIndex) -> None:
        self.model, self.index = model, index
        self.scratch = mujoco.MjData(model)
        mujoco.mj_kinematics(model, self.scratch)
        flange = model.site("attachment_site").id
        world_T_flange = pose_matrix(self.scratch.site_xpos[flange], self.scratch.site_xmat[flange])
        world_T_tcp = pose_matrix(self.scratch.site_xpos[index.tcp_site], self.scratch.site_xmat[index.tcp_site])
        self._tcp_T_flange = np.linalg.inv(world_T_tcp) @ world_T_flange
        base = pose_matrix(self.scratch.xpos[index.base_body], self.scratch.xmat[index.base_body])
        # The solver's base frame is the UR "base_link" frame: half a turn about z from the model's base.
        self._ik_T_world = np.linalg.inv(base @ np.diag([-1.0, -1.0, 1.0, 1.0]))
        is_robot = np.zeros(model.ngeom, bool)
        is_robot[index.robot_geoms] = True
        is_fixture = np.zeros(model.ngeom, bool)
        is_fixture[index.fixture_geoms] = True
        self._is_robot, self._is_fixture = is_robot, is_fixture
        if np.any((model.geom_contype | model.geom_conaffinity) & ROBOT_ONLY_BIT):
            raise ValueError("a geom of the cell uses the contact bit reserved for robot-only queries")
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self._jac = np.zeros((6, 6))
        self._paths: dict[tuple[bytes, bytes], np.ndarray | str] = {}

    def fk(self, q: np.ndarray) -> np.ndarray:
        """world_T_tcp at arm joints q (radians)."""
        self.scratch.qpos[self.index.arm_qpos] = q
        mujoco.mj_kinematics(self.model, self.scratch)
        site = self.index.tcp_site
        return pose_matrix(self.scratch.site_xpos[site], self.scratch.site_xmat[site])

    def ik(self, world_T_tcp: np.ndarray, q_near: np.ndarray) -> np.ndarray | None:
        """Joints that put the TCP at this pose, nearest to q_near; None when unreachable."""
        q = self._analytic_ik(world_T_tcp, q_near)
        return None if q is None else self._refine(q, world_T_tcp)

    def _analytic_ik(self, world_T_tcp: np.ndarray, q_near: np.ndarray) -> np.ndarray | None:
        """The DH solver's solution nearest q_near within the joint limits (about 1 mm off on the model)."""
        target = self._ik_T_world @ world_T_tcp @ self._tcp_T_flange
        solutions = ur_analytic_ik.ur5e.inverse_kinematics(np.ascontiguousarray(target))
        if not solutions:
            return None
        q = np.array(solutions)
        q = q_near + np.mod(q - q_near + np.pi, 2 * np.pi) - np.pi  # nearest turn of each joint
        lo, hi = self.index.arm_range[:, 0], self.index.arm_range[:, 1]
        ok = np.all(np.isfinite(q) & (q >= lo) & (q <= hi), axis=1)
        if not ok.any():
            return None
        cost = np.where(ok, np.sum((q - q_near) ** 2, axis=1), np.inf)
        nearest: np.ndarray = q[int(np.argmin(cost))]
        return nearest

    def _refine(self, q: np.ndarray, world_T_tcp: np.ndarray) -> np.ndarray | None:
        """Gauss-Newton on the model's own kinematics; the analytic seed is within about 1 mm."""
        quat, target_quat, err = np.zeros(4), np.zeros(4), np.zeros(6)
        mujoco.mju_mat2Quat(target_quat, world_T_tcp[:3, :3].reshape(-1))
        dofs, site = self.index.arm_dof, self.index.tcp_site
        data = self.scratch
        for _ in range(4):
            data.qpos[self.index.arm_qpos] = q
            mujoco.mj_kinematics(self.model, data)
            err[:3] = world_T_tcp[:3, 3] - data.site_xpos[site]
            mujoco.mju_mat2Quat(quat, data.site_xmat[site])
            mujoco.mju_subQuat(err[3:], target_quat, quat)  # in the TCP frame
            err[3:] = data.site_xmat[site].reshape(3, 3) @ err[3:]
            if np.abs(err).max() < 1e-8:
                return q
            mujoco.mj_comPos(self.model, data)  # the Jacobian needs cdof
            mujoco.mj_jacSite(self.model, data, self._jacp, self._jacr, site)
            self._jac[:3], self._jac[3:] = self._jacp[:, dofs], self._jacr[:, dofs]
            try:
                q = q + np.linalg.solve(self._jac, err)
            except np.linalg.LinAlgError:  # exactly singular
                return None
        return q if np.abs(err).max() < 1e-5 else None

    def linear_path(self, q_start: np.ndarray, world_T_tcp: np.ndarray) -> np.ndarray | str:
        """Dense joint path (K, 6) of a straight tool motion from q_start's pose, or why there is none.

        Each waypoint is solved by the analytic (DH) solver; its millimetre offset from the model is
        corrected by the model-refined correction at the two ends, interpolated along the line (the
        correction varies smoothly: the waypoints then lie within 0.2 mm of the line, checked in the
        tests), so that only the end is refined on the model. Repeated calls with the same start
        and pose (``check_linear`` then ``move_linear``) are answered from a small memo.
        """
        key = (np.asarray(q_start, float).tobytes(), np.asarray(world_T_tcp, float).tobytes())
        if key in self._paths:
            return self._paths[key]
        path = self._linear_path(np.asarray(q_start, float), world_T_tcp)
        if len(self._paths) >= PATH_MEMO:
            self._paths.pop(next(iter(self._paths)))
        self._paths[key] = path
        return path

    def _linear_path(self, q_start: np.ndarray, world_T_tcp: np.ndarray) -> np.ndarray | str:
        start = self.fk(q_start)
        distance = float(np.linalg.norm(world_T_tcp[:3, 3] - start[:3, 3]))
        q0, q1 = np.zeros(4), np.zeros(4)
        mujoco.mju_mat2Quat(q0, start[:3, :3].reshape(-1))
        mujoco.mju_mat2Quat(q1, world_T_tcp[:3, :3].reshape(-1))
        if np.dot(q0, q1) < 0:
            q1 = -q1
        angle = 2 * np.arccos(min(1.0, abs(float(np.dot(q0, q1)))))
        n = max(1, int(np.ceil(max(distance / LINEAR_STEP_M, angle / LINEAR_STEP_RAD))))
        q_dh = self._analytic_ik(start, q_start)
        if q_dh is None:
            return f"no IK solution at tool position {np.round(start[:3, 3], 3).tolist()}"
        correction_start = q_start - q_dh
        fractions = np.linspace(0.0, 1.0, n + 1)[1:]
        analytic, q = [], q_dh
        pose = np.eye(4)
        for s in fractions:
            quat = (1 - s) * q0 + s * q1  # nlerp: the rotations here are small
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, quat / np.linalg.norm(quat))
            pose[:3, :3] = mat.reshape(3, 3)
            pose[:3, 3] = (1 - s) * start[:3, 3] + s * world_T_tcp[:3, 3]
            if reason := workspace_reason(pose):
                return reason
            q_next = self._analytic_ik(pose, q)
            if q_next is None:
                return f"no IK solution at tool position {np.round(pose[:3, 3], 3).tolist()}"
            if np.max(np.abs(q_next - q)) > MAX_JOINT_JUMP_RAD:
                return f"straight line passes a singularity near {np.round(pose[:3, 3], 3).tolist()}"
            analytic.append(q_next)
            q = q_next
        q_end = self._refine(analytic[-1] + correction_start, world_T_tcp)
        if q_end is None:
            return f"no IK solution at tool position {np.round(world_T_tcp[:3, 3], 3).tolist()}"
        correction = correction_start + fractions[:, None] * ((q_end - analytic[-1]) - correction_start)
        path = np.array(analytic) + correction
        path[-1] = q_end
        return np.vstack([q_start, path])

    def contacts(self, qpos: np.ndarray, arm_q: np.ndarray) -> tuple[bool, bool]:
        """(robot penetrates a fixture, robot touches an object) with the arm at arm_q in scene qpos.

        Only contacts of the robot matter here: for the query, objects collide with the robot alone
        (their contact bits are swapped, then restored), so that the collision pass skips the
        object-object and object-fixture contacts of a cluttered scene, most of its cost.
        """
        data, model = self.scratch, self.model
        data.qpos[:] = qpos
        data.qpos[self.index.arm_qpos] = arm_q
        mujoco.mj_kinematics(model, data)
        contype, conaffinity = model.geom_contype.copy(), model.geom_conaffinity.copy()
        colliding = (contype != 0) | (conaffinity != 0)  # removed objects collide with nothing
        objects = colliding & ~self._is_robot & ~self._is_fixture
        model.geom_contype[objects], model.geom_conaffinity[objects] = 0, ROBOT_ONLY_BIT
        model.geom_contype[self._is_robot & colliding] |= ROBOT_ONLY_BIT
        try:
            mujoco.mj_collision(model, data)
        finally:
            model.geom_contype[:], model.geom_conaffinity[:] = contype, conaffinity
        n = data.ncon
        if n == 0:
            return False, False
        geoms = data.contact.geom[:n]
        robot = self._is_robot[geoms]
        one_robot = robot[:, 0] ^ robot[:, 1]
        other = np.where(robot[:, 0], geoms[:, 1], geoms[:, 0])
        fixture = self._is_fixture[other]
        penetrating = data.contact.dist[:n] < -PENETRATION_TOLERANCE_M
        hits_fixture = bool(np.any(one_robot & fixture & penetrating))
        touches_object = bool(np.any(one_robot & ~fixture))
        return hits_fixture, touches_object


def workspace_reason(pose: np.ndarray) -> str | None:
    p = pose[:3, 3]
    if np.any(p < WORKSPACE_MIN) or np.any(p > WORKSPACE_MAX):
        return f"tool position {np.round(p, 3).tolist()} leaves the workspace box"
    return None
