"""Which actions the work surface's fixtures leave room for, and the camera saw: a mask over
(primitive, rotation, row, col), its first axis indexed by :class:`stablegrasp.primitive.Primitive`.

A bin's walls refuse every grasp or push whose gripper would reach into them (the arm checks this
before it moves, ``world.arm.SimArm.check_linear``). The heightmap leaves the walls out (they are
fixture, not scene), so a network can never learn from the state where they are; the selection
rule instead leaves such actions out of the action space (:mod:`stablegrasp.policy.selection`).

The gripper's footprint near the floor is a rectangle centred on the TCP, ``HALF_LENGTH_M`` along
the finger-closing axis (the open 2F-85's fingers and knuckles) and ``HALF_WIDTH_M`` across it. A
grasp is clear when the rectangle at (x, y, yaw) lies inside the surface bounds; a push when the
rectangle swept from the stroke's start to its end does. Both rectangles are convex, as is the
bounds box, so checking the corners suffices.

The half sizes were measured on the cell model in an empty bin: the smallest distance from a wall's
inner face at which ``check_linear`` accepts a descent to the floor was 74 mm with the closing axis
towards the wall and 20 mm with it along the wall, at every TCP height up to 30 mm above the floor
(``tests/test_feasibility.py`` checks the mask against the arm). Conventions as
:mod:`stablegrasp.geometry.heightmap`.
"""

from __future__ import annotations

import numpy as np

from stablegrasp.geometry.heightmap import HeightmapGrid, SurfaceBounds, yaw_of_rotation
from stablegrasp.primitive import Primitive

HALF_LENGTH_M = 0.074  # along the closing axis, open fingers
HALF_WIDTH_M = 0.020  # across it


def fixture_clear(grid: HeightmapGrid, bounds: SurfaceBounds | None, rotations: int,
                  push_length_m: float) -> np.ndarray | None:
    """(2, R, N, N) bool: True where the gripper clears the fixtures; None when nothing bounds the
    surface (a table: every action is clear)."""
    if bounds is None:
        return None
    n = grid.pixels
    rows, cols = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x, y = (np.asarray(v, dtype=float) for v in grid.pixel_to_world(rows, cols))
    yaws = np.asarray(yaw_of_rotation(np.arange(rotations), rotations), dtype=float)
    along = np.stack([np.cos(yaws), np.sin(yaws)], -1)  # (R, 2)
    across = np.stack([-np.sin(yaws), np.cos(yaws)], -1)
    mask = np.ones((2, rotations, n, n), bool)
    for primitive, reach in ((Primitive.GRASP, (-HALF_LENGTH_M, HALF_LENGTH_M)),
                             (Primitive.PUSH, (-HALF_LENGTH_M, HALF_LENGTH_M + push_length_m))):
        for a in reach:
            for b in (-HALF_WIDTH_M, HALF_WIDTH_M):
                offset = a * along + b * across  # (R, 2)
                cx = x[None] + offset[:, 0, None, None]
                cy = y[None] + offset[:, 1, None, None]
                mask[primitive] &= bounds.contains(cx, cy)
    return mask


def action_mask(heightmap: np.ndarray, grid: HeightmapGrid, bounds: SurfaceBounds | None, rotations: int,
                push_length_m: float) -> np.ndarray | None:
    """(2, R, N, N) bool: the actions the fixtures leave room for (:func:`fixture_clear`) whose cell is
    known: no grasp or push starts where the camera saw nothing (NaN), since whatever is there is
    unseen. None when every action is allowed."""
    clear = fixture_clear(grid, bounds, rotations, push_length_m)
    known = np.isfinite(heightmap)
    if known.all():
        return clear
    if clear is None:
        clear = np.ones((2, rotations, *known.shape), bool)
    return clear & known[None, None]
