"""UR5/UR5e with a Robotiq 2F-85 through ur-rtde: :class:`stablegrasp.interfaces.ArmWithGripper`.

Every motion is checked *before* it is sent: each waypoint of a joint path against the configured
joint limits and the TCP along the (densified) path against the workspace box in the world frame; a
linear move's goal against the box, its inverse kinematics against the joint limits, and the goal
against the controller's own safety limits. ``check_linear`` runs the same checks on a whole chain of
linear moves (the ``world.primitives.PlanningArm`` protocol), so a primitive is refused as a whole. A refused motion
raises :class:`MotionRefused` and nothing moves. Speeds and accelerations are the configured ones.
After every motion the controller's safety state is read back: a protective stop raises
:class:`ProtectiveStop`, an emergency stop :class:`EmergencyStop`.

Frames: poses in and out are world_T_tcp (4x4, metres). The controller's TCP is set to the configured
flange_T_tcp at connect, so its linear moves are straight lines of the point between the fingertips.
``ur_rtde`` is imported only by :meth:`URArm.connect`; everything else talks to the two RTDE objects,
so tests drive this class with fakes of ``RTDEControlInterface`` and ``RTDEReceiveInterface``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from stablegrasp.hardware.cell_config import RobotSettings, pose_matrix
from stablegrasp.hardware.errors import DeviceUnavailable, EmergencyStop, HardwareError, MotionRefused, ProtectiveStop
from stablegrasp.hardware.ur_kinematics import densify, flange_poses
from stablegrasp.interfaces import ArmState

# UR safety modes (RTDE "safety_mode") and robot modes ("robot_mode"), from the RTDE guide.
SAFETY_MODES = {
    1: "normal", 2: "reduced", 3: "protective stop", 4: "recovery", 5: "safeguard stop",
    6: "system emergency stop", 7: "robot emergency stop", 8: "violation", 9: "fault",
    10: "validate joint id", 11: "undefined", 12: "automatic mode safeguard stop",
    13: "three-position enabling stop",
}
ROBOT_MODES = {
    -1: "no controller", 0: "disconnected", 1: "confirm safety", 2: "booting", 3: "power off",
    4: "power on", 5: "idle", 6: "backdrive", 7: "running", 8: "updating firmware",
}
_PROTECTIVE = {3, 5, 12, 13}
_EMERGENCY = {6, 7, 8, 9}


class Gripper(Protocol):
    """What the arm needs of its gripper (:class:`~stablegrasp.hardware.robotiq.RobotiqGripper`)."""

    def open_gripper(self) -> None: ...
    def close_gripper(self) -> bool: ...
    def opening_m(self) -> float: ...
    def object_detected(self) -> bool: ...


def pose_to_vector(pose: np.ndarray) -> list[float]:
    """4x4 -> UR pose vector [x, y, z, rx, ry, rz] (metres, rotation vector in radians)."""
    return [*map(float, pose[:3, 3]), *map(float, Rotation.from_matrix(pose[:3, :3]).as_rotvec())]


def vector_to_pose(vector: Any) -> np.ndarray:
    """UR pose vector [x, y, z, rx, ry, rz] -> 4x4."""
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_rotvec(np.asarray(vector[3:], dtype=float)).as_matrix()
    pose[:3, 3] = vector[:3]
    return pose


@dataclass(frozen=True)
class ArmInfo:
    """What `stablegrasp real check` reports."""

    ur_rtde_version: str
    controller_version: str
    robot_mode: str
    safety_mode: str


class URArm:
    """A connected UR arm with its gripper. Build with :meth:`connect` (or with RTDE objects in tests)."""

    def __init__(
        self, settings: RobotSettings, control: Any, receive: Any, gripper: Gripper, controller_version: str = "unknown"
    ) -> None:
        self.settings = settings
        self.controller_version = controller_version
        self._control = control
        self._receive = receive
        self._gripper = gripper
        self.world_T_base = pose_matrix(settings.base_pose)
        self.base_T_world = np.linalg.inv(self.world_T_base)
        self.flange_T_tcp = pose_matrix(settings.tcp_pose)
        if not control.setTcp(pose_to_vector(self.flange_T_tcp)):
            raise HardwareError("the UR controller refused the TCP offset (robot.tcp_pose)")

    @classmethod
    def connect(cls, settings: RobotSettings, gripper: Gripper) -> "URArm":
        try:
            import dashboard_client
            import rtde_control
            import rtde_receive
        except ImportError:
            raise DeviceUnavailable("ur-rtde is not installed: pip install 'stablegrasp[real]'") from None
        try:
            receive = rtde_receive.RTDEReceiveInterface(settings.ip, settings.frequency_hz)
            control = rtde_control.RTDEControlInterface(settings.ip, settings.frequency_hz)
        except RuntimeError as exc:
            raise DeviceUnavailable(
                f"cannot reach the UR controller at {settings.ip} over RTDE ({exc}); is it on, in remote "
                "control, and is the IP right?"
            ) from None
        dashboard = dashboard_client.DashboardClient(settings.ip)
        try:
            dashboard.connect()
            controller_version = dashboard.polyscopeVersion().strip()
            dashboard.disconnect()
        except RuntimeError:  # the dashboard server (port 29999) is optional for motion
            controller_version = "unknown (dashboard server not reachable)"
        return cls(settings, control, receive, gripper, controller_version)

    def disconnect(self) -> None:
        self._control.stopScript()
        self._control.disconnect()
        self._receive.disconnect()

    # --- state ----------------------------------------------------------------------------------

    def check_safety(self) -> None:
        """Raise if the controller is in a protective or emergency stop."""
        mode = int(self._receive.getSafetyMode())
        name = SAFETY_MODES.get(mode, f"safety mode {mode}")
        if self._receive.isEmergencyStopped() or mode in _EMERGENCY:
            raise EmergencyStop(f"UR {name}: release the E-stop and restart the robot on the pendant")
        if self._receive.isProtectiveStopped() or mode in _PROTECTIVE:
            raise ProtectiveStop(f"UR {name}: clear it on the pendant, then move the arm clear")

    def info(self) -> ArmInfo:
        from importlib.metadata import PackageNotFoundError, version

        try:
            rtde_version = version("ur-rtde")
        except PackageNotFoundError:
            rtde_version = "not installed"
        mode = int(self._receive.getRobotMode())
        safety = int(self._receive.getSafetyMode())
        return ArmInfo(rtde_version, self.controller_version, ROBOT_MODES.get(mode, str(mode)),
                       SAFETY_MODES.get(safety, str(safety)))

    def joints(self) -> np.ndarray:
        return np.asarray(self._receive.getActualQ(), dtype=float)

    def tcp_pose(self) -> np.ndarray:
        """world_T_tcp as measured."""
        world_T_tcp: np.ndarray = self.world_T_base @ vector_to_pose(self._receive.getActualTCPPose())
        return world_T_tcp

    def flange_pose(self) -> np.ndarray:
        """world_T_flange as measured (the wrist camera hangs off this)."""
        return self.tcp_pose() @ np.linalg.inv(self.flange_T_tcp)

    def state(self) -> ArmState:
        return ArmState(
            joints=self.joints(),
            tcp_pose=self.tcp_pose(),
            gripper_opening_m=self._gripper.opening_m(),
            object_detected=self._gripper.object_detected(),
        )

    def inverse_kinematics(self, world_T_tcp: np.ndarray, q_near: np.ndarray | None = None) -> np.ndarray:
        """Joints (6,) reaching a TCP pose, nearest ``q_near`` (default: now), by the controller's solver."""
        target = pose_to_vector(self.base_T_world @ world_T_tcp)
        near = self.joints() if q_near is None else q_near
        q = self._control.getInverseKinematics(target, [float(v) for v in near])
        if len(q) != 6:
            raise MotionRefused(f"no inverse kinematics solution for TCP at {np.round(world_T_tcp[:3, 3], 3)}")
        return np.asarray(q, dtype=float)

    # --- checks ---------------------------------------------------------------------------------

    def tcp_of(self, joints: np.ndarray) -> np.ndarray:
        """world_T_tcp (..., 4, 4) of joint configurations by the nominal kinematics."""
        world_T_tcp: np.ndarray = self.world_T_base @ flange_poses(self.settings.model, joints) @ self.flange_T_tcp
        return world_T_tcp

    def check_joint_path(self, path: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
        """The path (K, 6) as float array, or :class:`MotionRefused` naming the first violation.

        The sweep from ``start`` (default: the joints now) to the first waypoint is checked too."""
        path = np.asarray(path, dtype=float)
        if path.ndim != 2 or path.shape[1] != 6 or not np.all(np.isfinite(path)) or len(path) == 0:
            raise MotionRefused(f"a joint path must be a finite (K, 6) array, not shape {path.shape}")
        s = self.settings
        outside = np.nonzero((path < s.joint_lower) | (path > s.joint_upper))
        if len(outside[0]):
            k, j = int(outside[0][0]), int(outside[1][0])
            raise MotionRefused(
                f"waypoint {k}: joint {j} at {path[k, j]:.3f} rad is outside [{s.joint_lower[j]}, {s.joint_upper[j]}]"
            )
        fine = densify(np.concatenate([(self.joints() if start is None else start)[None], path]))
        tcp = self.tcp_of(fine)
        inside = s.within_workspace(tcp[:, :3, 3])
        if not inside.all():
            p = tcp[int(np.argmin(inside)), :3, 3]
            raise MotionRefused(f"the joint path takes the TCP to {np.round(p, 3)} m, outside the workspace box")
        return path

    def plan_linear(self, world_T_tcp: np.ndarray, q_near: np.ndarray | None = None) -> tuple[list[float], np.ndarray]:
        """A linear goal as a base-frame pose vector and its joints, or :class:`MotionRefused`."""
        goal = np.asarray(world_T_tcp, dtype=float)
        if goal.shape != (4, 4) or not np.all(np.isfinite(goal)):
            raise MotionRefused("a linear goal must be a finite 4x4 pose")
        # The box is convex and the TCP moves on a straight line: both ends inside is enough.
        if not self.settings.within_workspace(goal[:3, 3]):
            raise MotionRefused(f"linear goal {np.round(goal[:3, 3], 3)} m is outside the workspace box")
        vector = pose_to_vector(self.base_T_world @ goal)
        q = self.inverse_kinematics(goal, q_near)
        s = self.settings
        outside = np.nonzero((q < s.joint_lower) | (q > s.joint_upper))[0]
        if len(outside):
            j = int(outside[0])
            raise MotionRefused(f"linear goal {np.round(goal[:3, 3], 3)} m needs joint {j} at {q[j]:.3f} rad, "
                                f"outside [{s.joint_lower[j]}, {s.joint_upper[j]}]")
        if not self._control.isPoseWithinSafetyLimits(vector):
            raise MotionRefused(f"linear goal {np.round(goal[:3, 3], 3)} m violates the controller's safety limits")
        return vector, q

    def check_linear(self, poses: Sequence[np.ndarray], start: np.ndarray | None = None) -> str | None:
        """Why the chain of straight TCP motions from ``start`` (default: now) through ``poses`` would be
        refused, or None."""
        q = self.joints() if start is None else start
        try:
            for pose in poses:
                _, q = self.plan_linear(pose, q)
        except MotionRefused as exc:
            return str(exc)
        return None

    # --- motion ---------------------------------------------------------------------------------

    def move_joints(self, path: np.ndarray) -> None:
        """Follow a joint path (K, 6) through its waypoints at the configured joint speed/acceleration."""
        path = self.check_joint_path(path)
        self.check_safety()
        s = self.settings
        if len(path) == 1:
            ok = self._control.moveJ(list(path[0]), s.joint_speed, s.joint_acceleration)
        else:
            # ur-rtde path rows: 6 joints, speed, acceleration, blend radius (0: stop at each waypoint,
            # so the arm passes exactly through the checked points).
            ok = self._control.moveJ([[*row, s.joint_speed, s.joint_acceleration, 0.0] for row in path])
        self._after_motion(ok, "joint move")

    def move_linear(self, tcp_pose: np.ndarray) -> bool:
        """Straight TCP line to a world pose; False when the controller stopped it without a safety stop."""
        vector, _ = self.plan_linear(tcp_pose)
        self.check_safety()
        ok = self._control.moveL(vector, self.settings.linear_speed, self.settings.linear_acceleration)
        return self._after_motion(ok, "linear move", raise_on_failure=False)

    def _after_motion(self, ok: bool, what: str, raise_on_failure: bool = True) -> bool:
        self.check_safety()
        if not ok and raise_on_failure:
            raise HardwareError(f"the UR controller did not complete the {what}")
        return bool(ok)

    def wait(self, seconds: float) -> None:
        time.sleep(seconds)

    def stop(self) -> None:
        self._control.stopJ(self.settings.joint_acceleration)

    def open_gripper(self) -> None:
        self._gripper.open_gripper()

    def close_gripper(self) -> bool:
        return self._gripper.close_gripper()
