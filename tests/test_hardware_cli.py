"""`stablegrasp real ...` without devices, cell settings validation, offline calibration, the dry-run arm."""

import numpy as np
import pytest
import yaml
from test_handeye import BASE_T_BOARD, TRUE_X, K, _errors, _noisy, _render, _views
from test_hardware_ur_arm import HOME, FakeControl, FakeGripper, FakeReceive

from stablegrasp.cli.main import main
from stablegrasp.config import PrimitiveConfig
from stablegrasp.errors import UserError
from stablegrasp.hardware.cell_config import BoardSettings, RobotSettings, load_cell_config
from stablegrasp.hardware.dry_run import DryRunArm
from stablegrasp.hardware.handeye import load_hand_eye, make_board, save_views
from stablegrasp.hardware.ur_arm import URArm
from stablegrasp.world import primitives


def _cell(tmp_path, **sections):
    raw = {"robot": {"ip": "127.0.0.1"}, "gripper": {"port": _free_port(), "timeout_s": 0.3}, **sections}
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def _free_port():
    import socket

    with socket.create_server(("127.0.0.1", 0)) as s:
        return s.getsockname()[1]


def _one_error_line(capsys):
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    return err


@pytest.mark.parametrize("command", [["check"], ["calibrate"]])
def test_without_devices_one_line_exit_2(tmp_path, capsys, command):
    (tmp_path / "calibration_poses.yaml").write_text(yaml.safe_dump([HOME.tolist()] * 3))
    assert main(["real", *command, "--config", str(_cell(tmp_path)), "--out", str(tmp_path / "out")]) == 2
    assert "DeviceUnavailable: cannot reach the Robotiq URCap" in _one_error_line(capsys)


def test_camera_only_check_opens_the_camera_alone_and_finds_the_surface(tmp_path, capsys, monkeypatch):
    from test_hardware_realsense import fake_rs

    from stablegrasp.hardware import realsense

    log = []
    monkeypatch.setattr(realsense, "import_pyrealsense2", lambda: fake_rs(["123"], log))
    # No gripper or arm answers on this cell's ports: only the camera may be opened.
    assert main(["real", "check", "--camera-only", "--config", str(_cell(tmp_path)), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "work surface 450.0 mm from the camera, optical axis 0.0 deg off its normal" in out
    assert (tmp_path / "out" / "depth.png").is_file() and ("device", "123") in log and log[-1] == ("stop",)


@pytest.mark.parametrize("pose", [[99.0, 0, 0, 0, 0, 0], [float("nan"), 0, 0, 0, 0, 0]])
def test_calibration_poses_outside_the_joint_limits_are_refused_before_any_device(tmp_path, capsys, pose):
    (tmp_path / "calibration_poses.yaml").write_text(yaml.safe_dump([HOME.tolist(), pose]))
    assert main(["real", "calibrate", "--config", str(_cell(tmp_path)), "--out", str(tmp_path / "out")]) == 2
    err = _one_error_line(capsys)
    assert "pose 2" in err and "outside robot.joint_lower/joint_upper" in err and "DeviceUnavailable" not in err


def test_run_without_devices_one_line_exit_2(tmp_path, capsys):
    from stablegrasp.config import load_config
    from stablegrasp.hardware.handeye import HandEyeResult, save_hand_eye
    from stablegrasp.policy.agent import Agent

    Agent(load_config("suspension")).save(tmp_path / "weights.pt")
    save_hand_eye(tmp_path / "hand_eye.yaml", HandEyeResult(TRUE_X, "park", np.zeros(3), np.zeros(3)), 3)
    args = ["real", "run", "--dry-run", "--config", str(_cell(tmp_path)), "--policy", str(tmp_path / "weights.pt"),
            "--out", str(tmp_path / "out")]
    assert main(args) == 2
    assert "cannot reach the Robotiq URCap" in _one_error_line(capsys)
    assert main(args + ["--target", "cap"]) == 2
    assert "teach the empty cell first" in _one_error_line(capsys)
    # Checked before any device opens: the messages are the check's, not "cannot reach".
    for xy in (["nan", "inf"], ["100", "-100"]):
        assert main(args + ["--target-xy", *xy]) == 2
        assert "inside the workspace" in _one_error_line(capsys)


@pytest.mark.parametrize(
    "sections, message",
    [
        ({"robot": {"ip": "1.2.3.4", "joint_speed": 9.0}}, "robot.joint_speed must be in"),
        ({"robot": {"ip": "1.2.3.4", "workspace_min": [0, 0]}}, "workspace_min must have 3 numbers"),
        ({"robot": {"ip": "1.2.3.4", "workspace_min": [0, "a", 0]}}, r"workspace_min\[1\] must be float"),
        ({"robot": {"ip": "1.2.3.4"}, "camera": {"align_to": "ir"}}, "camera.align_to"),
        ({"robot": {"ip": "1.2.3.4"}, "gripper": {"force": 300}}, "gripper.force must be in 0..255"),
        ({"robot": {"ip": "1.2.3.4", "speed": 1}}, "unknown setting 'speed'"),
        ({"robot": {}}, "robot.ip is required"),
        ({"robot": {"ip": "1.2.3.4"}, "surface_xy_m": [0.1, -0.1, -0.1, 0.1]}, "surface_xy_m must be"),
        ({"robot": {"ip": "1.2.3.4", "workspace_min": [float("nan"), 0, 0]}}, r"workspace_min\[0\] must be a finite number"),
        ({"robot": {"ip": "1.2.3.4", "base_pose": [0, 0, 0, float("inf"), 0, 0]}}, "must be a finite number"),
        ({"robot": {"ip": "1.2.3.4", "place_pose": [2.0, 0, 0.2, 3.14, 0, 0]}}, "place_pose .* outside the workspace"),
    ],
)
def test_cell_settings_errors_name_file_and_key(tmp_path, sections, message):
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(sections))
    with pytest.raises(UserError, match=message) as info:
        load_cell_config(path)
    assert str(path) in str(info.value)


def test_example_cell_config_loads():
    from pathlib import Path

    cfg = load_cell_config(Path(__file__).parent.parent / "docs" / "cell.example.yaml")
    assert cfg.robot.model in ("ur5", "ur5e") and cfg.gripper_host == cfg.robot.ip
    assert cfg.surface_bounds is None  # a table


def test_calibrate_from_recorded_views(tmp_path, capsys):
    rng = np.random.default_rng(11)
    board = make_board(BoardSettings())
    images, flanges = [], []
    for flange in _views(rng, 12):
        truth = np.linalg.inv(TRUE_X) @ np.linalg.inv(flange) @ BASE_T_BOARD
        images.append(_render(board, truth, rng))
        flanges.append(_noisy(flange, rng, 0.1, 0.01))
    views = save_views(tmp_path / "views", K, np.zeros(5), images, flanges)
    assert main(["real", "calibrate", "--config", str(_cell(tmp_path)), "--recorded", str(views)]) == 0
    assert "hand-eye" in capsys.readouterr().out
    translation_mm, rotation_deg = _errors(load_hand_eye(tmp_path / "hand_eye.yaml"))
    assert translation_mm < 2.0 and rotation_deg < 0.2


def test_dry_run_arm_plans_and_never_moves():
    receive = FakeReceive()
    control = FakeControl(receive)
    arm = URArm(RobotSettings(ip="x"), control, receive, FakeGripper())
    lines = []
    dry = DryRunArm(arm, lines.append)
    target = HOME + [0.1, 0, 0, 0, 0, 0]
    dry.move_joints(target[None])
    np.testing.assert_allclose(dry.state().joints, target)
    control.ik_solution = target  # the fake controller's IK answers these joints for any pose
    tcp = dry.state().tcp_pose
    result = primitives.grasp(dry, tcp[0, 3], tcp[1, 3], 0.05, 0.0, PrimitiveConfig())
    assert result.executed and not result.object_detected
    assert control.moves() == []  # nothing was sent to the controller
    kinds = [m["kind"] for m in dry.motions]
    assert kinds[:6] == ["move_joints", "open_gripper", "move_linear", "move_linear", "close_gripper", "move_linear"]
    assert all(line.startswith("[dry run]") for line in lines)
    refused = primitives.grasp(dry, 0.0, 0.0, -0.2, 0.0, PrimitiveConfig())  # below the table
    assert not refused.executed and "outside the workspace box" in refused.refused


def test_a_binary_cell_config_is_one_line(tmp_path):
    path = tmp_path / "cell.yaml"
    path.write_bytes(b"\xff\xfe\x00\x01binary")
    with pytest.raises(UserError, match="not a text file"):
        load_cell_config(path)
