import os

# Before anything imports mujoco or torch: headless rendering, and OpenMP threads that sleep rather
# than spin when the two cores are shared (see stablegrasp.policy).
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
# Tests never read or fill the user's scene cache (tests/test_scene_cache.py points it at a tmp folder).
os.environ["STABLEGRASP_SCENE_CACHE"] = "off"

import pytest

# `make test` runs the suite on two pytest-xdist workers (--dist loadgroup). The tests that start Ray
# share one worker, one after another: two Rays starting at the same moment on one machine can race
# for ports (a raylet once failed with "port conflict" that way), and test_ray_head's `ray start`
# head is best left alone while it runs.
RAY_TEST_FILES = {"test_ray_head.py", "test_fanout.py", "test_scale.py"}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.name in RAY_TEST_FILES:
            item.add_marker(pytest.mark.xdist_group("ray"))


@pytest.fixture(scope="module")
def blocks_render():
    """Blocks development scene 1000 in the side camera: perceive's arguments up to ``colours``
    (image, intrinsics, world_T_camera, models, surface z, empty-cell image, palette), and the cell."""
    from stablegrasp.config import load_config
    from stablegrasp.perception.detect import side_image_size
    from stablegrasp.world.cell import side_intrinsics
    from stablegrasp.world.objects.blocks import VPG_COLOURS
    from stablegrasp.world.scenes import make_scene, object_models
    from stablegrasp.world.sim import SimCell

    cfg = load_config("blocks")
    cell = SimCell(cfg, render_side=True)
    models = object_models(cfg)
    size = side_image_size(models)
    background = cell.render_side(*size)
    cell.load_scene(make_scene(cfg, 1000))  # a development seed
    return (cell.render_side(*size), side_intrinsics(*size), cell.side_camera[1], models, cell.surface_z, background,
            VPG_COLOURS), cell
