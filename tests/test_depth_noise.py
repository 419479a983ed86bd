"""The depth noise model, and the heightmap pipeline on depth with holes, zeros and NaNs."""

import numpy as np
import pytest
from scipy import ndimage

from stablegrasp.config import HeightmapConfig
from stablegrasp.geometry.heightmap import HeightmapGrid, Intrinsics, heightmap_from_depth
from stablegrasp.world.depth_noise import MODELS, apply_depth_noise

INTR = Intrinsics.from_fov(320, 240, 70.0, 55.0)
CAM_Z = 0.45
BOX_HALF, BOX_H = 0.03, 0.05
# Looking straight down: camera x = world x, camera y = -world y, optical axis = -world z.
WORLD_T_CAMERA = np.array([[1.0, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, CAM_Z], [0, 0, 0, 1]])


def _box_scene():
    """Perfect depth of a 6 cm box, 5 cm tall, at the world origin on a table, seen from 0.45 m."""
    v, u = np.mgrid[0 : INTR.height, 0 : INTR.width]
    dx, dy = (u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy
    top = CAM_Z - BOX_H
    on_box = (np.abs(top * dx) < BOX_HALF) & (np.abs(top * dy) < BOX_HALF)
    return np.where(on_box, top, CAM_Z).astype(np.float32), on_box


def _grid():
    return HeightmapGrid(HeightmapConfig(size_m=0.16, resolution_m=0.004), (0.0, 0.0))


def _box_cells(grid):
    rows, cols = np.mgrid[0 : grid.pixels, 0 : grid.pixels]
    x, y = grid.pixel_to_world(rows, cols)
    inner = BOX_HALF - grid.resolution  # cells fully on the box top
    return (np.abs(x) < inner) & (np.abs(y) < inner)


@pytest.mark.parametrize("distance, expected_mm", [(0.45, 0.9 + 1.6 * 0.45), (1.0, 2.5)])
def test_l515_noise_grows_with_range(distance, expected_mm):
    flat = np.full((200, 200), distance, np.float32)
    noisy = apply_depth_noise(flat, np.random.default_rng(0), "l515")
    valid = noisy > 0
    assert 0.99 < valid.mean() <= 1.0  # only the random dropout on a flat surface
    assert np.std(noisy[valid] - distance) * 1000 == pytest.approx(expected_mm, rel=0.1)


def test_seeded_and_vectorised_shape():
    depth, _ = _box_scene()
    a = apply_depth_noise(depth, np.random.default_rng(5))
    b = apply_depth_noise(depth, np.random.default_rng(5))
    c = apply_depth_noise(depth, np.random.default_rng(6))
    assert a.shape == depth.shape and a.dtype == np.float32
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_edges_lose_pixels_and_grow_flying_pixels():
    depth, on_box = _box_scene()
    square = np.ones((3, 3), bool)
    edge = ndimage.binary_dilation(on_box, square) & ~ndimage.binary_erosion(on_box, square)
    noisy = apply_depth_noise(depth, np.random.default_rng(1), "l515")
    interior = ~edge
    assert (noisy[edge] == 0).mean() > 0.25
    assert (noisy[interior] == 0).mean() < 0.01
    between = (noisy > CAM_Z - BOX_H + 0.01) & (noisy < CAM_Z - 0.01)  # far from both surfaces
    assert between[edge].sum() > 20
    assert between[interior].sum() == 0


def test_dark_mask_and_invalid_input():
    depth = np.full((100, 100), 0.5, np.float32)
    dark = np.zeros_like(depth, bool)
    dark[:50] = True
    depth[60, :10] = np.nan
    depth[61, :10] = 0.0
    depth[62, :10] = np.inf
    depth[70:80, :10] = 0.2  # nearer than the L515's minimum range
    noisy = apply_depth_noise(depth, np.random.default_rng(2), "l515", dark_mask=dark)
    assert (noisy[:50] == 0).mean() == pytest.approx(MODELS["l515"].dark_dropout, abs=0.05)
    assert np.all(noisy[60:63, :10] == 0)
    assert np.all(noisy[71:79, :9] == 0)  # inside the near patch (its edges may fly into range)
    assert np.all(np.isfinite(noisy))


def test_unknown_model():
    with pytest.raises(ValueError, match="unknown depth noise model"):
        apply_depth_noise(np.ones((4, 4)), np.random.default_rng(0), "kinect")


def test_heightmap_correct_with_holes_zeros_and_nans():
    depth, _ = _box_scene()
    grid = _grid()
    box = _box_cells(grid)
    clean = heightmap_from_depth(depth, INTR, WORLD_T_CAMERA, grid)
    np.testing.assert_allclose(clean[box], BOX_H, atol=1e-5)

    rng = np.random.default_rng(3)
    holed = depth.copy()
    bad = rng.random(depth.shape)
    holed[bad < 0.1] = np.nan
    holed[(bad >= 0.1) & (bad < 0.2)] = 0.0
    holed[(bad >= 0.2) & (bad < 0.25)] = np.inf
    holed[(bad >= 0.25) & (bad < 0.3)] = -1.0
    holed[100:120, 140:160] = 0.0  # a large hole over a quarter of the box
    hm = heightmap_from_depth(holed, INTR, WORLD_T_CAMERA, grid)
    known = np.isfinite(hm)
    assert hm[known].min() >= 0
    # A cell is the clean value or unknown: holes never invent heights, nor read as bare table. Only
    # the box's rim may differ, where a hole tips the 3x3 median from one side of the edge to the other.
    differs = known & (np.abs(np.where(known, hm, 0) - clean) > 1e-6)
    assert differs.sum() <= 0.1 * box.sum()
    assert (known & box).mean() / box.mean() > 0.5
    assert (~known & box).any()  # the large hole

    noisy = apply_depth_noise(depth, rng, "l515")
    hm_noisy = heightmap_from_depth(noisy, INTR, WORLD_T_CAMERA, grid)
    seen = box & (np.nan_to_num(hm_noisy) > 0)
    assert seen.mean() / box.mean() > 0.9
    assert np.median(np.abs(hm_noisy[seen] - BOX_H)) < 0.003
