"""Typed settings of one real cell (UR arm, Robotiq 2F-85, wrist RealSense), loaded from ``cell.yaml``.

Every unknown key, wrong type or out-of-range value raises :class:`~stablegrasp.errors.UserError`
naming the file and key (the same loader as the object-set settings). Poses are written as
``[x, y, z, roll, pitch, yaw]``: metres, and radians of extrinsic x-y-z rotations. Frames: *world* is
the simulated cell's (origin at the centre of the work surface, z up); *base* is the UR controller's
base frame; *flange* is the tool flange; *tcp* is the point midway between the fingertips.
See ``docs/cell.example.yaml`` for an annotated file.
"""

from __future__ import annotations

import ipaddress
import math
import re
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from stablegrasp.config import OBJECT_SETS, read_settings_file
from stablegrasp.errors import UserError
from stablegrasp.validation import from_plain
from stablegrasp.geometry.heightmap import SurfaceBounds

_UR_JOINT_RANGE = 2 * math.tau  # UR5/UR5e joints turn at most +-2 turns


def pose_matrix(xyz_rpy: tuple[float, ...] | list[float]) -> np.ndarray:
    """4x4 transform of ``[x, y, z, roll, pitch, yaw]`` (metres; radians, extrinsic x-y-z)."""
    transform = np.eye(4)
    transform[:3, :3] = Rotation.from_euler("xyz", xyz_rpy[3:]).as_matrix()
    transform[:3, 3] = xyz_rpy[:3]
    return transform


@dataclass(frozen=True)
class RobotSettings:
    """The UR arm, its place in the world, and the limits every motion is checked against."""

    ip: str = ""
    model: str = "ur5e"  # ur5 | ur5e: selects the kinematics used for the workspace check
    frequency_hz: float = 500.0  # RTDE rate: 500 on e-Series, 125 on CB3 (UR5)
    base_pose: tuple[float, ...] = (0.0, -0.5, 0.0, 0.0, 0.0, 0.0)  # world_T_base
    tcp_pose: tuple[float, ...] = (0.0, 0.0, 0.174, 0.0, 0.0, 0.0)  # flange_T_tcp (2F-85 fingertip centre)
    joint_speed: float = 0.6  # rad/s
    joint_acceleration: float = 1.0  # rad/s^2
    linear_speed: float = 0.15  # m/s
    linear_acceleration: float = 0.5  # m/s^2
    # Radians. Defaults keep the upper arm above the table (shoulder lift) and the elbow within +-pi.
    joint_lower: tuple[float, ...] = (-6.283, -3.3, -3.1, -6.283, -6.283, -6.283)
    joint_upper: tuple[float, ...] = (6.283, 0.15, 3.1, 6.283, 6.283, 6.283)
    workspace_min: tuple[float, ...] = (-0.35, -0.35, 0.0)  # world box the TCP must stay inside
    workspace_max: tuple[float, ...] = (0.35, 0.35, 0.6)
    home_joints: tuple[float, ...] = (-1.571, -1.571, 1.571, -1.571, -1.571, 0.0)  # tool pointing down
    place_pose: tuple[float, ...] = (0.25, 0.25, 0.2, 3.1416, 0.0, 0.0)  # world_T_tcp above the drop zone

    # The controller's own hard limits; the configured ones may only be tighter.
    MAX_JOINT_SPEED = 3.14
    MAX_JOINT_ACCELERATION = 40.0
    MAX_LINEAR_SPEED = 3.0
    MAX_LINEAR_ACCELERATION = 150.0

    def validate(self) -> None:
        _check_host("robot.ip", self.ip)
        if self.model not in ("ur5", "ur5e"):
            raise UserError(f"robot.model must be ur5 or ur5e, not {self.model!r}")
        _length(self, 6, "base_pose", "tcp_pose", "joint_lower", "joint_upper", "home_joints", "place_pose")
        _length(self, 3, "workspace_min", "workspace_max")
        for name, cap in (
            ("joint_speed", self.MAX_JOINT_SPEED),
            ("joint_acceleration", self.MAX_JOINT_ACCELERATION),
            ("linear_speed", self.MAX_LINEAR_SPEED),
            ("linear_acceleration", self.MAX_LINEAR_ACCELERATION),
        ):
            if not 0 < getattr(self, name) <= cap:
                raise UserError(f"robot.{name} must be in (0, {cap}], not {getattr(self, name)}")
        if self.frequency_hz not in (125.0, 500.0):
            raise UserError(f"robot.frequency_hz must be 125 (CB3) or 500 (e-Series), not {self.frequency_hz}")
        for i, (lo, hi) in enumerate(zip(self.joint_lower, self.joint_upper)):
            if not -_UR_JOINT_RANGE <= lo < hi <= _UR_JOINT_RANGE:
                raise UserError(f"robot.joint_lower[{i}] < robot.joint_upper[{i}] within +-2 turns is required")
        if any(lo >= hi for lo, hi in zip(self.workspace_min, self.workspace_max)):
            raise UserError("robot.workspace_min must be below robot.workspace_max on every axis")
        if not self.within_joint_limits(np.asarray(self.home_joints)):
            raise UserError("robot.home_joints lie outside robot.joint_lower/joint_upper")
        if not self.within_workspace(np.asarray(self.place_pose[:3])):
            raise UserError(f"robot.place_pose {list(self.place_pose[:3])} lies outside the workspace box "
                            f"{list(self.workspace_min)}..{list(self.workspace_max)}")

    def within_joint_limits(self, joints: np.ndarray) -> bool:
        return bool(np.all(joints >= self.joint_lower) and np.all(joints <= self.joint_upper))

    def within_workspace(self, points: np.ndarray) -> np.ndarray:
        """Per world point (..., 3): inside the workspace box."""
        return np.all((points >= self.workspace_min) & (points <= self.workspace_max), axis=-1)


@dataclass(frozen=True)
class GripperSettings:
    """The Robotiq 2F-85 behind the Robotiq URCap's socket on the UR controller."""

    host: str = ""  # empty: the robot's IP
    port: int = 63352
    speed: int = 128  # 0..255 of the gripper's range (20..150 mm/s)
    force: int = 64  # 0..255 of the gripper's range (20..235 N)
    timeout_s: float = 5.0  # a reply, an activation or a motion taking longer is an error
    stroke_m: float = 0.085  # fingertip distance when fully open
    open_position: int = 0  # register values of fully open and fully closed (empty) fingers
    closed_position: int = 227

    def validate(self) -> None:
        _check_host("gripper.host", self.host)
        for name in ("speed", "force", "open_position", "closed_position"):
            if not 0 <= getattr(self, name) <= 255:
                raise UserError(f"gripper.{name} must be in 0..255, not {getattr(self, name)}")
        if self.open_position >= self.closed_position:
            raise UserError("gripper.open_position must be below gripper.closed_position")
        if not 0 < self.port < 65536:
            raise UserError(f"gripper.port must be a TCP port, not {self.port}")
        if self.timeout_s <= 0 or self.stroke_m <= 0:
            raise UserError("gripper.timeout_s and gripper.stroke_m must be > 0")


@dataclass(frozen=True)
class CameraSettings:
    """The wrist RealSense: streams and the SDK's post-processing filters (librealsense's names)."""

    serial: str = ""  # empty: the only connected device
    width: int = 640  # depth stream (D4xx: 640x480, 848x480, 1280x720; L515: 640x480, 1024x768)
    height: int = 480
    color_width: int = 640  # colour stream (D4xx: 640x480 and up; L515: 960x540, 1280x720, 1920x1080)
    color_height: int = 480
    fps: int = 30
    align_to: str = "color"  # color | depth: the stream whose pixels and intrinsics the depth image uses
    timeout_ms: int = 5000
    warmup_frames: int = 10  # frames dropped after start (auto exposure, temporal filter history)
    spatial: bool = True
    spatial_magnitude: int = 2
    spatial_alpha: float = 0.5
    spatial_delta: float = 20.0
    temporal: bool = True
    temporal_alpha: float = 0.4
    temporal_delta: float = 20.0
    hole_filling: bool = False
    hole_filling_mode: int = 1  # 0 fill from left, 1 farthest from around, 2 nearest from around
    max_depth_m: float = 2.0  # returns beyond this are marked invalid

    def validate(self) -> None:
        if self.align_to not in ("color", "depth"):
            raise UserError(f"camera.align_to must be color or depth, not {self.align_to!r}")
        sizes = (self.width, self.height, self.color_width, self.color_height, self.fps, self.timeout_ms)
        if min(sizes) <= 0 or self.max_depth_m <= 0 or self.warmup_frames < 0:
            raise UserError("camera sizes, fps, timeout_ms and max_depth_m must be > 0, warmup_frames >= 0")
        if not 1 <= self.spatial_magnitude <= 5:
            raise UserError(f"camera.spatial_magnitude must be in 1..5, not {self.spatial_magnitude}")
        for name in ("spatial_alpha", "temporal_alpha"):
            if not 0 < getattr(self, name) <= 1:
                raise UserError(f"camera.{name} must be in (0, 1], not {getattr(self, name)}")
        if self.hole_filling_mode not in (0, 1, 2):
            raise UserError(f"camera.hole_filling_mode must be 0, 1 or 2, not {self.hole_filling_mode}")


@dataclass(frozen=True)
class BoardSettings:
    """The ChArUco board used for hand-eye calibration (lengths in metres)."""

    squares_x: int = 7
    squares_y: int = 5
    square_m: float = 0.035
    marker_m: float = 0.026
    dictionary: str = "DICT_5X5_100"  # a cv2.aruco predefined dictionary name

    def validate(self) -> None:
        if min(self.squares_x, self.squares_y) < 3:
            raise UserError("calibration.board.squares_x and squares_y must be >= 3")
        if not 0 < self.marker_m < self.square_m:
            raise UserError("calibration.board.marker_m must be > 0 and smaller than square_m")


@dataclass(frozen=True)
class CalibrationSettings:
    """Where `stablegrasp real calibrate` moves and what it looks for."""

    board: BoardSettings = field(default_factory=BoardSettings)
    poses_file: str = "calibration_poses.yaml"  # joint configurations to visit (relative to cell.yaml)
    min_views: int = 8

    def validate(self) -> None:
        self.board.validate()
        if self.min_views < 3:
            raise UserError("calibration.min_views must be >= 3 (hand-eye needs several rotations)")


@dataclass(frozen=True)
class CellConfig:
    """A whole real cell. Relative file names are resolved against the folder of ``cell.yaml``."""

    objects: str = "suspension"  # object set whose heightmap, entropy and primitive settings apply
    hand_eye_file: str = "hand_eye.yaml"  # written by `stablegrasp real calibrate`
    appearance_dir: str = "appearance"  # the empty cell and the class colours, written by `stablegrasp real teach`
    surface_z_m: float = 0.0  # world height the heightmap measures from (table top; bin floor for bins)
    # [x_min, x_max, y_min, y_max] metres: the work surface, e.g. a bin's floor inside its walls; only
    # points over it enter heightmaps (the walls are fixture). Empty: no limit (a table).
    surface_xy_m: tuple[float, ...] = ()
    robot: RobotSettings = field(default_factory=RobotSettings)
    gripper: GripperSettings = field(default_factory=GripperSettings)
    camera: CameraSettings = field(default_factory=CameraSettings)
    calibration: CalibrationSettings = field(default_factory=CalibrationSettings)
    folder: str = "."  # set by the loader, not read from the file

    def validate(self) -> None:
        if self.objects not in OBJECT_SETS:
            raise UserError(f"objects must be one of {', '.join(OBJECT_SETS)}, not {self.objects!r}")
        if not self.robot.ip:
            raise UserError("robot.ip is required")
        xy = self.surface_xy_m
        if xy and (len(xy) != 4 or xy[0] >= xy[1] or xy[2] >= xy[3]):
            raise UserError(f"surface_xy_m must be [x_min, x_max, y_min, y_max] with min < max, not {list(xy)}")
        for f in fields(self):
            value = getattr(self, f.name)
            if hasattr(value, "validate"):
                value.validate()

    @property
    def surface_bounds(self) -> SurfaceBounds | None:
        xy = self.surface_xy_m
        return SurfaceBounds((xy[0], xy[1]), (xy[2], xy[3])) if xy else None

    @property
    def gripper_host(self) -> str:
        return self.gripper.host or self.robot.ip

    def path(self, name: str) -> Path:
        """A file named in the config, relative to the config's folder."""
        return (Path(self.folder) / name).resolve()


def load_cell_config(path: str | Path) -> CellConfig:
    """Read and validate ``cell.yaml``."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"cell config not found: {path}")
    raw = read_settings_file(path)
    if "folder" in raw:
        raise UserError(f"{path}: unknown setting 'folder'")
    cfg = from_plain(CellConfig, raw, str(path))
    cfg = CellConfig(**{f.name: getattr(cfg, f.name) for f in fields(cfg) if f.name != "folder"},
                     folder=str(path.parent))
    try:
        cfg.validate()
    except UserError as exc:
        raise UserError(f"{path}: {exc}") from None
    return cfg


def _length(obj: object, n: int, *names: str) -> None:
    for name in names:
        if len(getattr(obj, name)) != n:
            raise UserError(f"robot.{name} must have {n} numbers, not {len(getattr(obj, name))}")


_HOST_LABEL = re.compile(r"(?!-)[A-Za-z0-9-]{1,63}(?<!-)")


def _check_host(name: str, host: str) -> None:
    """An IP address or a host name (RFC 1123: labels of 1-63 letters, digits and hyphens, 253
    characters in all), or empty (unset); anything else never reaches a socket."""
    if not host:
        return
    try:
        ipaddress.ip_address(host)
        return
    except ValueError:
        pass
    if len(host) > 253 or not all(_HOST_LABEL.fullmatch(label) for label in host.rstrip(".").split(".")):
        raise UserError(f"{name} must be an IP address or a host name, not {host[:40]!r}"
                        + ("..." if len(host) > 40 else ""))
