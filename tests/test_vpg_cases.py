from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from stablegrasp.errors import UserError
from stablegrasp.world.objects.blocks import DEFAULT_MESH_DIR
from stablegrasp.world.objects.rest import rest_movement
from stablegrasp.world.objects.vpg_cases import read_case, read_goals
from stablegrasp.world.scenes import load_vpg_case

VPG = DEFAULT_MESH_DIR.parent.parent
CASES = sorted((VPG / "test-cases").glob("*.txt"))
LINE = "4.obj 0.3 0.5 0.6 -0.45 0.02 0.025 0.3 -0.2 1.1\n"


def test_the_package_ships_vpg_data_with_its_licence():
    assert len(CASES) == 11 and len(list(DEFAULT_MESH_DIR.glob("*.obj"))) == 8
    assert "BSD 2-Clause" in (VPG / "LICENSE").read_text()


@pytest.mark.parametrize("case", CASES, ids=lambda p: p.stem)
def test_every_case_rests_for_two_seconds(case):
    moved = rest_movement(load_vpg_case(case, DEFAULT_MESH_DIR))
    assert moved.max() < 0.01 and np.median(moved) < 0.003


def test_case_is_centred_on_the_surface_and_euler_xyz(tmp_path):
    path = tmp_path / "case.txt"
    path.write_text(LINE + "6.obj 1 0 0 -0.6 -0.3 -726.5 0 0 0\n" + "4.obj 0 1 0 -0.65 0.22 0.03 0 0 0\n")
    first, parked, other = read_case(path)
    # the bounding box of the two scene objects, (-0.65..-0.45, 0.02..0.22), moves to the origin
    assert np.allclose(first.position, [0.1, -0.1, 0.025]) and parked.parked
    assert np.allclose(other.position, [-0.1, 0.1, 0.03])
    rx, ry, rz = (Rotation.from_euler(a, v).as_matrix() for a, v in zip("xyz", (0.3, -0.2, 1.1)))
    assert np.allclose(Rotation.from_quat(first.quaternion, scalar_first=True).as_matrix(), rx @ ry @ rz)
    scene = load_vpg_case(path, DEFAULT_MESH_DIR)
    assert len(scene.objects) == 2 and not scene.settle and scene.objects[0].model.rgba[:3] == (0.3, 0.5, 0.6)


def test_goal_line_becomes_the_target_id_skipping_parked_lines():
    case = VPG / "test-cases" / "test-10-obj-02.txt"
    goal = read_goals(VPG / "goals.json")[case.name]
    scene = load_vpg_case(case, DEFAULT_MESH_DIR, VPG / "goals.json")
    assert scene.meta["lines"][scene.target_id] == goal
    assert load_vpg_case(case, DEFAULT_MESH_DIR).target_id == 0


@pytest.mark.parametrize(
    "text, message",
    [
        (LINE + "4.obj 0.3 0.5\n", r"case.txt: line 2: expected"),
        (LINE + "4.obj 0.3 0.5 x -0.45 0.02 0.025 0.3 -0.2 1.1\n", "line 2: fields after"),
        (LINE + "4.obj 3 0.5 0.6 -0.45 0.02 0.025 0.3 -0.2 1.1\n", "line 2: colour"),
        ("9.obj 0.3 0.5 0.6 -0.45 0.02 0.025 0.3 -0.2 1.1\n", "line 1: mesh 9.obj not found"),
    ],
)
def test_bad_case_files_name_file_and_line(tmp_path, text, message):
    path = tmp_path / "case.txt"
    path.write_text(text)
    with pytest.raises(UserError, match=message):
        load_vpg_case(path, DEFAULT_MESH_DIR)


def test_a_case_without_a_goal_is_a_user_error(tmp_path):
    path = tmp_path / "other.txt"
    path.write_text(LINE)
    with pytest.raises(UserError, match="no goal for case other.txt"):
        load_vpg_case(path, DEFAULT_MESH_DIR, VPG / "goals.json")


def test_missing_case_file_is_a_user_error(tmp_path):
    with pytest.raises(UserError, match="case file not found"):
        load_vpg_case(Path(tmp_path / "none.txt"), DEFAULT_MESH_DIR)


def test_evaluate_finds_the_shipped_goals_when_none_are_given():
    from stablegrasp.cli.evaluate import case_jobs
    from stablegrasp.evaluation.evaluate import shipped_vpg_assets

    case = shipped_vpg_assets() / "test-cases" / "test-10-obj-07.txt"
    ((_, scene),) = list(case_jobs([case], None, None))
    assert scene.meta["lines"][scene.target_id] == read_goals(shipped_vpg_assets() / "goals.json")[case.name]
