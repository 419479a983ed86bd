"""Recordings (stablegrasp.recording): written and read back, replayed as the simulator decides,
recorded from a (fake) RealSense, and bad recordings refused in one line."""

import json
import sys
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from test_handeye import TRUE_X
from test_hardware_cli import _cell, _one_error_line
from test_hardware_realsense import SCALE, fake_rs
from test_hardware_ur_arm import HOME, FakeControl, FakeReceive

from stablegrasp.cli.main import main
from stablegrasp.cli.real_recordings import frame_heightmap
from stablegrasp.config import load_config
from stablegrasp.geometry.heightmap import Intrinsics
from stablegrasp.policy.agent import Agent, resolve_policy
from stablegrasp.primitive import Primitive
from stablegrasp.recording import INDEX, Header, RecordedDecision, RecordingWriter, read_recording

# -- the simulator's path -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def teeth_seed0():
    """The simulator's own capture and greedy decision on teeth scene 0, as evaluation takes them."""
    from stablegrasp.world.env import GraspEnv

    cfg = load_config("teeth")
    env = GraspEnv(cfg, reward=lambda outcome: 0.0)
    obs, _ = env.reset(seed=0)
    _, depth, pose = env.sim.capture_heightmap(env.grid.center)  # what the observation was built from
    agent = Agent.load(resolve_policy("pretrained", "teeth", "ours"), cfg)
    action = agent.act(obs["heightmap"], feasible=env.action_mask())
    return SimpleNamespace(cfg=cfg, sim=env.sim, grid=env.grid, heightmap=obs["heightmap"], depth=depth, pose=pose,
                           decision=action.decision)


def test_a_simulated_recording_round_trips(tmp_path, teeth_seed0):
    s = teeth_seed0
    header = Header("teeth", s.sim.camera.intrinsics, s.sim.surface_z, s.sim.surface_bounds, {"kind": "simulation"},
                    ("entropy.threshold=0.6",))
    writer = RecordingWriter(tmp_path / "rec", header)
    rgb = np.random.default_rng(0).integers(0, 256, (*s.depth.shape, 3), dtype=np.uint8)
    decision = RecordedDecision("push", 3, 10, 20, 0.25, 0.7, (0.01, -0.02, 0.03, 1.5))
    writer.add(s.depth, s.pose, target_xy=s.grid.center, rgb=rgb, scene_seed=0, decision=decision)
    holes = s.depth.copy()
    holes[:5] = np.nan
    writer.add(holes, None)

    rec = read_recording(tmp_path / "rec")
    assert rec.header == header and len(rec.frames) == 2
    first, second = rec.frames
    depth = rec.depth_m(first)
    assert depth.dtype == np.float32 and np.array_equal(depth, s.depth)
    assert np.array_equal(first.world_T_camera, s.pose) and first.target_xy == s.grid.center
    assert np.array_equal(rec.rgb(first), rgb) and first.decision == decision and first.scene_seed == 0
    assert np.array_equal(rec.depth_m(second), holes, equal_nan=True)
    assert second.world_T_camera is None and second.rgb is None and rec.rgb(second) is None
    with pytest.raises(Exception, match="already holds a recording"):
        RecordingWriter(tmp_path / "rec", header)


def test_replay_of_a_simulated_recording_reproduces_the_simulator(tmp_path, teeth_seed0, capsys):
    s, rec, out = teeth_seed0, tmp_path / "rec", tmp_path / "replay"
    assert main(["record", "--objects", "teeth", "--seeds", "0", "--policy", "pretrained", "--out", str(rec)]) == 0
    assert main(["real", "run", "--replay", str(rec), "--out", str(out)]) == 0
    assert "1 of 1 as recorded" in capsys.readouterr().out

    recording = read_recording(rec)
    frame = recording.frames[0]
    assert np.array_equal(recording.depth_m(frame), s.depth) and np.array_equal(frame.world_T_camera, s.pose)
    heightmap, grid, centred_on = frame_heightmap(recording, frame, s.cfg)
    assert centred_on == "target" and grid.center == s.grid.center
    np.testing.assert_array_equal(heightmap, s.heightmap)  # NaN (unknown) cells included
    d = s.decision
    report = json.loads((out / "replay.json").read_text())
    chosen = report["frames"][0]["decision"]
    assert (chosen["primitive"], chosen["rotation"], chosen["row"], chosen["col"]) == (
        Primitive(d.primitive).name.lower(), d.rotation, d.row, d.col)
    assert report["frames"][0]["agrees"] is True and (out / "decision_0000.png").is_file()


# -- a small synthetic recording and what damages it ---------------------------------------------------

INTRINSICS = Intrinsics(320, 240, 400.0, 400.0, 159.5, 119.5)  # 1.1 mm pixels at 0.45 m
LOOK_DOWN = np.array([[1.0, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 0.45], [0, 0, 0, 1]])


def _flat_table(metres_per_unit: float = 1.0) -> np.ndarray:
    depth = np.full((240, 320), 0.45, np.float32)
    depth[100:140, 140:180] = 0.42  # a 3 cm block under the camera
    return depth / metres_per_unit


@pytest.fixture
def synthetic(tmp_path):
    folder = tmp_path / "synthetic"
    RecordingWriter(folder, Header("suspension", INTRINSICS, 0.0, None)).add(_flat_table(), LOOK_DOWN, target_xy=(0.0, 0.0))
    return folder


def _edit(folder, change):
    raw = json.loads((folder / INDEX).read_text())
    change(raw)
    (folder / INDEX).write_text(json.dumps(raw))


def _replay(folder, out, *extra):
    return main(["real", "run", "--replay", str(folder), "--out", str(out), *extra])


def test_a_synthetic_recording_replays(synthetic, tmp_path, capsys):
    assert _replay(synthetic, tmp_path / "out") == 0
    report = json.loads((tmp_path / "out" / "replay.json").read_text())
    assert report["object_set"] == "suspension" and report["recorded_decisions"] == 0
    assert report["frames"][0]["centred_on"] == "target" and report["frames"][0]["agrees"] is None


def test_16_bit_png_depth_in_sensor_units_reads_as_metres(synthetic):
    cv2.imwrite(str(synthetic / "frame_0000_depth.png"), np.round(_flat_table(0.001)).astype(np.uint16))
    _edit(synthetic, lambda raw: (raw.update(depth_scale_m=0.001), raw["frames"][0].update(depth="frame_0000_depth.png")))
    rec = read_recording(synthetic)
    np.testing.assert_allclose(rec.depth_m(rec.frames[0]), _flat_table(), atol=1e-6)


def _damage_depth(values):
    return lambda folder: np.save(folder / "frame_0000_depth.npy", values)


BAD = {
    "no index": (lambda f: (f / INDEX).unlink(), "no recording.json, not a recording"),
    "missing frame file": (lambda f: (f / "frame_0000_depth.npy").unlink(), "frame_0000_depth.npy is missing"),
    "intrinsics of another size": (lambda f: _edit(f, lambda r: r["intrinsics"].update(width=640)),
                                   "the depth image is 320x240, the recording's intrinsics say 640x240"),
    "NaN depth": (_damage_depth(np.full((240, 320), np.nan, np.float32)), "no valid pixel"),
    "all-zero depth": (_damage_depth(np.zeros((240, 320), np.float32)), "no valid pixel"),
    "valid pixels beside the box alone": (_damage_depth(np.pad(np.full((3, 3), 0.45, np.float32), ((0, 237), (0, 317)))),
                                          "no valid depth pixel sees the heightmap's box around (0.000, 0.000) m"),
    "millimetres": (_damage_depth(_flat_table(0.001)), "it looks like millimetres"),
    "not an array": (lambda f: (f / "frame_0000_depth.npy").write_bytes(b"\x00" * 50), "not a readable .npy array"),
    "binary index": (lambda f: (f / INDEX).write_bytes(bytes(range(256))), "not a text file"),
    "malformed index": (lambda f: (f / INDEX).write_text('{"format": "stablegrasp-recording",'), "not valid JSON"),
    "no frames": (lambda f: _edit(f, lambda r: r.update(frames=[])), "at least one frame"),
    "not a pose": (lambda f: _edit(f, lambda r: r["frames"][0].update(world_T_camera=(2 * np.eye(4)).tolist())),
                   "must be a rigid transform"),
    "a path out of the folder": (lambda f: _edit(f, lambda r: r["frames"][0].update(depth="../x.npy")),
                                 "must be a file name in the recording's folder"),
    "no pose": (lambda f: _edit(f, lambda r: r["frames"][0].update(world_T_camera=None)), "has no camera pose"),
    "target out of reach": (lambda f: _edit(f, lambda r: r["frames"][0].update(target_xy=[1.5, 0.0])),
                            "outside the camera's view"),
    "no surface height": (lambda f: _edit(f, lambda r: r["surface"].pop("z_m")), "surface: missing setting 'z_m'"),
    "a seed as text": (lambda f: _edit(f, lambda r: r["frames"][0].update(scene_seed="3")), "scene_seed must be int"),
    "a pose row short": (lambda f: _edit(f, lambda r: r["frames"][0].update(world_T_camera=[[1, 0, 0]] * 4)),
                         "world_T_camera[0] must be a list of 4"),
}


@pytest.mark.parametrize("case", BAD)
def test_a_bad_recording_is_refused_in_one_line(synthetic, tmp_path, capsys, case):
    damage, message = BAD[case]
    damage(synthetic)
    assert _replay(synthetic, tmp_path / "out") == 2
    assert message in _one_error_line(capsys)
    assert not (tmp_path / "out").exists()  # refused before anything was written


@pytest.mark.parametrize("extra, message", [
    (["--target-xy", "0", "-0.5"], "outside the camera's view"),
    (["--target-xy", "nan", "0"], "must be finite"),
    (["--config", "cell.yaml"], "leave out --config"),
    (["--dry-run"], "leave out --dry-run"),
])
def test_bad_replay_options_are_refused_in_one_line(synthetic, tmp_path, capsys, extra, message):
    assert _replay(synthetic, tmp_path / "out", *extra) == 2
    assert message in _one_error_line(capsys)


def test_a_missing_recording_folder_is_refused_in_one_line(tmp_path, capsys):
    assert _replay(tmp_path / "nothing", tmp_path / "out") == 2
    assert "recording folder not found" in _one_error_line(capsys)
    assert main(["real", "run", "--out", str(tmp_path / "out")]) == 2
    assert "--config cell.yaml (or decide on a recording: --replay DIR)" in _one_error_line(capsys)


def test_a_recorded_overview_replays_with_a_class_target_found_by_perception(tmp_path, capsys):
    """`record --overview` writes the taught cell beside the frames; the replay finds the class in each
    frame, as the real cell's run would, and a frame from another pose is refused by name."""
    assert main(["record", "--objects", "suspension", "--seeds", "0-1", "--overview", "--out", str(tmp_path / "rec")]) == 0
    assert _replay(tmp_path / "rec", tmp_path / "out", "--target", "spring") == 0
    report = json.loads((tmp_path / "out" / "replay.json").read_text())
    assert report["target_class"] == "spring" and len(report["frames"]) == 2
    seed0 = report["frames"][0]  # scene 0's target is a spring, near the centre
    assert seed0["centred_on"] == "spring" and seed0["decision"] is not None
    np.testing.assert_allclose(seed0["centre_xy"], seed0["recorded_target_xy"], atol=0.005)
    capsys.readouterr()
    assert _replay(tmp_path / "rec", tmp_path / "out2", "--target", "gear") == 2
    assert "not a class of the object set suspension" in _one_error_line(capsys)
    index = tmp_path / "rec" / INDEX
    doc = json.loads(index.read_text())
    doc["frames"][1]["world_T_camera"][0][3] += 0.01  # the camera 10 mm off the taught overview
    index.write_text(json.dumps(doc))
    assert _replay(tmp_path / "rec", tmp_path / "out3", "--target", "spring") == 2
    assert "frame_0001_depth.npy: the camera is 10.0 mm" in _one_error_line(capsys)


# -- the RealSense's path ------------------------------------------------------------------------------


def test_real_record_without_hand_eye_opens_the_camera_alone(tmp_path, capsys, monkeypatch):
    from stablegrasp.hardware import realsense

    log = []
    monkeypatch.setattr(realsense, "import_pyrealsense2", lambda: fake_rs(["123"], log))
    # No gripper or arm answers on this cell's ports: only the camera may be opened.
    args = ["real", "record", "--config", str(_cell(tmp_path)), "--out", str(tmp_path / "rec"), "--frames", "2",
            "--target-xy", "0.01", "0.02"]
    assert main(args) == 0 and log[-1] == ("stop",)
    rec = read_recording(tmp_path / "rec")
    assert rec.header.source["serial"] == "123" and rec.header.source["depth_unit_m"] == SCALE
    assert rec.header.intrinsics == Intrinsics(64, 48, 50.0, 51.0, 31.5, 23.5)
    assert len(rec.frames) == 2 and all(f.world_T_camera is None and f.target_xy == (0.01, 0.02) for f in rec.frames)
    depth = rec.depth_m(rec.frames[1])
    assert abs(depth[30, 30] - 0.45) < SCALE and depth[15, 15] == 0 and depth[0, 0] == 0  # a hole, beyond range
    assert (rec.rgb(rec.frames[1]) == 90).all()
    capsys.readouterr()
    assert _replay(tmp_path / "rec", tmp_path / "out") == 2
    assert "has no camera pose" in _one_error_line(capsys)
    assert main(args) == 2 and "already holds a recording" in _one_error_line(capsys)


class _Receive(FakeReceive):
    def disconnect(self):
        self.disconnected = True


class _Control(FakeControl):
    def stopScript(self):
        pass

    def disconnect(self):
        pass


def test_real_record_takes_the_pose_from_the_arm_and_the_hand_eye(tmp_path, capsys, monkeypatch):
    from stablegrasp.hardware import realsense
    from stablegrasp.hardware.cell_config import RobotSettings, pose_matrix
    from stablegrasp.hardware.handeye import HandEyeResult, load_hand_eye, save_hand_eye
    from stablegrasp.hardware.ur_kinematics import flange_poses

    save_hand_eye(tmp_path / "hand_eye.yaml", HandEyeResult(TRUE_X, "park", np.zeros(3), np.zeros(3)), 3)
    receive = _Receive()
    control = _Control(receive)
    dashboard = SimpleNamespace(connect=lambda: None, polyscopeVersion=lambda: "5.15", disconnect=lambda: None)
    monkeypatch.setitem(sys.modules, "rtde_receive", SimpleNamespace(RTDEReceiveInterface=lambda ip, hz: receive))
    monkeypatch.setitem(sys.modules, "rtde_control", SimpleNamespace(RTDEControlInterface=lambda ip, hz: control))
    monkeypatch.setitem(sys.modules, "dashboard_client", SimpleNamespace(DashboardClient=lambda ip: dashboard))
    monkeypatch.setattr(realsense, "import_pyrealsense2", lambda: fake_rs(["123"], []))
    # The gripper's port has no listener: the recording never opens it.
    assert main(["real", "record", "--config", str(_cell(tmp_path)), "--out", str(tmp_path / "rec")]) == 0
    assert receive.disconnected and not control.moves()
    frame = read_recording(tmp_path / "rec").frames[0]
    expected = pose_matrix(RobotSettings().base_pose) @ flange_poses("ur5e", HOME) @ load_hand_eye(tmp_path / "hand_eye.yaml")
    np.testing.assert_allclose(frame.world_T_camera, expected, atol=1e-9)


def test_the_scripts_seed_lists_are_the_record_commands():
    import argparse

    from stablegrasp.cli.record import seeds_type

    assert seeds_type("0,4,7-9") == [0, 4, 7, 8, 9]
    with pytest.raises(argparse.ArgumentTypeError, match="runs backwards"):
        seeds_type("5-3")
