"""The fixture mask: pure geometry near a bin's wall, and agreement with the simulated arm's own check."""

import numpy as np
import pytest

from stablegrasp.config import load_config
from stablegrasp.geometry.feasibility import HALF_LENGTH_M, fixture_clear
from stablegrasp.geometry.heightmap import HeightmapGrid, SurfaceBounds
from stablegrasp.primitive import Primitive

R = 16
BOUNDS = SurfaceBounds((-0.127, 0.127), (-0.127, 0.127))


def grid_at(cfg, x, y):
    return HeightmapGrid(cfg.heightmap, (x, y))


def test_a_table_bounds_nothing():
    cfg = load_config("ycb")
    assert fixture_clear(grid_at(cfg, 0, 0), None, R, 0.1) is None


def test_closing_axis_towards_a_wall_is_ruled_out_and_along_it_is_not():
    cfg = load_config("teeth")
    grid = grid_at(cfg, 0.127 - 0.04, 0.0)  # the centre 40 mm from the +x wall
    mask = fixture_clear(grid, BOUNDS, R, cfg.primitive.push_length_m)
    c = cfg.heightmap.pixels // 2
    assert not mask[Primitive.GRASP, 0, c, c]  # fingers open towards the wall: 74 mm needed
    assert mask[Primitive.GRASP, R // 4, c, c]  # fingers open along the wall: 20 mm needed
    assert not mask[Primitive.PUSH, 0, c, c]  # a stroke into the wall
    # Far from every wall each grasp is clear.
    mask = fixture_clear(grid_at(cfg, 0.0, 0.0), BOUNDS, R, cfg.primitive.push_length_m)
    x, _ = grid_at(cfg, 0.0, 0.0).pixel_to_world(c, np.arange(cfg.heightmap.pixels))
    inner = np.abs(np.asarray(x)) < 0.127 - HALF_LENGTH_M - 0.003
    assert mask[Primitive.GRASP][:, c, inner].all()


@pytest.mark.parametrize("seed", [0, 1])
def test_what_the_mask_clears_the_arm_accepts(seed):
    from stablegrasp.world import primitives
    from stablegrasp.world.cell import surface_bounds
    from stablegrasp.world.sim import SimCell

    cfg = load_config("teeth")
    sim = SimCell(cfg)  # an empty bin
    rng = np.random.default_rng(seed)
    centre = tuple(rng.uniform(-0.09, 0.09, 2))
    grid = grid_at(cfg, *centre)
    mask = fixture_clear(grid, surface_bounds(cfg), R, cfg.primitive.push_length_m)
    start = sim.view_joints(centre)
    clear = np.argwhere(mask[Primitive.GRASP])
    ruled_out = np.argwhere(~mask[Primitive.GRASP])
    assert len(clear) and len(ruled_out)  # near a wall: some of each
    for k, row, col in clear[rng.choice(len(clear), 12, replace=False)]:
        x, y = (float(v) for v in grid.pixel_to_world(row, col))
        yaw = 2 * np.pi * k / R
        sim.arm.teleport(start)
        above, bottom = (primitives.top_down_pose(x, y, sim.surface_z + dz, yaw) for dz in (0.2, 0.0))
        assert sim.arm.check_linear([above, bottom, above]) is None, (k, row, col)


def test_no_action_starts_on_an_unknown_cell_and_its_height_is_the_highest_seen():
    from stablegrasp.geometry.feasibility import action_mask
    from stablegrasp.geometry.heightmap import height_at

    cfg = load_config("suspension")
    n = cfg.heightmap.pixels
    grid = grid_at(cfg, 0, 0)
    hm = np.zeros((n, n), np.float32)
    assert action_mask(hm, grid, None, R, 0.1) is None
    hm[3, 4], hm[7, 7] = np.nan, 0.04
    mask = action_mask(hm, grid, None, R, 0.1)
    assert not mask[:, :, 3, 4].any() and mask.sum() == 2 * R * (n * n - 1)
    assert height_at(hm, 3, 4) == pytest.approx(0.04) and height_at(hm, 7, 7) == pytest.approx(0.04)
    assert height_at(np.full((4, 4), np.nan), 0, 0) == 0.0
