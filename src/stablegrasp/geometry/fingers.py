"""Where the open fingers come down: whether a grasp's finger pads land on something standing above
the height the grasp closes at.

A grasp at (k, row, col) lowers the open 2F-85 until its fingertips are ``grasp_depth_m`` below the
heightmap there (:mod:`stablegrasp.geometry.action`), its pads ``FINGER_PAD_M`` either side of the
point along the closing axis (yaw of rotation k, :mod:`stablegrasp.geometry.heightmap`'s conventions:
rows along world y, columns along x). Where the heightmap under a pad (the highest cell within one
pixel of its centre) stands above that height, the pad lands on it first: in a plateau of packed
blocks every such grasp closed on nothing (docs/diagnosis.md, 0.6.1). Off the map counts as clear,
as does an unknown cell (NaN): the camera saw nothing standing there. So does a cell no higher than
``floor_m``: a grasp on a part shorter than the grasp depth closes at the surface, and the bare
surface around it reads a little above 0 (1e-8 m in simulation, a millimetre or two of noise on a
real camera), which is no neighbour's top.
"""

from __future__ import annotations

import cv2
import numpy as np

from stablegrasp.geometry.heightmap import yaw_of_rotation

FINGER_PAD_M = 0.046  # the open 2F-85's pad centres from the TCP axis: 42.5 mm inner faces plus half a pad


def pads_clear(heightmap: np.ndarray, resolution_m: float, rotations: int, grasp_depth_m: float,
               floor_m: float) -> np.ndarray:
    """(R, N, N) bool: whether both open finger pads of the grasp at (k, row, col) land no higher than
    where it closes (or than ``floor_m``, bare surface), for a heightmap (N, N) in metres above the work
    surface at ``resolution_m`` a cell."""
    height = np.nan_to_num(np.asarray(heightmap, dtype=np.float32), nan=0.0)
    n = height.shape[0]
    top = cv2.dilate(height, np.ones((3, 3), np.uint8))
    closes_at = np.maximum(height - grasp_depth_m, floor_m)
    yaws = np.asarray(yaw_of_rotation(np.arange(rotations), rotations), dtype=float)
    # Pixel offsets of the pad centres, rounded as HeightmapGrid.world_to_pixel floors a cell centre.
    d_col = np.floor(0.5 + FINGER_PAD_M / resolution_m * np.cos(yaws)).astype(int)
    d_row = np.floor(0.5 + FINGER_PAD_M / resolution_m * np.sin(yaws)).astype(int)
    margin = int(np.abs(np.concatenate([d_col, d_row])).max())
    padded = np.pad(top, margin)  # zeros: off the map nothing stands
    clear = np.ones((rotations, n, n), bool)
    for k in range(rotations):
        for side in (-1, 1):
            r0, c0 = margin + side * d_row[k], margin + side * d_col[k]
            clear[k] &= padded[r0:r0 + n, c0:c0 + n] <= closes_at
    return clear
