"""From a chosen pixel and rotation to the world pose a primitive runs at (one mapping for sim and real).

(x, y) is the centre of heightmap cell (row, col) through :meth:`HeightmapGrid.pixel_to_world`; yaw is
rotation index k through :func:`yaw_of_rotation`. z is the world height of the TCP (fingertip midpoint
with the fingers closed, :mod:`stablegrasp.world.primitives`), from the height s = heightmap[row, col]
above the work surface:

    grasp  z = surface_z + max(s - grasp_depth_m, 0)    the fingertips go grasp_depth_m below the
                                                         surface point, never below the work surface
    push   z = surface_z + s + push_height_m             the closed fingertips skim above the point

(VPG clamps its grasps to the workspace floor in the same way.) An unknown cell (NaN) is never chosen
while the feasibility mask allows anything else; if it is, s is the highest known height of the
heightmap (:func:`~stablegrasp.geometry.heightmap.height_at`), so that the gripper stops above
whatever it could not see rather than dive into it.
"""

from __future__ import annotations

import numpy as np

from stablegrasp.config import PrimitiveConfig
from stablegrasp.geometry.heightmap import HeightmapGrid, height_at, yaw_of_rotation
from stablegrasp.primitive import Primitive


def action_pose(
    primitive: int,
    k: int,
    row: int,
    col: int,
    heightmap: np.ndarray,
    grid: HeightmapGrid,
    rotations: int,
    surface_z: float,
    cfg: PrimitiveConfig,
) -> tuple[float, float, float, float]:
    """World pose (x, y, z, yaw) of primitive ``primitive`` at cell (row, col) and rotation ``k``."""
    x, y = grid.pixel_to_world(row, col)
    yaw = float(yaw_of_rotation(k, rotations))
    height = height_at(heightmap, row, col)
    if primitive == Primitive.GRASP:
        z = surface_z + max(height - cfg.grasp_depth_m, 0.0)
    else:
        z = surface_z + height + cfg.push_height_m
    return float(x), float(y), float(z), yaw
