"""The heightmap module's conventions, tested both ways against plain geometry."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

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
    assert np.isfinite(hm).sum() == 1  # every other cell saw nothing: unknown, not table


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
    intr = Intrinsics.from_fov(320, 240, 70.0, 55.0)
    depth = np.full((240, 320), 0.40)
    depth[:50] = np.nan
    depth[50:100] = 0.0
    hm = heightmap_from_depth(depth, intr, looking_down(0.45), GRID)
    known = np.isfinite(hm)
    assert hm[known] == pytest.approx(0.05, abs=1e-5)
    # The cells that only the invalid pixels saw are unknown, not 0 (bare table).
    assert (~known).all(axis=1).sum() > 10 and known.all(axis=1).sum() > 10


def test_a_frame_whose_valid_pixels_miss_the_box_leaves_every_cell_unknown():
    intr = Intrinsics.from_fov(320, 240, 70.0, 55.0)
    beside = np.zeros((240, 320))
    beside[:3, :3] = 0.40  # valid, but their points lie outside the box
    for depth in (beside, np.zeros((240, 320))):
        assert np.isnan(heightmap_from_depth(depth, intr, looking_down(0.45), GRID)).all()


def test_points_beyond_the_surface_bounds_are_left_out():
    grid = HeightmapGrid(HeightmapConfig(size_m=0.1, resolution_m=0.01), (0.0, 0.0))
    points = np.array([[0.01, 0.01, 0.02], [0.04, 0.0, 0.09]])  # an object, and a wall's top
    full = grid.from_world_points(points, 0.0)
    bounded = grid.from_world_points(points, 0.0, SurfaceBounds((-0.03, 0.03), (-0.03, 0.03)))
    assert np.nanmax(full) == pytest.approx(0.09) and np.nanmax(bounded) == pytest.approx(0.02)
    assert np.nansum(bounded > 0) == 1
    x, y = grid.pixel_to_world(*np.meshgrid(np.arange(10), np.arange(10), indexing="ij"))
    outside = ~SurfaceBounds((-0.03, 0.03), (-0.03, 0.03)).contains(x, y)
    assert (bounded[outside] == 0).all()  # fixture: known, and not scene


def test_a_cell_reads_the_mean_of_its_points_and_a_lone_spike_is_filtered():
    grid = HeightmapGrid(HeightmapConfig(size_m=0.05, resolution_m=0.01), (0.0, 0.0))
    centres = np.stack(np.meshgrid((np.arange(5) - 2) * 0.01, (np.arange(5) - 2) * 0.01, indexing="xy"), -1).reshape(-1, 2)
    rng = np.random.default_rng(0)
    # 50 points per cell of a table seen with 1.5 mm noise: the highest of them sits 3-4 mm up.
    points = np.concatenate([np.column_stack([np.repeat(centres, 50, 0), rng.normal(0, 0.0015, 25 * 50)])])
    hm = grid.from_world_points(points, 0.0)
    assert np.abs(hm).max() < 0.001
    spike = np.concatenate([points, [[0.0, 0.0, 0.03]] * 200])  # one cell of flying pixels
    assert grid.from_world_points(spike, 0.0)[2, 2] < 0.002


def test_a_hole_between_camera_pixels_is_filled_and_a_shadow_stays_unknown():
    grid = HeightmapGrid(HeightmapConfig(size_m=0.08, resolution_m=0.01), (0.0, 0.0))
    rows, cols = np.meshgrid(np.arange(8), np.arange(8), indexing="ij")
    seen = np.ones((8, 8), bool)
    seen[2, 2] = False  # a hole
    seen[4:8, 4:8] = False  # a shadow
    x, y = grid.pixel_to_world(rows[seen], cols[seen])
    hm = grid.from_world_points(np.column_stack([x, y, np.full(x.shape, 0.02)]), 0.0)
    assert hm[2, 2] == pytest.approx(0.02)
    assert np.isnan(hm[5:8, 5:8]).all() and np.isfinite(hm[:4]).all()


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


def test_entropy_and_change_leave_unknown_cells_out():
    cfg = EntropyConfig(bins=32, max_height_m=0.1)
    one = np.zeros((80, 80), np.float32)
    one[30:50, 30:50] = 0.04
    shadowed = one.copy()
    shadowed[60:, :] = np.nan  # read as table, a shadow would lower the share of the object
    p = 400 / (6400 - 20 * 80)
    assert heightmap_entropy(shadowed, cfg) == pytest.approx(-(p * np.log(p) + (1 - p) * np.log(1 - p)))
    assert heightmap_entropy(np.full((8, 8), np.nan), cfg) == 0.0
    from stablegrasp.config import RewardConfig
    from stablegrasp.geometry.heightmap import heightmap_changed

    assert not heightmap_changed(one, shadowed, RewardConfig())  # only what was seen in both counts
    moved = shadowed.copy()
    moved[30:50, 30:50] = 0.0
    assert heightmap_changed(one, moved, RewardConfig())


def test_proposed_threshold_sits_just_below_the_least_cluttered_scene():
    from stablegrasp.cli.calibrate_entropy import propose_threshold

    threshold, accuracy = propose_threshold(np.array([0.1, 0.2, 0.3]), np.array([0.9, 1.0, 1.2]))
    assert accuracy == 1.0 and 0.85 < threshold < 0.9
    # Overlapping distributions: among the best separations, the one nearest the clutter.
    threshold, accuracy = propose_threshold(np.array([0.1, 0.5, 0.95]), np.array([0.9, 1.0, 1.2]))
    assert accuracy == pytest.approx(5 / 6) and 0.95 < threshold < 1.0


def test_depth_in_the_wrong_unit_or_empty_is_refused_with_one_line():
    from stablegrasp.errors import UserError
    from stablegrasp.geometry.heightmap import check_depth_units

    metres = np.full((48, 64), 0.45, np.float32)
    metres[:5] = 0.0  # some invalid pixels are normal
    check_depth_units(metres, 0.45)
    with pytest.raises(UserError, match="looks like millimetres"):
        check_depth_units(metres * 1000, 0.45)
    with pytest.raises(UserError, match="median is 45 where about 0.45 m"):
        check_depth_units(metres * 100, 0.45)
    for empty in (np.zeros((4, 4)), np.full((4, 4), np.nan)):
        with pytest.raises(UserError, match="no valid pixel"):
            check_depth_units(empty, 0.45)


def test_a_frame_cropped_to_the_box_column_gives_the_same_heightmap():
    intr = Intrinsics.from_fov(640, 360, 70.0, 55.0)
    cam = looking_down(0.45)
    depth = render_box_depth(intr, cam, np.array([0.06, -0.08, 0.0]), np.array([0.14, -0.04, 0.05]))
    depth[::7, ::5] = 0.0  # dropouts
    grid = HeightmapGrid(HeightmapConfig(size_m=0.12, resolution_m=0.002), center=(0.1, -0.05))
    whole = heightmap_from_depth(depth, intr, cam, grid)
    cropped = heightmap_from_depth(depth, intr, cam, grid, max_height_m=0.45 - 0.25)
    assert np.array_equal(whole, cropped, equal_nan=True) and np.nanmax(whole) == pytest.approx(0.05, abs=1e-4)


def test_the_box_filter_keeps_every_point_of_every_cell_in_their_order():
    """heightmap_from_depth back-projects only the pixels whose x, y land near the box: its heightmap
    must be that of every valid pixel's point, to the bit (a cell's mean sums in point order), for a
    tilted camera, dropouts and NaN."""
    from stablegrasp.geometry.heightmap import depth_to_world

    intr = Intrinsics.from_fov(640, 360, 70.0, 55.0)
    cam = looking_down(0.45)
    a = 0.3
    cam[:3, :3] = cam[:3, :3] @ np.array([[1.0, 0.0, 0.0], [0.0, np.cos(a), -np.sin(a)], [0.0, np.sin(a), np.cos(a)]])
    depth = render_box_depth(intr, cam, np.array([0.06, -0.08, 0.0]), np.array([0.14, -0.04, 0.05]))
    depth += np.random.default_rng(0).normal(0.0, 0.0013, depth.shape)
    depth[::7, ::5] = 0.0
    depth[40, 10:300] = np.nan
    grid = HeightmapGrid(HeightmapConfig(size_m=0.12, resolution_m=0.002), center=(0.1, -0.05))
    every = grid.from_world_points(depth_to_world(depth, intr, cam), 0.0)
    boxed = heightmap_from_depth(depth, intr, cam, grid)
    assert np.isfinite(every).sum() > 0.9 * every.size
    assert np.array_equal(every, boxed, equal_nan=True)
    assert len(depth_to_world(depth, intr, cam, within=((0.0, 0.05), (-1.0, 1.0)))) < 0.5 * np.isfinite(depth).sum()


@settings(max_examples=40, deadline=None, derandomize=True)
@given(tilt=st.floats(-0.6, 0.6), yaw=st.floats(-np.pi, np.pi), shift=st.floats(-0.15, 0.15),
       near=st.floats(0.05, 0.4), far=st.floats(0.5, 3.0))
def test_the_pixels_read_hold_every_pixel_whose_point_lands_in_the_box(tilt, yaw, shift, near, far):
    """pixels_to_read culls by the frame's depth range: for a tilted, turned camera with returns from
    near the lens to beyond the table, every valid pixel whose point lands in the box lies inside it."""
    from stablegrasp.geometry.heightmap import depth_to_world, pixels_to_read

    intr = Intrinsics.from_fov(160, 120, 70.0, 55.0)
    cam = looking_down(0.45, x=0.1 + shift)
    c, s = np.cos(yaw), np.sin(yaw)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.array(
        [[1.0, 0.0, 0.0], [0.0, np.cos(tilt), -np.sin(tilt)], [0.0, np.sin(tilt), np.cos(tilt)]])
    cam[:3, :3] = turn @ cam[:3, :3]
    depth = np.random.default_rng(0).uniform(near, far, (intr.height, intr.width))
    depth[::9, ::4] = np.nan
    grid = HeightmapGrid(HeightmapConfig(size_m=0.12, resolution_m=0.002), center=(0.1, -0.05))
    rows, cols = pixels_to_read(depth, intr, cam, grid)
    (x0, x1), (y0, y1) = grid.extent
    inside = np.zeros(depth.shape, bool)
    inside[rows, cols] = True
    points = depth_to_world(depth, intr, cam)  # row-major over the valid pixels
    lands = (points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= y0) & (points[:, 1] <= y1)
    assert np.all(inside[np.isfinite(depth)][lands])
    every = grid.from_world_points(points, 0.0)
    assert np.array_equal(every, heightmap_from_depth(depth, intr, cam, grid), equal_nan=True)


def test_bench_heightmap_times_a_real_frame_whole_and_cropped(tmp_path):
    import json

    from stablegrasp.cli.main import main

    out = tmp_path / "hm.json"
    assert main(["bench", "heightmap", "--objects", "teeth", "--repeats", "1", "--json", str(out)]) == 0
    figures = json.loads(out.read_text())
    assert figures["frame"] == [1280, 720]
    assert all(figures[f"{name}_ms"] > 0 for name in ("whole_frame", "whole_frame_near_return", "column"))
