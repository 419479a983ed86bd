"""The heightmap module's conventions, tested both ways against plain geometry."""

import numpy as np
import pytest

from stablegrasp.config import EntropyConfig, HeightmapConfig
from stablegrasp.geometry.entropy import heightmap_entropy
from stablegrasp.geometry.heightmap import (
    SurfaceBounds,
    HeightmapGrid,
    Intrinsics,
    heightmap_from_depth,
    rotation_of_yaw,
    yaw_of_rotation,
)

GRID = HeightmapGrid(HeightmapConfig(size_m=0.32, resolution_m=0.004), center=(0.1, -0.05))


def looking_down(height: float, x: float = 0.1, y: float = -0.05) -> np.ndarray:
    """world_T_camera of a camera above (x, y) looking straight down (OpenCV axes: x right, y down)."""
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])  # camera z (optical axis) points to world -z
    pose[:3, 3] = (x, y, height)
    return pose


def render_box_depth(intr: Intrinsics, cam: np.ndarray, lo: np.ndarray, hi: np.ndarray, table_z=0.0):
    """Exact depth of a downward camera seeing an axis-aligned box [lo, hi] on a table (ray casting)."""
    u, v = np.meshgrid(np.arange(intr.width), np.arange(intr.height))
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u, float)], -1)
    dirs = rays @ cam[:3, :3].T
    origin = cam[:3, 3]
    t_top = (hi[2] - origin[2]) / dirs[..., 2]
    hit = origin[:2] + t_top[..., None] * dirs[..., :2]
    on_top = np.all((hit >= lo[:2]) & (hit <= hi[:2]), axis=-1)
    t_table = (table_z - origin[2]) / dirs[..., 2]
    return np.where(on_top, t_top, t_table)  # depth along the optical axis: rays have z = 1


def test_pixel_world_round_trip_and_marker():
    rows, cols = np.meshgrid(np.arange(GRID.pixels), np.arange(GRID.pixels), indexing="ij")
    x, y = GRID.pixel_to_world(rows, cols)
    r2, c2 = GRID.world_to_pixel(x, y)
    assert np.array_equal(r2, rows) and np.array_equal(c2, cols)
    # +x is +column, +y is +row: a marker 10 cells right and 3 down of the centre
    hm = GRID.from_world_points(np.array([[0.1 + 10.5 * 0.004, -0.05 + 3.5 * 0.004, 0.03]]), 0.0)
    assert hm[GRID.pixels // 2 + 3, GRID.pixels // 2 + 10] == pytest.approx(0.03)
    assert np.count_nonzero(hm) == 1


def test_box_height_and_footprint_from_depth():
    intr = Intrinsics.from_fov(320, 240, 70.0, 55.0)
    cam = looking_down(0.45)
    lo, hi = np.array([0.06, -0.08, 0.0]), np.array([0.14, -0.04, 0.05])
    depth = render_box_depth(intr, cam, lo, hi)
    hm = heightmap_from_depth(depth, intr, cam, GRID, surface_z=0.0)
    box = hm > 0.025
    assert abs(np.median(hm[box]) - 0.05) < 0.002
    rows, cols = np.nonzero(box)
    (r_lo, r_hi), (c_lo, c_hi) = GRID.world_to_pixel(np.array([lo[0], hi[0]]), np.array([lo[1], hi[1]]))
    assert abs(cols.min() - c_lo) <= 1 and abs(cols.max() - c_hi) <= 1
    assert abs(rows.min() - r_lo) <= 1 and abs(rows.max() - r_hi) <= 1


def test_invalid_depth_pixels_are_ignored():
    intr = Intrinsics.from_fov(64, 48, 70.0, 55.0)
    depth = np.full((48, 64), 0.40)
    depth[:10] = np.nan
    depth[10:20] = 0.0
    hm = heightmap_from_depth(depth, intr, looking_down(0.45), GRID)
    assert np.nanmax(hm) == pytest.approx(0.05, abs=1e-5)
    assert np.isfinite(hm).all()


def test_points_beyond_the_surface_bounds_are_left_out():
    grid = HeightmapGrid(HeightmapConfig(size_m=0.1, resolution_m=0.01), (0.0, 0.0))
    points = np.array([[0.01, 0.01, 0.02], [0.04, 0.0, 0.09]])  # an object, and a wall's top
    full = grid.from_world_points(points, 0.0)
    bounded = grid.from_world_points(points, 0.0, SurfaceBounds((-0.03, 0.03), (-0.03, 0.03)))
    assert full.max() == pytest.approx(0.09) and bounded.max() == pytest.approx(0.02)
    assert np.count_nonzero(bounded) == 1


def test_rotation_index_and_yaw():
    assert yaw_of_rotation(4, 16) == pytest.approx(np.pi / 2)
    for k in range(16):
        assert rotation_of_yaw(float(yaw_of_rotation(k, 16)), 16) == k
    assert rotation_of_yaw(-np.pi / 8, 16) == 15


def test_entropy_grows_with_clutter():
    cfg = EntropyConfig(bins=32, max_height_m=0.1)
    empty = np.zeros((80, 80), np.float32)
    one = empty.copy()
    one[30:50, 30:50] = 0.04
    many = one.copy()
    many[5:20, 5:25] = 0.02
    many[60:75, 50:70] = 0.07
    assert heightmap_entropy(empty, cfg) == 0.0
    assert heightmap_entropy(empty, cfg) < heightmap_entropy(one, cfg) < heightmap_entropy(many, cfg)
    p = 400 / 6400
    assert heightmap_entropy(one, cfg) == pytest.approx(-(p * np.log(p) + (1 - p) * np.log(1 - p)))


def test_proposed_threshold_sits_just_below_the_least_cluttered_scene():
    from stablegrasp.cli.calibrate_entropy import propose_threshold

    threshold, accuracy = propose_threshold(np.array([0.1, 0.2, 0.3]), np.array([0.9, 1.0, 1.2]))
    assert accuracy == 1.0 and 0.85 < threshold < 0.9
    # Overlapping distributions: among the best separations, the one nearest the clutter.
    threshold, accuracy = propose_threshold(np.array([0.1, 0.5, 0.95]), np.array([0.9, 1.0, 1.2]))
    assert accuracy == pytest.approx(5 / 6) and 0.95 < threshold < 1.0
