"""The real cell behind the task planner's :class:`~stablegrasp.task.planner.Workcell`.

The devices of :class:`~stablegrasp.hardware.real_cell.RealCell`: the UR arm (or a
:class:`~stablegrasp.hardware.dry_run.DryRunArm` around it, which checks and records every motion and
sends none), the Robotiq gripper through the arm, the wrist RealSense. Frames: world (origin at the
centre of the work surface, z up, metres), as everywhere (:mod:`stablegrasp.interfaces`).

- ``move_camera_above``: the joints that put the wrist camera ``capture_height_m`` above the point,
  looking straight down (:func:`~stablegrasp.hardware.wrist_view.view_joints`, the controller's inverse
  kinematics), one joint move checked against the joint limits and the workspace box before it is
  sent. A refused view is the planner's reason to end the attempt, not a crash. No collision
  planning: the real cell has no model of its scene, as before the planner drove it.
- ``capture``: the heightmap of one depth frame from where the camera is
  (:func:`~stablegrasp.hardware.wrist_view.wrist_heightmap`, back-projecting only the pixels that can
  see the heightmap's column). A dry run never moves, so it captures from where the arm really is.
- ``grasp`` / ``push``: :mod:`stablegrasp.world.primitives`, the same functions the simulator runs.
  ``holding`` is the gripper's own object detection after the lift and hold (a part that slipped out
  reads as none), and only after the fingers stopped on something while closing.
- ``place_held``: :func:`~stablegrasp.world.primitives.place` at ``robot.place_pose``; a refused place
  leaves an object in the gripper, so it stops the run (MotionRefused) instead of going on.
- ``look``: with a taught cell (:mod:`stablegrasp.perception.teaching`, ``stablegrasp real teach``),
  the wrist camera's overview: the camera moved ``capture_height_m`` above the work surface's centre,
  one colour frame, checked to be from the pose the empty cell was taught from, and
  :class:`~stablegrasp.task.views.TaughtView`'s perception on it (``real run --target CLASS``).
  Otherwise the target the user placed with ``--target-xy``, as one detection of class ``unknown``,
  until a grasp has held something and it has been placed: with no camera to tell the target from a
  neighbour, a placed object is taken to be gone from there and the planner decides whether it was
  the target (the grasp was on the occupied region at the heightmap's centre); if it was not, the
  planner goes on at the target's last place, where the heightmap still shows it.

``--target CLASS`` needs the cell taught: the empty cell and every class of the set
(:func:`class_target_view`, before any device opens). The shipped classifiers learnt the simulated
side camera's view, so the taught overview names classes by colour and silhouette: well on sets of
distinct colours (suspension, YCB), not on parts of one colour told apart by shape alone (teeth).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import numpy as np

from stablegrasp.config import ObjectSetConfig
from stablegrasp.errors import UserError
from stablegrasp.geometry.heightmap import HeightmapGrid, SurfaceBounds
from stablegrasp.hardware.cell_config import CellConfig, pose_matrix
from stablegrasp.hardware.errors import DeviceUnavailable, MotionRefused
from stablegrasp.hardware.wrist_view import ViewingArm, view_joints, view_tcp, wrist_heightmap
from stablegrasp.interfaces import ColourDepthCamera
from stablegrasp.perception.detect import Detection
from stablegrasp.perception.teaching import OVERVIEW_XY, read_appearance
from stablegrasp.primitive import Primitive
from stablegrasp.task.planner import GraspResult
from stablegrasp.task.views import TaughtView
from stablegrasp.world import primitives
from stablegrasp.world.primitives import PlanningArm, PrimitiveResult
from stablegrasp.world.scenes import class_names

UNKNOWN_CLASS = "unknown"  # the class of a target given by its place


class CellArm(PlanningArm, ViewingArm, Protocol):
    """The arm a RealWorkcell drives: :class:`~stablegrasp.hardware.ur_arm.URArm` or a dry run's."""


def class_target_view(target: str, objects: ObjectSetConfig, appearance_dir: Path) -> TaughtView:
    """The taught overview for ``--target CLASS``: a UserError, before any device opens, when the
    class is not one of the set's, or the cell has not been taught the empty cell and every class."""
    classes = class_names(objects)
    if target not in classes:
        raise UserError(f"--target {target}: not a class of the object set {objects.name} ({', '.join(classes)})")
    appearance = read_appearance(appearance_dir, objects.name)
    missing = appearance.missing(classes)
    if missing:
        raise UserError(f"--target {target}: the cell has not been taught {', '.join(missing)}: teach each class "
                        "with one part under the camera (stablegrasp real teach --class NAME)")
    return TaughtView(objects, appearance)


def target_centre(target_xy: Sequence[float] | None, cfg: CellConfig) -> tuple[float, float]:
    """The heightmap's centre for ``real run``: ``--target-xy`` (default the origin), finite and inside the
    workspace's x, y; checked before any device opens."""
    centre = (float(target_xy[0]), float(target_xy[1])) if target_xy else (0.0, 0.0)
    lo, hi = cfg.robot.workspace_min, cfg.robot.workspace_max
    if not all(np.isfinite(centre)) or not (lo[0] <= centre[0] <= hi[0] and lo[1] <= centre[1] <= hi[1]):
        raise UserError(f"--target-xy {list(centre)} must be finite and inside the workspace's x, y "
                        f"({lo[0]}..{hi[0]}, {lo[1]}..{hi[1]} m); nothing was opened")
    return centre


def check_view(cfg: CellConfig, objects: ObjectSetConfig, flange_T_camera: np.ndarray,
               centre: tuple[float, float]) -> None:
    """A UserError, before any device opens, when the view above ``centre`` (world x, y metres) would
    take the TCP outside the workspace box: the first motion of every action."""
    tcp = view_tcp(flange_T_camera, pose_matrix(cfg.robot.tcp_pose), centre, cfg.surface_z_m,
                   objects.camera.capture_height_m)[:3, 3]
    if not cfg.robot.within_workspace(tcp):
        raise UserError(f"--target-xy {list(centre)}: the camera's view {objects.camera.capture_height_m} m above it "
                        f"puts the TCP at {np.round(tcp, 3).tolist()} m, outside the workspace box "
                        f"{list(cfg.robot.workspace_min)}..{list(cfg.robot.workspace_max)}; nothing was opened")


class RealWorkcell:
    """A :class:`~stablegrasp.task.planner.Workcell` over a real cell's arm and wrist camera.

    ``flange_T_camera``: the hand-eye result (4x4). Either ``view``, the taught overview
    (:func:`class_target_view`), or ``target_xy``, the target's centre, world metres, checked by
    :func:`target_centre`; either way the views were checked by :func:`check_view`.
    """

    def __init__(self, arm: CellArm, camera: ColourDepthCamera, cfg: CellConfig, objects: ObjectSetConfig,
                 flange_T_camera: np.ndarray, target_xy: tuple[float, float] | None = None,
                 view: TaughtView | None = None) -> None:
        if (target_xy is None) == (view is None):
            raise ValueError("give the target's place or a taught view, one of the two")
        self.arm, self.camera, self.cfg, self.objects = arm, camera, cfg, objects
        self._flange_T_camera = np.asarray(flange_T_camera, dtype=float)
        self.view = view
        # Not seen by a camera: no pixels, no silhouette to compare.
        self._target = None if target_xy is None else Detection(0, UNKNOWN_CLASS, target_xy, 0, 0.0, 0.0)
        self._placed = False

    @property
    def surface_z(self) -> float:
        return self.cfg.surface_z_m

    @property
    def surface_bounds(self) -> SurfaceBounds | None:
        return self.cfg.surface_bounds

    def look(self) -> list[Detection]:
        """What the taught overview shows now; without one, the target at ``--target-xy`` until a held
        object has been placed."""
        if self.view is None:
            return [] if self._placed or self._target is None else [self._target]
        if (reason := self.move_camera_above(OVERVIEW_XY)) is not None:
            raise MotionRefused(f"cannot reach the overview to look: {reason}")
        _, rgb = self.camera.capture_rgbd()
        if rgb is None:
            raise DeviceUnavailable("the wrist camera gives no colour image: set camera.align_to: color")
        return self.view.look(rgb, self.camera.intrinsics, self.camera.pose(), self.cfg.surface_z_m)

    def move_camera_above(self, xy: tuple[float, float]) -> str | None:
        try:
            joints = view_joints(self.arm, self._flange_T_camera, xy, self.cfg.surface_z_m,
                                 self.objects.camera.capture_height_m)
            self.arm.move_joints(joints[None])
        except MotionRefused as exc:  # refused before anything was sent: the arm is where it was
            return str(exc)
        return None

    def capture(self, xy: tuple[float, float]) -> np.ndarray:
        camera = self.camera
        depth = camera.capture()
        return wrist_heightmap(depth, camera.intrinsics, camera.pose(), HeightmapGrid(self.objects.heightmap, xy),
                               self.cfg.surface_z_m, self.cfg.surface_bounds, self.objects.camera.min_range_m)

    def grasp(self, x: float, y: float, z: float, yaw: float) -> GraspResult:
        result = primitives.grasp(self.arm, x, y, z, yaw, self.objects.primitive)
        holding = result.object_detected and self.arm.state().object_detected
        return GraspResult(result.executed, result.refused, result.object_detected, holding=holding)

    def push(self, x: float, y: float, z: float, yaw: float) -> PrimitiveResult:
        return primitives.push(self.arm, x, y, z, yaw, self.objects.primitive)

    def check(self, primitive: Primitive, x: float, y: float, z: float, yaw: float) -> str | None:
        return primitives.check(self.arm, primitive, x, y, z, yaw, self.objects.primitive)

    def place_held(self) -> None:
        place = pose_matrix(self.cfg.robot.place_pose)
        result = primitives.place(self.arm, float(place[0, 3]), float(place[1, 3]), float(place[2, 3]),
                                  self.objects.primitive)
        if result.refused:
            raise MotionRefused(f"cannot place the held object at robot.place_pose: {result.refused}")
        self._placed = True
