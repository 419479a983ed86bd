"""The state under depth noise: bare noisy surface is not clutter, and a lone object is not either.

A real L515 frame of empty table (1.3 mm local noise per pixel) once scored 0.716 nats against the
suspension gate's 0.682: the highest of a cell's many returns sat above the surface. The heightmap now
takes the mean of a cell's returns and a 3x3 median over known cells (geometry.heightmap); these tests
hold that under both noise models, at the simulated camera's resolution and at a real frame's.
"""

import numpy as np
import pytest

from stablegrasp.config import load_config
from stablegrasp.geometry.entropy import heightmap_entropy
from stablegrasp.geometry.heightmap import HeightmapGrid, heightmap_from_depth
from stablegrasp.policy.selection import OCCUPIED_M
from stablegrasp.world.cell import wrist_intrinsics
from stablegrasp.world.depth_noise import apply_depth_noise
from stablegrasp.world.scenes import make_scene
from stablegrasp.world.sim import SimCell


@pytest.mark.parametrize("resolution", [None, (1280, 720)], ids=["simulated", "real-frame"])
def test_bare_noisy_surface_and_a_lone_object_stay_below_the_gate(resolution):
    cfg = load_config("suspension")
    if resolution is not None:
        cfg = cfg.replace(**{"camera.width": resolution[0], "camera.height": resolution[1]})
    sim = SimCell(cfg)
    scene = make_scene(cfg, 900_000, "alone")
    sim.load_scene(scene)
    centre = sim.object_xy(scene.target_id)
    grid = HeightmapGrid(cfg.heightmap, centre)
    _, lone_depth, pose = sim.capture_heightmap(centre)
    sim.remove_object(scene.target_id)
    _, bare_depth, _ = sim.capture_heightmap(centre)
    rng = np.random.default_rng(0)
    for model in ("l515", "d435"):
        bare, lone = (heightmap_from_depth(apply_depth_noise(d, rng, model), wrist_intrinsics(cfg), pose, grid,
                                           sim.surface_z, sim.surface_bounds) for d in (bare_depth, lone_depth))
        known = np.isfinite(bare)
        assert known.mean() > 0.95
        assert (bare[known] > OCCUPIED_M).mean() < 0.02, model
        assert heightmap_entropy(bare, cfg.entropy) < 0.1, model
        assert heightmap_entropy(lone, cfg.entropy) < cfg.entropy.threshold, model
