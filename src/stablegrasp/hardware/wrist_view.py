"""The real cell's wrist camera looking straight down: where the arm must be for a view, and the
heightmap of what it captured there.

Frames: world (origin at the centre of the work surface, z up, metres); camera poses use OpenCV axes
(x right, y down, z along the optical axis). A view puts the camera ``height_m`` above a point of the
work surface with image x along world x and the optical axis straight down, as the simulated env's
wrist camera captures. `real run` (through :class:`~stablegrasp.task.real_workcell.RealWorkcell`),
`real check` and the replay of recordings build their heightmaps here.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from stablegrasp.errors import UserError
from stablegrasp.geometry.heightmap import HeightmapGrid, Intrinsics, SurfaceBounds, check_depth_units, heightmap_from_depth

LOOK_DOWN = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])  # world_R_camera: optical axis down, x along x


class ViewingArm(Protocol):
    """What a view needs of an arm (:class:`~stablegrasp.hardware.ur_arm.URArm` or the dry run's)."""

    flange_T_tcp: np.ndarray  # 4x4, the tool centre point in the flange frame

    def inverse_kinematics(self, world_T_tcp: np.ndarray) -> np.ndarray:
        """Joints (6,) radians reaching the TCP pose, or :class:`~stablegrasp.hardware.errors.MotionRefused`."""


def view_tcp(flange_T_camera: np.ndarray, flange_T_tcp: np.ndarray, centre: tuple[float, float],
             surface_z_m: float, height_m: float) -> np.ndarray:
    """world_T_tcp (4x4) that puts the camera ``height_m`` above world (x, y) ``centre`` on the work
    surface at ``surface_z_m``, looking straight down (``flange_T_camera``: the hand-eye result)."""
    world_T_camera = np.eye(4)
    world_T_camera[:3, :3] = LOOK_DOWN
    world_T_camera[:3, 3] = (*centre, surface_z_m + height_m)
    world_T_tcp: np.ndarray = world_T_camera @ np.linalg.inv(flange_T_camera) @ flange_T_tcp
    return world_T_tcp


def view_joints(arm: ViewingArm, flange_T_camera: np.ndarray, centre: tuple[float, float], surface_z_m: float,
                height_m: float) -> np.ndarray:
    """Joints (6,) radians of the view above ``centre`` (see :func:`view_tcp`), by the arm's inverse kinematics."""
    return arm.inverse_kinematics(view_tcp(flange_T_camera, arm.flange_T_tcp, centre, surface_z_m, height_m))


def wrist_heightmap(depth: np.ndarray, intrinsics: Intrinsics, world_T_camera: np.ndarray, grid: HeightmapGrid,
                    surface_z_m: float, bounds: SurfaceBounds | None, min_range_m: float | None = None) -> np.ndarray:
    """The heightmap (N, N) metres above the work surface at ``surface_z_m`` within ``bounds`` of a depth
    image (metres) taken from ``world_T_camera``; a UserError for depth that is not in metres or holds
    nothing, or none of whose valid pixels sees the box. ``min_range_m``, for a camera looking straight
    down: nothing lies higher than its height less this, so only the pixels that can see the box's
    column are back-projected."""
    above = float(world_T_camera[2, 3]) - surface_z_m
    check_depth_units(depth, max(above, 0.05))
    top = None if min_range_m is None else max(above - min_range_m, 0.01)
    heightmap = heightmap_from_depth(depth, intrinsics, world_T_camera, grid, surface_z_m, bounds, top)
    on_surface = np.isfinite(heightmap)
    if bounds is not None:  # cells beyond the surface read 0 whatever the camera saw
        on_surface &= grid.cells_on(bounds)
    if not on_surface.any():
        x, y = grid.center
        raise UserError(f"no valid depth pixel sees the heightmap's box around ({x:.3f}, {y:.3f}) m: "
                        "check the camera pose and where the camera looks")
    return heightmap
