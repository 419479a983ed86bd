"""Grasp, push and place, written once against the arm interface so that the sim and the real cell share them.

Each primitive is a function of the world pose (x, y, z, yaw) the policy chose, with the conventions of
``geometry/heightmap.py``: a grasp at yaw θ closes the fingers along (cos θ, sin θ); a push at yaw θ
strokes along (cos θ, sin θ). ``z`` is the world height of the TCP, the fingertip midpoint with the
fingers closed: for a grasp the lowest point the fingertips reach, for a push the height of the closed
fingertips during the stroke. The tool always points straight down.

On the 2F-85 the fingertips rise as the fingers open (its four-bar linkage): with the TCP at z, the
pads' lower edges stand above z by about 0.3 mm at a 15 mm opening, 1.6 mm at 40 mm, 5 mm at 60 mm and
13 mm fully open (85 mm; measured on the model). So a grasp descends with the open tips 13 mm above z
and closes there; the pads meet a part at about z unless it is wider than 50 mm. A round part (a
shaft, a spring lying down) holds when the pads meet it below its widest line, i.e. z below its axis.

Before anything moves, the whole chain of straight tool motions is checked (``arm.check_linear``); a
refused primitive returns the reason and moves nothing. :func:`check` runs the same check alone, so that
a greedy loop can pass over an action the cell would refuse without spending one
(:mod:`stablegrasp.policy.selection`). Ground truth is never read here: a simulator
passes ``on_closed`` / ``on_held`` callbacks, called when the fingers have closed and at the end of the
hold, and measures what it needs there.

Speed: the primitives only say where the tool goes. The simulated arm (``world.arm.SimArm``) moves
kinematically (qpos set, no time simulated) wherever the robot touches nothing and holds nothing, i.e.
in free space above the scene and on the way down until 2 cm before the first contact, and simulates
the contact-relevant rest: the last part of the descent, closing, lift, hold, push stroke.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol, Sequence

import numpy as np

from stablegrasp.config import PrimitiveConfig
from stablegrasp.interfaces import ArmWithGripper
from stablegrasp.primitive import Primitive


class PlanningArm(ArmWithGripper, Protocol):
    """An arm that can also check a motion before running it and hold still for a while."""

    def check_linear(self, poses: Sequence[np.ndarray]) -> str | None:
        """Why the chain of straight tool motions from here through these poses can't run, or None."""

    def wait(self, seconds: float) -> None: ...


@dataclass(frozen=True)
class PrimitiveResult:
    """What a primitive came to: executed, or refused before anything moved. The one result type of
    a primitive: the simulator's grasp (``world.sim.GraspOutcome``) and the task planner's workcell
    grasp (``task.planner.GraspResult``) extend it with what they know besides."""

    executed: bool
    refused: str | None = None  # the reason, when the primitive was refused before moving
    object_detected: bool = False  # grasp: the fingers stopped on something


Callback = Callable[[], None] | None


def top_down_pose(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    """world_T_tcp pointing straight down with the finger-closing axis (TCP x) at yaw from world +x."""
    c, s = np.cos(yaw), np.sin(yaw)
    pose = np.eye(4)
    pose[:3, :3] = [[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]]
    pose[:3, 3] = (x, y, z)
    return pose


def grasp_poses(x: float, y: float, z: float, yaw: float, cfg: PrimitiveConfig) -> list[np.ndarray]:
    """world_T_tcp of a grasp's straight motions: above (lift_height_m up), bottom, above again."""
    above = top_down_pose(x, y, z + cfg.lift_height_m, yaw)
    return [above, top_down_pose(x, y, z, yaw), above]


def push_poses(x: float, y: float, z: float, yaw: float, cfg: PrimitiveConfig) -> list[np.ndarray]:
    """world_T_tcp of a push's straight motions: above the start, start, end (push_length_m along yaw),
    above the end."""
    dx, dy = cfg.push_length_m * np.cos(yaw), cfg.push_length_m * np.sin(yaw)
    return [top_down_pose(x, y, z + cfg.lift_height_m, yaw), top_down_pose(x, y, z, yaw),
            top_down_pose(x + dx, y + dy, z, yaw), top_down_pose(x + dx, y + dy, z + cfg.lift_height_m, yaw)]


def check(arm: PlanningArm, primitive: Primitive, x: float, y: float, z: float, yaw: float,
          cfg: PrimitiveConfig) -> str | None:
    """Why :func:`grasp` or :func:`push` at this pose would be refused from where the arm is now, or
    None; nothing moves."""
    poses = grasp_poses if primitive == Primitive.GRASP else push_poses
    return arm.check_linear(poses(x, y, z, yaw, cfg))


def grasp(arm: PlanningArm, x: float, y: float, z: float, yaw: float, cfg: PrimitiveConfig,
          on_closed: Callback = None, on_held: Callback = None) -> PrimitiveResult:
    """Approach from lift_height_m above, descend with open fingers to z, close, lift, hold hold_s.

    The hold is skipped when the gripper reports that nothing stopped its fingers.
    """
    poses = grasp_poses(x, y, z, yaw, cfg)
    if reason := arm.check_linear(poses):
        return PrimitiveResult(False, reason)
    above, bottom, _ = poses
    arm.open_gripper()
    arm.move_linear(above)
    arm.move_linear(bottom)
    detected = arm.close_gripper()
    if on_closed:
        on_closed()
    arm.move_linear(above)
    if detected:  # with nothing between the fingers there is nothing to hold
        arm.wait(cfg.hold_s)
    if on_held:
        on_held()
    return PrimitiveResult(True, None, detected)


def push(arm: PlanningArm, x: float, y: float, z: float, yaw: float, cfg: PrimitiveConfig) -> PrimitiveResult:
    """Fingers closed, descend at (x, y) to z, stroke push_length_m along yaw, rise again.

    The fingers close along the stroke direction, so the leading face is the outside of one finger.
    """
    poses = push_poses(x, y, z, yaw, cfg)
    if reason := arm.check_linear(poses):
        return PrimitiveResult(False, reason)
    above_start, start, end, above_end = poses
    arm.move_linear(above_start)
    arm.close_gripper()
    arm.move_linear(start)
    arm.move_linear(end)
    arm.move_linear(above_end)
    return PrimitiveResult(True)


def place(arm: PlanningArm, x: float, y: float, z: float, cfg: PrimitiveConfig) -> PrimitiveResult:
    """Carry the held object over (x, y), lower the TCP to z, open, and rise again (yaw kept)."""
    here = arm.state().tcp_pose
    yaw = float(np.arctan2(here[1, 0], here[0, 0]))
    up = top_down_pose(here[0, 3], here[1, 3], max(here[2, 3], z + cfg.lift_height_m), yaw)
    above = top_down_pose(x, y, up[2, 3], yaw)
    bottom = top_down_pose(x, y, z, yaw)
    if reason := arm.check_linear([up, above, bottom, above]):
        return PrimitiveResult(False, reason)
    for pose in (up, above, bottom):
        arm.move_linear(pose)
    arm.open_gripper()
    arm.move_linear(above)
    return PrimitiveResult(True)
