import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from stablegrasp.errors import UserError
from stablegrasp.world.objects.blocks import DEFAULT_MESH_DIR
from stablegrasp.world.objects.rest import rest_movement
from stablegrasp.world.objects.vpg_cases import read_case, read_goals, read_xu_cases
from stablegrasp.world.scenes import CASE_SHIFT_M, CASE_TURN_RAD, load_vpg_case, perturb_case

VPG = DEFAULT_MESH_DIR.parent.parent
CASES = sorted((VPG / "test-cases").glob("*.txt"))
LINE = "4.obj 0.3 0.5 0.6 -0.45 0.02 0.025 0.3 -0.2 1.1\n"


def test_the_package_ships_vpg_data_with_its_licence():
    assert len(CASES) == 12 and len(list(DEFAULT_MESH_DIR.glob("*.obj"))) == 8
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
    from stablegrasp.evaluation.evaluate import case_jobs, shipped_vpg_assets

    case = shipped_vpg_assets() / "test-cases" / "test-10-obj-07.txt"
    ((_, scene),) = case_jobs([case])
    assert scene.meta["lines"][scene.target_id] == read_goals(shipped_vpg_assets() / "goals.json")[case.name]


def test_xu_cases_are_vpg_files_with_case_0_moved_as_xu_describes():
    names = read_xu_cases(VPG / "goals.json")
    assert names[1:6] == [f"test-10-obj-0{i}.txt" for i in range(1, 6)]
    assert names[6:] == ["test-10-obj-07.txt", "test-10-obj-08.txt", "test-10-obj-09.txt", "test-10-obj-10.txt"]
    goals = read_goals(VPG / "goals.json")
    assert all(name in goals for name in names)
    vpg = read_case(VPG / "test-cases" / "test-10-obj-00.txt")
    xu = read_case(VPG / "test-cases" / names[0])
    # both are centred on their own bounding box: compare line 1 relative to line 0
    moved = (xu[1].position - xu[0].position) - (vpg[1].position - vpg[0].position)
    assert np.allclose(moved, [0, 0.02, 0], atol=1e-9)
    assert all(np.allclose(a.position - xu[0].position, b.position - vpg[0].position) for a, b in zip(xu[2:], vpg[2:]))


def test_a_perturbed_case_is_the_arrangement_moved_and_turned_rigidly():
    scene = load_vpg_case(VPG / "test-cases" / "test-10-obj-03.txt", DEFAULT_MESH_DIR, VPG / "goals.json")
    before = np.array([o.position for o in scene.objects])
    shifts, turns = [], []
    for seed in range(40):
        moved = perturb_case(scene, seed)
        after = np.array([o.position for o in moved.objects])
        # rigid: every distance between objects kept, heights kept
        assert np.allclose(np.linalg.norm(after[:, None] - after[None], axis=2),
                           np.linalg.norm(before[:, None] - before[None], axis=2), atol=1e-9)
        assert np.allclose(after[:, 2], before[:, 2])
        turn = Rotation.from_quat(moved.objects[0].quaternion, scalar_first=True) * \
            Rotation.from_quat(scene.objects[0].quaternion, scalar_first=True).inv()
        turns.append(abs(turn.as_rotvec()[2]))
        # where the transform takes the arrangement's centre (its box of origins) is the shift
        centre = np.append((before[:, :2].min(axis=0) + before[:, :2].max(axis=0)) / 2, 0.0)
        shifts.append(np.linalg.norm(turn.apply(centre - before[0]) + after[0] - centre))
        assert moved.target_id == scene.target_id and moved.meta["perturbation_seed"] == seed
    assert max(turns) <= CASE_TURN_RAD + 1e-9 and max(turns) > CASE_TURN_RAD / 2
    assert max(shifts) <= CASE_SHIFT_M + 1e-9 and max(shifts) > CASE_SHIFT_M / 2
    assert np.allclose([o.position for o in perturb_case(scene, 7).objects], [o.position for o in perturb_case(scene, 7).objects])
    assert not np.allclose([o.position for o in perturb_case(scene, 7).objects], [o.position for o in perturb_case(scene, 8).objects])


@pytest.mark.parametrize("text", ['{"xu2021_case": {"a.txt": 1}}', '{"goals": {}}', '{"xu2021_case": {"a.txt": 0, "b.txt": 0}}', "[1]"])
def test_a_bad_xu_case_list_is_a_user_error(tmp_path, text):
    path = tmp_path / "goals.json"
    path.write_text(text)
    with pytest.raises(UserError, match="numbering the cases"):
        read_xu_cases(path)


def test_case_trials_name_their_case_and_differ(tmp_path, capsys):
    """Two cases, two perturbed trials each, with the shipped blocks policy in the simulator."""
    from stablegrasp.cli.main import main

    cases = [VPG / "test-cases" / "test-10-obj-02.txt", VPG / "test-cases" / "test-10-obj-04.txt"]
    out = tmp_path / "cases.json"
    assert main(["evaluate", "--objects", "blocks", "--policy", "pretrained", "--cases", *map(str, cases),
                 "--trials", "2", "--quiet", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert list(result["per_case"]) == [c.name for c in cases]
    assert all(m["episodes"] == 2 for m in result["per_case"].values())
    assert [e["seed"] for e in result["per_episode"]] == [0, 1, 1000, 1001]
    assert result["settings"]["trials"] == 2
    assert "| test-10-obj-02 | 2 |" in capsys.readouterr().out
