"""Well-aimed primitives on suspension parts alone, as training phase 1 sees them (world.grasp_check).

A grasp at the part's centre of mass, across its narrow axis, at the height the env computes from
the captured heightmap, must hold each part class; a push stroke from beside a part must move it.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest

from stablegrasp.config import load_config
from stablegrasp.world import grasp_check
from stablegrasp.world.sim import SimCell


@pytest.fixture(scope="module")
def setup():
    cfg = load_config("suspension")
    return cfg, SimCell(cfg), grasp_check.target_scenes(cfg, trials=1)


@pytest.mark.parametrize("part", ["shaft", "cap", "spring"])
def test_alone_part_is_held_by_a_well_aimed_grasp(setup, part: str) -> None:
    cfg, cell, scenes = setup
    report = grasp_check.ClassReport(part)
    grasp_check.check_grasp(cell, cfg, scenes[part][0], report)
    assert report.grasps_refused == 0, report.refusals
    assert report.held == 1
    assert report.drift_mm[0] < 2.0 and report.rotation_deg[0] < 10.0


def test_push_at_a_shafts_side_rolls_it_several_centimetres(setup) -> None:
    cfg, cell, scenes = setup
    scene = scenes["shaft"][0]
    cell.load_scene(scene)
    vertices = grasp_check.world_vertices(cell, scene.target_id, scene.objects[scene.target_id].model)
    across = grasp_check.narrowest_yaw(vertices[:, :2], cfg.learning.rotations)
    report = grasp_check.ClassReport("shaft")
    grasp_check.check_push(cell, cfg, scene, across, report)
    assert report.pushes_refused == 0, report.refusals
    assert report.push_moved_cm[0] > 3.0


def test_clutter_check_grasps_each_scene_as_laid_out_and_cleared() -> None:
    cfg = load_config("suspension")
    counts = grasp_check.run_clutter_check(cfg, 1)
    assert set(counts) == {"clutter", "neighbours removed"}
    assert all(sum(tally.values()) == 1 for tally in counts.values())
    # Alone, a well-aimed grasp on a suspension part holds (the test above); so it must with the
    # neighbours taken out of a clutter scene.
    assert counts["neighbours removed"] == {"held_target": 1}
