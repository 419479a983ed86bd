"""The simulated cell's geometry: the wrist depth camera and heightmap against boxes of known size.

Each test builds a SimCell with hand-made box objects (trimesh) at known poses, so the expected
heightmap follows from geometry alone.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from stablegrasp.config import load_config
from stablegrasp.geometry.heightmap import HeightmapGrid
from stablegrasp.world.objects.model import Mesh, ObjectModel, Placement, Scene
from stablegrasp.world.sim import SimCell

def box_model(extents, name="box", mass=0.1) -> ObjectModel:
    mesh = trimesh.creation.box(extents=extents)
    part = Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    return ObjectModel(name, (part,), part, (0.8, 0.3, 0.3, 1.0), mass)


def yaw_quat(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def box_scene(objects, settle=False) -> Scene:
    """objects: (extents, x, y, yaw) per box, each resting on the surface z = 0."""
    placements = tuple(
        Placement(i, box_model(ext), np.array([x, y, ext[2] / 2]), yaw_quat(yaw))
        for i, (ext, x, y, yaw) in enumerate(objects)
    )
    return Scene("suspension", placements, target_id=0, settle=settle)


@pytest.fixture(scope="module")
def cell() -> SimCell:
    return SimCell(load_config("suspension"))


@pytest.mark.parametrize("center", [(0.0, 0.0), (0.12, -0.15)])
def test_box_appears_with_its_height_and_footprint(cell: SimCell, center) -> None:
    size = (0.06, 0.10, 0.04)
    x, y = center[0] + 0.022, center[1] - 0.031
    cell.load_scene(box_scene([(size, x, y, 0.0)]))
    heightmap, depth, world_T_camera = cell.capture_heightmap(center)

    grid = HeightmapGrid(cell.cfg.heightmap, center)
    rows, cols = np.indices(heightmap.shape)
    cx, cy = grid.pixel_to_world(rows, cols)
    inside = (np.abs(cx - x) < size[0] / 2) & (np.abs(cy - y) < size[1] / 2)
    seen = heightmap > size[2] / 2

    assert np.median(heightmap[inside & seen]) == pytest.approx(size[2], abs=0.002)
    expected_r, expected_c = np.nonzero(inside)
    seen_r, seen_c = np.nonzero(seen)
    for got, want in ((seen_r, expected_r), (seen_c, expected_c)):
        assert abs(got.min() - want.min()) <= 1 and abs(got.max() - want.max()) <= 1
    assert np.count_nonzero(seen & ~inside) <= 2 * (inside.sum(axis=0) > 0).sum()  # at most a rim
    # The camera looked straight down from the capture height above the centre.
    assert world_T_camera[2, 2] == pytest.approx(-1.0, abs=1e-6)
    assert world_T_camera[:2, 3] == pytest.approx(center, abs=1e-6)
    assert world_T_camera[2, 3] == pytest.approx(cell.cfg.camera.capture_height_m, abs=1e-6)
    assert depth.shape == (cell.cfg.camera.height, cell.cfg.camera.width)


def test_ground_truth_and_removal(cell: SimCell) -> None:
    cell.load_scene(box_scene([((0.04, 0.04, 0.04), 0.05, 0.05, 0.3), ((0.03, 0.03, 0.03), -0.05, 0.0, 0.0)]))
    states = cell.objects()
    assert [s.id for s in states] == [0, 1]
    assert cell.object_xy(0) == pytest.approx((0.05, 0.05), abs=1e-6)
    cell.remove_object(0)
    assert [s.id for s in cell.objects()] == [1]
    heightmap, _, _ = cell.capture_heightmap((0.05, 0.05))
    grid = HeightmapGrid(cell.cfg.heightmap, (0.05, 0.05))
    r, c = grid.world_to_pixel(0.05, 0.05)
    assert heightmap[r, c] < 1e-4  # gone from the depth image too: only the table there


def test_settled_scene_rests_on_the_table(cell: SimCell) -> None:
    cell.load_scene(box_scene([((0.05, 0.05, 0.05), 0.0, 0.0, 0.0)], settle=True))
    assert cell.objects()[0].pose[2, 3] == pytest.approx(0.025, abs=0.001)


def test_bin_floor_is_the_surface() -> None:
    cell = SimCell(load_config("teeth"))
    assert cell.surface_z > 0.0
    heightmap, _, _ = cell.capture_heightmap((0.0, 0.0))
    assert np.abs(heightmap).max() < 0.002  # an empty bin: its floor is height 0
    beside_a_wall, _, _ = cell.capture_heightmap((0.09, -0.09))  # the box reaches over two walls
    assert np.abs(beside_a_wall).max() < 0.002  # walls are fixture, not scene


def test_side_camera_sees_the_work_surface(cell: SimCell) -> None:
    cell.load_scene(box_scene([((0.05, 0.05, 0.05), 0.0, 0.0, 0.0)]))
    image = cell.render_side(320, 240)
    assert image.shape == (240, 320, 3) and image.dtype == np.uint8
    intrinsics, world_T_camera = cell.side_camera
    # The corners of the square where scenes lie (centres within 0.19 m) project inside the image.
    for x in (-0.25, 0.25):
        for y in (-0.25, 0.25):
            p = np.linalg.inv(world_T_camera) @ np.array([x, y, 0.0, 1.0])
            assert p[2] > 0
            u = intrinsics.fx * p[0] / p[2] + intrinsics.cx
            v = intrinsics.fy * p[1] / p[2] + intrinsics.cy
            assert 0 <= u < intrinsics.width and 0 <= v < intrinsics.height
    # The box (red) is where the side camera's pose says it is.
    p = np.linalg.inv(world_T_camera) @ np.array([0.0, 0.0, 0.05, 1.0])
    u = int(round((intrinsics.fx * p[0] / p[2] + intrinsics.cx) / 2))
    v = int(round((intrinsics.fy * p[1] / p[2] + intrinsics.cy) / 2))
    r, g, b = image[v, u].astype(int)
    assert r > g + 40 and r > b + 40


def test_a_capture_casts_only_the_rays_that_reach_the_heightmap(cell: SimCell) -> None:
    """The heightmap of a capture is the one the whole depth image gives, from a fraction of its rays;
    a tall box beside the heightmap's edge widens the cast rectangle."""
    from stablegrasp.geometry.heightmap import heightmap_from_depth

    scene = box_scene([((0.04, 0.04, 0.03), 0.0, 0.0, 0.3), ((0.03, 0.03, 0.12), 0.09, 0.0, 0.0),
                       ((0.05, 0.02, 0.02), -0.05, 0.06, 1.0)])
    cell.load_scene(scene)
    heightmap, depth, pose = cell.capture_heightmap((0.0, 0.0))
    full = cell.camera.capture()
    grid = HeightmapGrid(cell.cfg.heightmap, (0.0, 0.0))
    whole = heightmap_from_depth(full, cell.camera.intrinsics, pose, grid, cell.surface_z, cell.surface_bounds)
    assert np.array_equal(heightmap, whole, equal_nan=True) and np.nanmax(heightmap) > 0.1  # the tall box reaches in over the edge
    cast = depth > 0
    assert 0.1 < cast.mean() < 0.8 and np.all(full[cast] == depth[cast])


def test_straight_tool_lines_stay_within_two_tenths_of_a_millimetre(cell: SimCell) -> None:
    from stablegrasp.world.primitives import top_down_pose

    kin, rng, checked = cell.arm.kin, np.random.default_rng(0), 0
    for _ in range(40):
        x, y, z, yaw = *rng.uniform(-0.15, 0.15, 2), rng.uniform(0.0, 0.2), rng.uniform(-np.pi, np.pi)
        start = kin.ik(top_down_pose(x, y, z + 0.2, yaw), cell.home)
        end = top_down_pose(x + rng.uniform(-0.1, 0.1), y + rng.uniform(-0.1, 0.1), z, yaw + rng.uniform(-0.3, 0.3))
        path = None if start is None else kin.linear_path(start, end)
        if path is None or isinstance(path, str):
            continue
        p0, p1 = kin.fk(start)[:3, 3], end[:3, 3]
        axis = (p1 - p0) / np.linalg.norm(p1 - p0)
        for q in path:
            off = kin.fk(q)[:3, 3] - p0
            assert np.linalg.norm(off - off @ axis * axis) < 2e-4
        assert np.abs(kin.fk(path[-1]) - end).max() < 1e-6
        checked += 1
    assert checked > 20


def test_a_cell_without_robot_visuals_has_the_same_robot_dynamics() -> None:
    from stablegrasp.world.cell_index import compile_cell

    cfg = load_config("suspension")
    full, _ = compile_cell(cfg, ())
    bare, _ = compile_cell(cfg, (), robot_visuals=False)
    assert bare.nmeshface < full.nmeshface / 2
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "dof_armature", "jnt_range"):
        assert np.array_equal(getattr(full, field), getattr(bare, field)), field


@pytest.mark.parametrize("xy", [(-0.135, 0.174), (-0.2, 0.125)])
def test_a_grasp_from_the_view_pose_keeps_the_forearm_off_the_table(cell: SimCell, xy) -> None:
    """The capture's arm pose is the one the primitives start from. The IK solution nearest home lies
    on the other shoulder branch here, from which the descent put the forearm into the table."""
    from stablegrasp.world.primitives import top_down_pose

    above = top_down_pose(*xy, cell.surface_z + 0.2, 1.0)
    bottom = top_down_pose(*xy, cell.surface_z + 0.01, 1.0)
    world_T_tcp = top_down_pose(*xy, cell.surface_z + cell.cfg.camera.capture_height_m, 0.0) @ cell._camera_T_tcp
    try:
        cell.arm.teleport(cell.arm.kin.ik(world_T_tcp, cell.home))  # what 0.5.0 chose
        assert "hit the table" in (cell.arm.check_linear([above, bottom, above]) or "")
        cell.arm.teleport(cell.view_joints(xy))
        assert cell.arm.check_linear([above, bottom, above]) is None
    finally:
        cell.arm.teleport(cell.home)


def test_object_cells_are_where_that_object_is_the_top_surface(cell: SimCell) -> None:
    """A block laid on the target hides the cells it covers: those are the cover's, not the target's."""
    target, cover = (0.06, 0.06, 0.02), (0.03, 0.03, 0.02)
    placements = (Placement(0, box_model(target), np.array([0.0, 0.0, 0.01]), yaw_quat(0.0)),
                  Placement(1, box_model(cover), np.array([0.015, 0.0, 0.03]), yaw_quat(0.0)))
    cell.load_scene(Scene("suspension", placements, target_id=0, settle=False))
    heightmap, _, _, target_cells = cell.capture_object_cells((0.0, 0.0), 0)
    _, _, _, cover_cells = cell.capture_object_cells((0.0, 0.0), 1)
    assert cell.capture_object_cells((0.0, 0.0), None)[3] is None
    assert not cell.capture_object_cells((0.2, 0.2), 0)[3].any()  # out of the view: seen nowhere
    x, y = HeightmapGrid(cell.cfg.heightmap, (0.0, 0.0)).pixel_to_world(*np.indices(heightmap.shape))
    margin = 0.004  # a cell and a bit: the edges' cells mix two surfaces
    in_target = (np.abs(x) < target[0] / 2 - margin) & (np.abs(y) < target[1] / 2 - margin)
    in_cover = (np.abs(x - 0.015) < cover[0] / 2 - margin) & (np.abs(y) < cover[1] / 2 - margin)
    near_cover = (np.abs(x - 0.015) < cover[0] / 2 + margin) & (np.abs(y) < cover[1] / 2 + margin)
    assert target_cells[in_target & ~near_cover].all()
    assert not target_cells[in_cover].any() and cover_cells[in_cover].all()
    outside = (np.abs(x) > target[0] / 2 + margin) | (np.abs(y) > target[1] / 2 + margin)
    assert not (target_cells | cover_cells)[outside].any()
