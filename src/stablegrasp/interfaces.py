"""The three interfaces behind which the simulated and the real cell differ.

Heightmap, policy, planners and trainer only ever talk to these. Poses are 4x4 homogeneous matrices in
the world frame (origin at the centre of the work surface, z up, metres); camera poses use OpenCV axes
(x right, y down, z along the optical axis).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from stablegrasp.geometry.heightmap import Intrinsics

# The cameras perception names objects through: the simulated cell's fixed side camera, or the wrist
# camera from the overview of a taught cell (real cells have only this one).
CAMERA_VIEWS = ("side", "wrist")


class DepthCamera(Protocol):
    """A depth camera (in this system: on the wrist)."""

    @property
    def intrinsics(self) -> Intrinsics: ...

    def pose(self) -> np.ndarray:
        """world_T_camera (4x4, OpenCV axes) at the moment of the last or next capture."""

    def capture(self) -> np.ndarray:
        """One depth image (H, W), metres along the optical axis; 0 or NaN where invalid."""


class ColourDepthCamera(DepthCamera, Protocol):
    """A depth camera that also gives a colour image in the depth's pixels (a RealSense aligned to colour)."""

    def capture_rgbd(self) -> tuple[np.ndarray, np.ndarray | None]:
        """Depth (H, W) metres and RGB (H, W, 3) uint8 of one frame; RGB None when the camera has no colour."""


@dataclass(frozen=True)
class ArmState:
    joints: np.ndarray  # (6,) radians
    tcp_pose: np.ndarray  # 4x4 world_T_tcp; tcp is the point midway between the fingertips
    gripper_opening_m: float  # distance between the fingertips
    object_detected: bool  # the gripper stopped on something while closing


class ArmWithGripper(Protocol):
    """A 6-axis arm with a parallel-jaw gripper."""

    def state(self) -> ArmState: ...

    def move_joints(self, path: np.ndarray) -> None:
        """Follow a joint path (K, 6) radians, time-parameterised by the implementation."""

    def move_linear(self, tcp_pose: np.ndarray) -> bool:
        """Straight-line tool motion to a pose; False when the motion was stopped (contact, limits)."""

    def open_gripper(self) -> None: ...

    def close_gripper(self) -> bool:
        """Close; True when an object stopped the fingers."""


@dataclass(frozen=True)
class ObjectState:
    id: int
    class_name: str
    pose: np.ndarray  # 4x4 world_T_object


class GroundTruth(Protocol):
    """What only a simulator knows: used for rewards and metrics, never by the policy. (Which object a
    grasp lifted is part of the grasp's own outcome, ``world.sim.GraspOutcome.held_id``.)"""

    def objects(self) -> list[ObjectState]:
        """Every object still in the scene, with its world pose."""

    def object_xy(self, object_id: int) -> tuple[float, float]:
        """World x, y (metres) of an object's centre of mass."""
