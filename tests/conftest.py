import os

# Before anything imports mujoco or torch: headless rendering, and OpenMP threads that sleep rather
# than spin when the two cores are shared (see stablegrasp.policy).
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
# Tests never read or fill the user's scene cache (tests/test_scene_cache.py points it at a tmp folder).
os.environ["STABLEGRASP_SCENE_CACHE"] = "off"

import pytest

# `make test` runs the suite on two pytest-xdist workers (--dist loadgroup). The tests that start Ray
# share one worker, one after another: ray.init() without an address joins the newest cluster that
# `ray start` made on this machine, so a local Ray started beside test_ray_head's head would join it.
RAY_TEST_FILES = {"test_ray_head.py", "test_fanout.py", "test_scale.py"}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.name in RAY_TEST_FILES:
            item.add_marker(pytest.mark.xdist_group("ray"))
