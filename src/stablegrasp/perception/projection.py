"""Side camera geometry: image <-> horizontal world planes, and top-down grids over the work surface.

Camera poses are ``world_T_camera`` in OpenCV axes (x right, y down, z along the optical axis), as in
:mod:`stablegrasp.geometry.heightmap`. A pixel seen on the plane ``z = z0`` (world metres) is the
intersection of its viewing ray with that plane; between the image and such a plane the mapping is a
homography.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from stablegrasp.geometry.heightmap import Intrinsics


def plane_to_image(intrinsics: Intrinsics, world_T_camera: np.ndarray, z0: float) -> np.ndarray:
    """3x3 homography from world (x, y, 1) on the plane z = z0 to image (u, v, 1)."""
    camera_T_world = np.linalg.inv(world_T_camera)
    r, t = camera_T_world[:3, :3], camera_T_world[:3, 3]
    return intrinsics.matrix() @ np.column_stack([r[:, 0], r[:, 1], r[:, 2] * z0 + t])


def project_to_plane(points: np.ndarray, camera_xyz: np.ndarray, z0: float) -> np.ndarray:
    """Where the rays from the camera centre through world points (M, 3) meet z = z0: (M, 2) x, y.

    The silhouette an object casts on the plane, seen from the camera, is the hull of its projected
    vertices.
    """
    scale = (z0 - camera_xyz[2]) / (points[:, 2] - camera_xyz[2])
    return camera_xyz[:2] + (points[:, :2] - camera_xyz[:2]) * scale[:, None]


@dataclass(frozen=True)
class PlaneGrid:
    """A square top-down grid on the plane z = ``z0``: ``cells x cells`` of ``resolution`` metres,
    centred on ``center`` (world x, y). Column grows with world x, row with world y."""

    center: tuple[float, float]
    size_m: float
    resolution: float
    z0: float

    @property
    def cells(self) -> int:
        return int(round(self.size_m / self.resolution))

    def world_from_grid(self) -> np.ndarray:
        """3x3 map from grid (col, row, 1) (cell centres at integers, as OpenCV's pixels) to world."""
        corner = self.size_m / 2.0 - self.resolution / 2.0
        return np.array(
            [
                [self.resolution, 0.0, self.center[0] - corner],
                [0.0, self.resolution, self.center[1] - corner],
                [0.0, 0.0, 1.0],
            ]
        )

    def image_from_grid(self, intrinsics: Intrinsics, world_T_camera: np.ndarray) -> np.ndarray:
        return plane_to_image(intrinsics, world_T_camera, self.z0) @ self.world_from_grid()

    def to_world(self, col: np.ndarray, row: np.ndarray) -> np.ndarray:
        """World (x, y) of (fractional) cell coordinates: (M, 2)."""
        g = self.world_from_grid()
        return np.stack([g[0, 0] * np.asarray(col) + g[0, 2], g[1, 1] * np.asarray(row) + g[1, 2]], -1)


def top_down_mask(mask: np.ndarray, grid: PlaneGrid, image_from_grid: np.ndarray,
                  close: int) -> tuple[np.ndarray, np.ndarray]:
    """An image mask (H, W) uint8 on the top-down ``grid``, closed with an ellipse ``close`` cells
    across and opened with a 3-cell one: the window of the grid that can hold it (the whole grid
    costs ten times as much), and the window's corner cell (col, row). ``image_from_grid``:
    :meth:`PlaneGrid.image_from_grid`."""
    x, y, w, h = cv2.boundingRect(mask)
    corners = np.array([[x - 1, x + w, x - 1, x + w], [y - 1, y - 1, y + h, y + h], [1.0, 1.0, 1.0, 1.0]])
    cells = np.linalg.inv(image_from_grid) @ corners
    if (cells[2] > 0).all():
        cells = cells[:2] / cells[2]
        # The margin keeps the morphology's reach inside the window, so the result is the whole grid's.
        low = np.clip(np.floor(cells.min(axis=1)).astype(int) - close - 4, 0, grid.cells)
        high = np.clip(np.ceil(cells.max(axis=1)).astype(int) + close + 4, 0, grid.cells)
    else:  # a corner's ray misses the plane (a camera looking near the horizon): the whole grid
        low, high = np.zeros(2, int), np.full(2, grid.cells)
    if w == 0 or (high <= low).any():
        return np.zeros((0, 0), np.uint8), low
    shift = np.array([[1.0, 0.0, low[0]], [0.0, 1.0, low[1]], [0.0, 0.0, 1.0]])
    top = cv2.warpPerspective(mask, image_from_grid @ shift, tuple(int(n) for n in high - low),
                              flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP)
    top = cv2.morphologyEx(top, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (close, close)))
    return cv2.morphologyEx(top, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))), low


def image_pixels(objects: list[np.ndarray], grid: PlaneGrid, image_from_grid: np.ndarray,
                 pixels: tuple[np.ndarray, np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per object (its top-down cells (col, row) on ``grid``, which no other object's share): the
    (rows, cols) of the image ``pixels`` (rows, cols) that fall on its cells."""
    if not objects:
        return []
    v, u = pixels
    grid_from_image = np.linalg.inv(image_from_grid)
    p = grid_from_image @ np.stack([u + 0.0, v + 0.0, np.ones(len(u))])
    col, row = np.floor(p[0] / p[2]).astype(int), np.floor(p[1] / p[2]).astype(int)
    # Owners on the window of the grid that holds every object's cells, not the whole grid.
    every = np.concatenate(objects).astype(int)
    (col0, row0), (col1, row1) = every.min(axis=0), every.max(axis=0) + 1
    owner = np.full((row1 - row0, col1 - col0), -1)
    for k, cells in enumerate(objects):
        owner[cells[:, 1].astype(int) - row0, cells[:, 0].astype(int) - col0] = k
    ok = (col >= col0) & (col < col1) & (row >= row0) & (row < row1)
    of = np.full(len(u), -1)
    of[ok] = owner[row[ok] - row0, col[ok] - col0]
    return [(v[of == k], u[of == k]) for k in range(len(objects))]
