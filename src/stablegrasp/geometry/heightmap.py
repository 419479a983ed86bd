"""Depth image -> point cloud -> world -> target-centred heightmap, and the one pixel<->world mapping.

Shared by the simulated and the real cell; pure numpy, vectorised.

Frames and conventions (written here once; everything else calls these functions):

- Camera frame: OpenCV pinhole axes, x right, y down, z forward along the optical axis, metres.
  ``world_T_camera`` is the 4x4 pose of that frame in the world frame.
- World frame: origin at the centre of the work surface, z up, metres.
- Heightmap: a square ``N x N`` array ``hm[row, col]`` covering ``size_m`` around a centre
  ``(cx, cy)``. Column index grows with world **x**, row index grows with world **y**:

      x = cx + (col + 0.5 - N/2) * resolution
      y = cy + (row + 0.5 - N/2) * resolution

  Each cell holds a height (metres) above the work surface (``surface_z``: the table top, or the bin
  floor for bin picking); points below the surface read as the surface (0). **NaN marks an unknown
  cell**: no depth fell in it (the shadow of a tall object, a dark or shiny surface, a dropout), which
  is not the same as bare table. Cells outside the work surface's bounds (a bin's walls) are fixture,
  not scene, and read 0. See :func:`HeightmapGrid.from_world_points` for how the points of a cell
  become its height.
- Rotation index ``k`` of ``R`` rotations means gripper yaw ``2*pi*k/R`` about world z, measured from
  world +x towards +y. For a **grasp** at yaw θ the fingers close along the axis (cos θ, sin θ): the
  jaws sit at ``p ± w/2 (cos θ, sin θ)`` and move towards each other. A grasp at k and at k + R/2 is the
  same grasp. For a **push** at yaw θ the fingertips move from ``p`` along (cos θ, sin θ).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import overload

import cv2
import numpy as np

from stablegrasp.config import HeightmapConfig, RewardConfig
from stablegrasp.errors import UserError


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a depth image: focal lengths and principal point in pixels."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float, vfov_deg: float) -> "Intrinsics":
        """Intrinsics of an ideal camera with the given fields of view (degrees)."""
        fx = width / (2.0 * np.tan(np.radians(hfov_deg) / 2.0))
        fy = height / (2.0 * np.tan(np.radians(vfov_deg) / 2.0))
        return cls(width, height, fx, fy, (width - 1) / 2.0, (height - 1) / 2.0)

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=float)


@functools.lru_cache(maxsize=8)
def _normalised_rays(intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel (H, W), float32: x/z and y/z of its ray in the camera frame."""
    u = (np.arange(intrinsics.width, dtype=np.float32) - intrinsics.cx) / intrinsics.fx
    v = (np.arange(intrinsics.height, dtype=np.float32) - intrinsics.cy) / intrinsics.fy
    return np.broadcast_to(u[None, :], (intrinsics.height, intrinsics.width)), \
        np.broadcast_to(v[:, None], (intrinsics.height, intrinsics.width))


def depth_to_world(depth: np.ndarray, intrinsics: Intrinsics, world_T_camera: np.ndarray,
                   region: tuple[slice, slice] | None = None,
                   within: tuple[tuple[float, float], tuple[float, float]] | None = None) -> np.ndarray:
    """World points (M, 3) float32 of the valid pixels of a depth image (or of its ``region``, a
    (rows, cols) rectangle), one per pixel, in row-major order; with ``within`` ((x_min, x_max),
    (y_min, y_max)), world metres, only those whose x and y lie within that box.

    ``depth``: (H, W) metres along the optical axis; 0, negative, NaN and inf mark invalid pixels.
    A pixel's world point is t + z R (x/z, y/z, 1). Its ray's x/z depends on the column alone and y/z
    on the row alone, so each world axis's ray component R_i (x/z, y/z, 1) is an outer sum of a row
    and a column vector: one pass over the frame per axis, not four (a 1280x720 frame spent most of
    its time there). The result is a transposed (3, M) array: each axis's M values lie together.
    With ``within``, x and y are found for every pixel and the rest of the work is done for the few
    that land in the box (a heightmap's box is a twentieth to a fifth of a real 1280x720 frame).
    """
    z = np.asarray(depth, dtype=np.float32)
    if z.shape != (intrinsics.height, intrinsics.width):
        raise ValueError(f"depth image is {z.shape}, intrinsics say {(intrinsics.height, intrinsics.width)}")
    region = region or (slice(None), slice(None))
    z = z[region]
    if z.size == 0:  # no valid pixel sees the box (an object's own pixels that lie beside it)
        return np.zeros((0, 3), np.float32)
    xn, yn = (r[region] for r in _normalised_rays(intrinsics))
    ray_x, ray_y = xn[0], yn[:, 0]  # per column, per row
    rotation = np.asarray(world_T_camera[:3, :3], dtype=np.float32)
    translation = np.asarray(world_T_camera[:3, 3], dtype=np.float32)

    def coordinate(axis: int, at: np.ndarray | tuple[np.ndarray, np.ndarray] | tuple[slice, slice],
                   depth_at: np.ndarray) -> np.ndarray:
        """World coordinate ``axis`` of the pixels ``at`` (a mask, every pixel, or a few pixels'
        rows and columns: their ray terms alone), of depths ``depth_at``."""
        r = rotation[axis]
        if isinstance(at, tuple) and isinstance(at[0], np.ndarray):
            rows, cols = at
            along = (r[0] * ray_x)[cols] + (r[1] * ray_y)[rows]
        else:
            along = ((r[0] * ray_x)[None, :] + (r[1] * ray_y)[:, None])[at]
        along += r[2]
        along *= depth_at
        along += translation[axis]
        return along

    with np.errstate(invalid="ignore"):
        keep = (z > 0) & (z < np.inf)  # valid: False for NaN
        for axis, (low, high) in enumerate(within or ()):
            seen = coordinate(axis, (slice(None), slice(None)), z)
            keep &= (seen >= low) & (seen <= high)
    at = nonzero_pixels(keep) if within else keep  # the few in the box by rows and columns
    zv = z[at]
    points = np.empty((3, len(zv)), np.float32)
    for axis in range(3):
        points[axis] = coordinate(axis, at, zv)
    return points.T


def nonzero_pixels(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of a mask's (H, W) non-zero pixels in row-major order, as ``np.nonzero`` gives
    them, in a twentieth of its time on a large image."""
    found = cv2.findNonZero(np.ascontiguousarray(mask).view(np.uint8))
    points = np.zeros((0, 2), np.int32) if found is None else found.reshape(-1, 2)
    return points[:, 1], points[:, 0]


def project_to_image(points_world: np.ndarray, intrinsics: Intrinsics,
                     world_T_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, v, z) of world points (K, 3): image column and row (pixel centres at integers) and depth
    along the optical axis, metres; u and v mean nothing where z <= 0 (behind the camera)."""
    camera_T_world = np.linalg.inv(world_T_camera)
    p = np.atleast_2d(points_world) @ camera_T_world[:3, :3].T + camera_T_world[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intrinsics.fx * p[:, 0] / p[:, 2] + intrinsics.cx
        v = intrinsics.fy * p[:, 1] / p[:, 2] + intrinsics.cy
    return u, v, p[:, 2]


def pixels_seeing(points_world: np.ndarray, intrinsics: Intrinsics, world_T_camera: np.ndarray,
                  margin_px: int = 2) -> tuple[slice, slice]:
    """The pixel rectangle (rows, cols) that sees every point of the convex hull of world points (K, 3),
    widened by ``margin_px``; the whole image when a point lies behind the camera."""
    u, v, z = project_to_image(points_world, intrinsics, world_T_camera)
    h, w = intrinsics.height, intrinsics.width
    if np.any(z <= 1e-6):
        return slice(0, h), slice(0, w)
    c0, c1 = max(0, int(np.floor(u.min())) - margin_px), min(w, int(np.ceil(u.max())) + 1 + margin_px)
    r0, r1 = max(0, int(np.floor(v.min())) - margin_px), min(h, int(np.ceil(v.max())) + 1 + margin_px)
    return slice(r0, max(r0, r1)), slice(c0, max(c0, c1))


@dataclass(frozen=True)
class SurfaceBounds:
    """The work surface's extent in world x, y (metres): what lies outside it, such as a bin's walls,
    is fixture, not scene, and stays out of the heightmap. Without it the action prior's "grasp the
    highest" picks the top of the bin wall (10 cm, above every tooth) and every such grasp is refused."""

    x: tuple[float, float]
    y: tuple[float, float]

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return (x >= self.x[0]) & (x <= self.x[1]) & (y >= self.y[0]) & (y <= self.y[1])


@dataclass(frozen=True)
class HeightmapGrid:
    """A square heightmap box of ``pixels x pixels`` cells centred on ``center`` (world x, y)."""

    config: HeightmapConfig
    center: tuple[float, float]

    @property
    def pixels(self) -> int:
        return self.config.pixels

    @property
    def resolution(self) -> float:
        return self.config.resolution_m

    @property
    def extent(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((x min, x max), (y min, y max)) of the box, world metres."""
        half = self.pixels * self.resolution / 2.0
        return (self.center[0] - half, self.center[0] + half), (self.center[1] - half, self.center[1] + half)

    def column(self, bottom_z: float, top_z: float) -> np.ndarray:
        """The 8 world corners (8, 3) of the box's column from height ``bottom_z`` to ``top_z`` (world z)."""
        (x0, x1), (y0, y1) = self.extent
        return np.array([(x, y, z) for x in (x0, x1) for y in (y0, y1) for z in (bottom_z, top_z)])

    def pixel_to_world(self, row: np.ndarray | int, col: np.ndarray | int) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) of the centre of cell (row, col)."""
        half = self.pixels / 2.0
        x = self.center[0] + (np.asarray(col) + 0.5 - half) * self.resolution
        y = self.center[1] + (np.asarray(row) + 0.5 - half) * self.resolution
        return x, y

    def cells_on(self, surface: SurfaceBounds) -> np.ndarray:
        """(N, N) bool: the cells whose centre lies on ``surface`` (the rest read 0 in a heightmap)."""
        return surface.contains(*self.pixel_to_world(*np.indices((self.pixels, self.pixels))))

    def world_to_pixel(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Cell (row, col) that world (x, y) falls in; may lie outside [0, pixels)."""
        half = self.pixels / 2.0
        col = np.floor((np.asarray(x) - self.center[0]) / self.resolution + half).astype(int)
        row = np.floor((np.asarray(y) - self.center[1]) / self.resolution + half).astype(int)
        return row, col

    def from_world_points(self, points: np.ndarray, surface_z: float, surface: SurfaceBounds | None = None) -> np.ndarray:
        """The heightmap (N, N) of world points (M, 3): the mean height above ``surface_z`` of the
        points in each cell, then a 3x3 median over known cells (:func:`median_known`); NaN where no
        point fell. Points outside ``surface`` (the work surface's extent, e.g. a bin's floor) are left
        out, and the cells whose centre lies outside it read 0.

        Why the mean and not the highest point: a depth camera's noise is symmetric, and the highest of
        the k returns in a cell sits about 1-2 standard deviations above the surface. With a
        1280x720 frame (10-20 returns per 2.5 mm cell) the L515 model's bare table then read above
        the 2 mm occupancy cut in 86% of its cells and its entropy crossed the suspension gate; the
        mean reads 0% and 0 nats (``scripts/state_noise.py``). The median then removes what a mean of
        one or two returns keeps: speckle and flying pixels at edges."""
        n = self.pixels
        row, col = self.world_to_pixel(points[:, 0], points[:, 1])
        keep = (row >= 0) & (row < n) & (col >= 0) & (col < n)
        if surface is not None:
            keep &= surface.contains(points[:, 0], points[:, 1])
        flat = row[keep] * n + col[keep]
        height = np.maximum(points[keep, 2] - surface_z, 0.0)
        count = np.bincount(flat, minlength=n * n)
        total = np.bincount(flat, weights=height, minlength=n * n)
        with np.errstate(invalid="ignore", divide="ignore"):
            heightmap = median_known((total / count).reshape(n, n))  # NaN where count is 0
        if surface is not None:
            heightmap[~self.cells_on(surface)] = 0.0
        return heightmap.astype(np.float32)


FILL_MIN_KNOWN = 5  # an unknown cell with at least this many known cells in its 3x3 window is filled


def median_known(heightmap: np.ndarray) -> np.ndarray:
    """3x3 median of the known (finite) cells around each cell (N, N). A known cell gets the median of
    the known cells of its window; an unknown one gets it too when at least FILL_MIN_KNOWN of its 9
    are known -- a hole between camera pixels, not a shadow, which stays NaN."""
    n = heightmap.shape[0]
    padded = np.pad(heightmap.astype(np.float64), 1, constant_values=np.nan)
    window = np.stack([padded[i:i + n, j:j + n] for i in range(3) for j in range(3)])  # (9, N, N)
    known = np.isfinite(window).sum(axis=0)
    ordered = np.sort(window, axis=0)  # NaN sorts last: the known values come first
    low = np.take_along_axis(ordered, np.maximum(known - 1, 0)[None] // 2, axis=0)[0]
    high = np.take_along_axis(ordered, known[None] // 2, axis=0)[0]
    median = (low + high) / 2.0
    keep = np.isfinite(heightmap) | (known >= FILL_MIN_KNOWN)
    return np.where(keep & (known > 0), median, np.nan)


def height_at(heightmap: np.ndarray, row: int, col: int) -> float:
    """The height (metres) of cell (row, col); for an unknown cell the highest known height of the
    heightmap (0 if none is known): whoever moves there then stops above whatever it could not see."""
    height = float(heightmap[row, col])
    if np.isfinite(height):
        return height
    known = np.asarray(heightmap)[np.isfinite(heightmap)]
    return float(known.max()) if known.size else 0.0


DEPTH_SCALE_TOLERANCE = 4.0  # the median valid depth may lie this factor either side of the expected
DEPTH_CHECK_STRIDE = 7  # the median of every 7th valid pixel: a frame's median in a fraction of the time


def check_depth_units(depth: np.ndarray, expected_m: float) -> None:
    """UserError unless ``depth`` looks like metres from a camera about ``expected_m`` above the
    surface: some pixel valid, and the median valid depth within a factor DEPTH_SCALE_TOLERANCE of
    ``expected_m``. Depth in millimetres read as metres would otherwise put every point 0.4 km below
    the table and give an all-zero heightmap without a word."""
    z = np.asarray(depth, dtype=np.float32).ravel()
    with np.errstate(invalid="ignore"):
        valid = z[(z > 0) & (z < np.inf)]
    valid = valid[::DEPTH_CHECK_STRIDE] if valid.size >= DEPTH_CHECK_STRIDE else valid  # a median needs no more
    if not valid.size:
        raise UserError("the depth image has no valid pixel (all zero, NaN or infinite): is the depth stream on "
                        "and the lens uncovered?")
    median = float(np.median(valid))
    ratio = median / expected_m
    if not 1 / DEPTH_SCALE_TOLERANCE <= ratio <= DEPTH_SCALE_TOLERANCE:
        hint = ""
        if 250 <= ratio <= 4000:
            hint = ": it looks like millimetres; give metres (raw depth times the sensor's depth scale)"
        raise UserError(f"the depth image's median is {median:.4g} where about {expected_m:.3g} m is expected{hint}")


BOX_FILTER_FRACTION = 0.5  # the box's footprint under this fraction of the pixels read: filter by x, y first


def _pixel_count(region: tuple[slice, slice]) -> int:
    rows, cols = region
    return (rows.stop - rows.start) * (cols.stop - cols.start)


def _overlap(a: slice, b: slice) -> slice:
    start = max(a.start, b.start)
    return slice(start, max(start, min(a.stop, b.stop)))


def _valid_box(depth: np.ndarray) -> tuple[tuple[slice, slice], tuple[float, float]]:
    """The smallest pixel rectangle (rows, cols) holding every valid pixel of a depth image (the
    simulated wrist camera casts only the rays that can reach the heightmap: 6-35% of its frame), and
    the nearest and farthest valid depth (metres; (0, 0) when none is valid)."""
    depth = np.asarray(depth, dtype=np.float32)
    with np.errstate(invalid="ignore"):
        valid = (depth > 0) & (depth < np.inf)
    rows, cols = np.flatnonzero(valid.any(axis=1)), np.flatnonzero(valid.any(axis=0))
    if not len(rows):
        return (slice(0, 0), slice(0, 0)), (0.0, 0.0)
    near, far, _, _ = cv2.minMaxLoc(depth, valid.view(np.uint8))
    return (slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1)), (near, far)


def column_between_depths(grid: HeightmapGrid, world_T_camera: np.ndarray, near_m: float,
                          far_m: float) -> np.ndarray | None:
    """The 8 world corners (8, 3) of the part of the box's column, unbounded in height, that lies
    between depths ``near_m`` and ``far_m`` (metres along the optical axis): every point that a pixel
    with a depth in that range can put in the box. None when the optical axis is (nearly) horizontal
    and the column crosses every depth."""
    axis, origin = world_T_camera[:3, 2], world_T_camera[:3, 3]
    if abs(axis[2]) < 1e-6:
        return None
    (x0, x1), (y0, y1) = grid.extent
    corners = np.array([(x, y) for x in (x0, x1) for y in (y0, y1)])
    lateral = (corners - origin[:2]) @ axis[:2]  # depth of each vertical edge's point at the camera's height
    heights = origin[2] + (np.array([near_m, far_m])[None, :] - lateral[:, None]) / axis[2]  # (4, 2)
    return np.column_stack([np.repeat(corners, 2, axis=0), heights.ravel()])


def pixels_to_read(depth: np.ndarray, intrinsics: Intrinsics, world_T_camera: np.ndarray, grid: HeightmapGrid,
                   surface_z: float = 0.0, max_height_m: float | None = None) -> tuple[slice, slice]:
    """The pixel rectangle (rows, cols) of a depth image that holds every valid pixel whose point
    lands in the box: within the rectangle of valid pixels, the pixels that can see the part of the
    box's column between the frame's nearest and farthest valid depth and, with ``max_height_m``,
    below that height above the surface (:func:`heightmap_from_depth`)."""
    (rows, cols), (near, far) = _valid_box(depth)
    seen = [column_between_depths(grid, world_T_camera, near, far)]
    if max_height_m is not None:
        seen.append(grid.column(surface_z, surface_z + max_height_m))
    for corners in seen:
        if corners is not None:
            column_rows, column_cols = pixels_seeing(corners, intrinsics, world_T_camera)
            rows, cols = _overlap(rows, column_rows), _overlap(cols, column_cols)
    return rows, cols


def heightmap_from_depth(
    depth: np.ndarray,
    intrinsics: Intrinsics,
    world_T_camera: np.ndarray,
    grid: HeightmapGrid,
    surface_z: float = 0.0,
    surface: SurfaceBounds | None = None,
    max_height_m: float | None = None,
) -> np.ndarray:
    """The target-centred heightmap of one depth image (the conventions of the module docstring).

    ``max_height_m``: no valid return lies higher than this above the surface -- for a camera looking
    straight down, its height above the surface less its minimum range. Then only the pixels that can
    see the box's column up to that height are back-projected (a real 1280x720 frame: a fifth to a
    half of it); a return above it, were there one, would leave its cells unknown, never wrong.
    Either way only the pixels :func:`pixels_to_read` gives are read: those that can see the box's
    column between the frame's nearest and farthest valid depth, within the rectangle of valid
    pixels. Where the box's footprint is a small part of them, :func:`depth_to_world` filters by x
    and y first. The heightmap is the same as from every valid pixel's point, to the bit.
    """
    depth = np.asarray(depth, dtype=np.float32)  # once: both readers below work in float32
    region = pixels_to_read(depth, intrinsics, world_T_camera, grid, surface_z, max_height_m)
    within = None
    if _pixel_count(pixels_seeing(grid.column(surface_z, surface_z), intrinsics, world_T_camera)) \
            < BOX_FILTER_FRACTION * _pixel_count(region):
        # The box is a small part of the pixels to read (a real camera's whole frame): only the points
        # within a cell of it are made; from_world_points then finds each one's cell.
        (x0, x1), (y0, y1) = grid.extent
        margin = grid.resolution
        within = ((x0 - margin, x1 + margin), (y0 - margin, y1 + margin))
    points = depth_to_world(depth, intrinsics, world_T_camera, region, within)
    return grid.from_world_points(points, surface_z, surface)


def heightmap_changed(before: np.ndarray, after: np.ndarray, cfg: RewardConfig) -> bool:
    """VPG's change detector: more than ``cfg.change_min_pixels`` cells, known in both, moved more
    than ``cfg.change_threshold_m`` (the push reward of VPG, and "this action changed nothing")."""
    before, after = np.asarray(before, dtype=float), np.asarray(after, dtype=float)
    with np.errstate(invalid="ignore"):
        moved = np.abs(after - before) > cfg.change_threshold_m  # False where either is NaN
    return int(moved.sum()) > cfg.change_min_pixels


@overload
def yaw_of_rotation(k: int, rotations: int) -> float: ...
@overload
def yaw_of_rotation(k: np.ndarray, rotations: int) -> np.ndarray: ...
def yaw_of_rotation(k: int | np.ndarray, rotations: int) -> np.ndarray | float:
    """Gripper yaw (radians, about world z from +x) of rotation index k."""
    return 2.0 * np.pi * np.asarray(k) / rotations


def rotation_of_yaw(yaw: float, rotations: int) -> int:
    """The rotation index nearest to a yaw (radians)."""
    return int(np.round(yaw / (2.0 * np.pi) * rotations)) % rotations
