"""`real run` through the task planner on a RealWorkcell, over fakes of the cell's devices.

The arm is a real URArm on the fake RTDE objects of test_hardware_ur_arm, whose inverse kinematics
answers HOME for any pose; its TCP is where the last linear move put it. The hand-eye transform is
chosen so that at HOME the wrist camera looks straight down on the target from the set's capture
height, which makes HOME the true answer for every view. The camera ray-casts boxes on the table;
the gripper holds a box when it closes with the TCP inside the box, and puts it down where it opens.
"""

import contextlib
import json

import numpy as np
import pytest
from test_hardware_cli import _cell, _one_error_line
from test_hardware_ur_arm import HOME, FakeControl, FakeReceive

from stablegrasp.cli.main import main
from stablegrasp.config import load_config
from stablegrasp.geometry.heightmap import Intrinsics
from stablegrasp.hardware.cell_config import CellConfig, RobotSettings, pose_matrix
from stablegrasp.hardware.handeye import HandEyeResult, save_hand_eye
from stablegrasp.hardware.real_cell import RealCell
from stablegrasp.hardware.ur_arm import URArm
from stablegrasp.hardware.wrist_view import LOOK_DOWN
from stablegrasp.policy.agent import Action, Agent
from stablegrasp.policy.selection import Decision
from stablegrasp.primitive import Primitive
from stablegrasp.task.planner import TaskPlanner
from stablegrasp.task.real_workcell import RealWorkcell

OBJECTS = load_config("suspension")
TARGET = (-0.10, 0.0)
BOX = (0.02, 0.03)  # half side, height (m)
N = OBJECTS.heightmap.pixels
PLACE = pose_matrix(RobotSettings().place_pose)[:3, 3]


class MovingReceive(FakeReceive):
    def __init__(self):
        super().__init__()
        self.commanded = None  # base-frame TCP vector of the last linear move; None after a joint move

    def getActualTCPPose(self):
        return self.commanded if self.commanded is not None else super().getActualTCPPose()


class MovingControl(FakeControl):
    def moveJ(self, *args):
        self.receive.commanded = None
        return super().moveJ(*args)

    def moveL(self, vector, speed, acceleration):
        ok = super().moveL(vector, speed, acceleration)
        self.receive.commanded = list(vector)
        return ok


class BoxGripper:
    """The gripper's object detection: the fingers stop on a box when they close inside it."""

    def __init__(self, boxes):
        self.boxes, self.held, self.tcp, self.closed = boxes, None, None, 0

    def close_gripper(self):
        self.closed += 1
        x, y, z = self.tcp()[:3, 3]
        for box in self.boxes:
            if max(abs(x - box[0]), abs(y - box[1])) < BOX[0] and z < BOX[1]:
                self.boxes.remove(box)
                self.held = box
        return self.held is not None

    def open_gripper(self):
        if self.held is not None:
            self.boxes.append(tuple(self.tcp()[:2, 3]))
        self.held = None

    def opening_m(self):
        return 2 * BOX[0] if self.held else 0.085

    def object_detected(self):
        return self.held is not None


class BoxCamera:
    """The wrist camera (DepthCamera) over boxes on the table at z = 0, ray-cast."""

    intrinsics = Intrinsics(320, 240, 300.0, 300.0, 159.5, 119.5)

    def __init__(self, boxes, pose):
        self.boxes, self.pose = boxes, pose

    def capture(self):
        k = self.intrinsics
        u, v = np.meshgrid(np.arange(k.width), np.arange(k.height))
        pose = self.pose()
        rays = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones(u.shape)], axis=-1) @ pose[:3, :3].T
        depth = -pose[2, 3] / rays[..., 2]  # the table; depth along the optical axis (ray z = 1 there)
        for bx, by in self.boxes:
            t = (BOX[1] - pose[2, 3]) / rays[..., 2]
            x, y = pose[0, 3] + t * rays[..., 0], pose[1, 3] + t * rays[..., 1]
            on_top = (np.abs(x - bx) < BOX[0]) & (np.abs(y - by) < BOX[0])
            depth = np.where(on_top, np.minimum(depth, t), depth)
        return depth.astype(np.float32)


def _flange_T_camera():
    receive = MovingReceive()
    arm = URArm(RobotSettings(ip="x"), FakeControl(receive), receive, BoxGripper([]))
    view = np.eye(4)
    view[:3, :3], view[:3, 3] = LOOK_DOWN, (*TARGET, OBJECTS.camera.capture_height_m)
    return np.linalg.inv(arm.flange_pose()) @ view


def _devices(settings, boxes):
    receive = MovingReceive()
    control = MovingControl(receive)
    control.ik_solution = HOME
    gripper = BoxGripper(boxes)
    arm = URArm(settings, control, receive, gripper)
    gripper.tcp = arm.tcp_pose
    flange_T_camera = _flange_T_camera()
    camera = BoxCamera(boxes, lambda: arm.flange_pose() @ flange_T_camera)
    return RealCell(gripper, arm, camera, True), control


def _grasps_at(*pixels):
    """Agent.act that grasps at these heightmap pixels, one per call."""
    queue = list(pixels)

    def act(self, heightmap, **kw):
        decision = Decision(Primitive.GRASP, 0, *queue.pop(0), 0.5)
        return Action(decision, decision, 0.0, explored=False)

    return act


def test_the_planner_grasps_on_the_real_cell_holds_the_target_and_places_it(monkeypatch):
    boxes = [TARGET]
    cell, control = _devices(RobotSettings(ip="x"), boxes)
    workcell = RealWorkcell(cell.arm, cell.camera, CellConfig(robot=RobotSettings(ip="x")), OBJECTS,
                            _flange_T_camera(), TARGET)
    monkeypatch.setattr(Agent, "act", _grasps_at((3, 3), (N // 2, N // 2)))  # the bare table, then the target
    (report,) = TaskPlanner(workcell, Agent(OBJECTS), OBJECTS, log=lambda _: None).run()
    assert report.success and report.ended == "grasped and placed in the drop zone"
    assert [(s.executed, s.holding) for s in report.steps] == [(True, False), (True, True)]
    assert cell.gripper.closed == 2 and len(boxes) == 1
    np.testing.assert_allclose(boxes[0], PLACE[:2], atol=1e-6)  # put down in the drop zone
    assert {name for name, _ in control.moves()} == {"moveJ", "moveL"}


def test_a_view_the_arm_cannot_reach_ends_the_attempt_with_the_reason():
    cell, control = _devices(RobotSettings(ip="x"), [TARGET])
    control.ik_solution = None  # the controller finds no joints for the view
    workcell = RealWorkcell(cell.arm, cell.camera, CellConfig(robot=RobotSettings(ip="x")), OBJECTS,
                            _flange_T_camera(), TARGET)
    (report,) = TaskPlanner(workcell, Agent(OBJECTS), OBJECTS, log=lambda _: None).run()
    assert not report.success and report.actions == 0 and control.moves() == []
    assert report.ended.startswith("cannot view the target: no inverse kinematics solution")


def test_a_part_that_slips_out_during_the_lift_is_not_held():
    cell, _ = _devices(RobotSettings(ip="x"), [TARGET])
    workcell = RealWorkcell(cell.arm, cell.camera, CellConfig(robot=RobotSettings(ip="x")), OBJECTS,
                            _flange_T_camera(), TARGET)
    cell.gripper.object_detected = lambda: False  # after the lift the fingers have closed on nothing
    result = workcell.grasp(*TARGET, 0.01, 0.0)
    assert result.executed and result.object_detected and not result.holding


@pytest.fixture
def cell_files(tmp_path, monkeypatch):
    """cell.yaml, hand_eye.yaml and untrained weights; open_cell yields the fakes and records each opening."""
    from stablegrasp.hardware import real_cell

    Agent(OBJECTS).save(tmp_path / "weights.pt")
    save_hand_eye(tmp_path / "hand_eye.yaml", HandEyeResult(_flange_T_camera(), "park", np.zeros(3), np.zeros(3)), 3)
    opened, boxes = [], [TARGET]

    @contextlib.contextmanager
    def open_cell(cfg, require_hand_eye=True):
        cell, control = _devices(cfg.robot, boxes)
        opened.append(control)
        yield cell

    monkeypatch.setattr(real_cell, "open_cell", open_cell)

    def args(*extra, **sections):
        return ["real", "run", "--config", str(_cell(tmp_path, **sections)), "--policy", str(tmp_path / "weights.pt"),
                "--out", str(tmp_path / "out"), *extra]

    return args, opened, boxes, tmp_path / "out"


def test_real_run_grasps_and_places_the_target_through_the_planner(cell_files, monkeypatch, capsys):
    args, opened, boxes, out = cell_files
    monkeypatch.setattr(Agent, "act", _grasps_at((3, 3), (N // 2, N // 2)))
    assert main(args("--target-xy", *map(str, TARGET))) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["success"] and not run["dry_run"] and run["actions"] == run["grasps"] == 2
    assert [s["held"] for s in run["steps"]] == [False, True] and run["target_xy"] == list(TARGET)
    assert (out / "decision_00.png").is_file() and (out / "decision_01.png").is_file()
    np.testing.assert_allclose(boxes, [PLACE[:2]], atol=1e-6)
    assert "target grasped and placed: True" in capsys.readouterr().out


def test_a_dry_run_takes_one_decision_and_sends_no_motion(cell_files):
    args, opened, boxes, out = cell_files
    assert main(args("--dry-run", "--target-xy", *map(str, TARGET))) == 0
    (control,) = opened
    assert control.moves() == [] and boxes == [TARGET]  # nothing moved, nothing was grasped
    run = json.loads((out / "run.json").read_text())
    assert run["dry_run"] and run["actions"] == len(run["steps"]) == 1 and not run["success"]
    assert run["motions"][0]["kind"] == "move_joints"  # the view; then the primitive's, unless it was refused
    assert sorted(p.name for p in out.glob("decision_*.png")) == ["decision_00.png"]


def test_appearance_without_a_replay_s_class_target_is_refused_in_one_line(cell_files, capsys):
    args, opened, _, _ = cell_files
    assert main(args("--target", "cap", "--appearance", "somewhere")) == 2
    assert "--appearance names the taught cell for a replay's class target" in _one_error_line(capsys)
    assert main(["real", "run", "--replay", "no_such_recording", "--appearance", "somewhere"]) == 2
    assert "give --replay DIR and --target CLASS" in _one_error_line(capsys) and opened == []


def test_a_view_outside_the_workspace_is_refused_before_any_device_opens(cell_files, capsys):
    args, opened, _, _ = cell_files
    # HOME's TCP, where the camera views the target from, is 0.314 m above the table.
    robot = {"ip": "127.0.0.1", "workspace_max": [0.35, 0.35, 0.3]}
    assert main(args("--target-xy", *map(str, TARGET), robot=robot)) == 2
    err = _one_error_line(capsys)
    assert "outside the workspace box" in err and "nothing was opened" in err and opened == []


# -- a class target: the cell taught, then perception on the wrist camera's overview ---------------------

CLASS_RGB = {"cap": (200, 37, 30), "shaft": (28, 66, 160), "spring": (180, 150, 20)}  # the models' hues
TABLE_RGB = (120, 118, 110)


class ColourBoxCamera(BoxCamera):
    """BoxCamera with a colour image in the depth's pixels: grey table, box tops in ``paint[0]``."""

    def __init__(self, boxes, pose, paint):
        super().__init__(boxes, pose)
        self.paint = paint

    def capture_rgbd(self):
        depth = self.capture()
        rgb = np.zeros((*depth.shape, 3), np.uint8) + np.array(TABLE_RGB, np.uint8)
        rgb[depth < self.pose()[2, 3] - 1e-6] = self.paint[0]  # nearer than the table: a box's top
        return depth, rgb

    def stop(self):
        pass


@pytest.fixture
def taught_cell(cell_files, monkeypatch):
    """cell_files, with `real teach`'s arm and camera the same fakes; ``paint[0]`` colours every box."""
    from stablegrasp.hardware import real_cell, realsense, ur_arm

    args, opened, boxes, out = cell_files
    paint = [CLASS_RGB["cap"]]
    fake_open = real_cell.open_cell

    def devices(settings):
        cell, control = _devices(settings, boxes)
        cell.camera = ColourBoxCamera(boxes, cell.camera.pose, paint)
        control.stopScript = control.disconnect = cell.arm._receive.disconnect = lambda: None
        opened.append(control)
        return cell

    @contextlib.contextmanager
    def open_cell(cfg, require_hand_eye=True):
        with fake_open(cfg, require_hand_eye):
            yield devices(cfg.robot)

    teaching = {}
    monkeypatch.setattr(real_cell, "open_cell", open_cell)
    monkeypatch.setattr(ur_arm.URArm, "connect", classmethod(lambda cls, s, g: teaching.setdefault("cell", devices(s)).arm))
    monkeypatch.setattr(realsense, "RealSenseCamera", lambda *a: teaching.pop("cell").camera)
    config = args()[args().index("--config") + 1]
    return args, opened, boxes, out, paint, ["real", "teach", "--config", config]


def _teach(taught_cell, *classes):
    _, _, boxes, _, paint, teach = taught_cell
    kept = list(boxes)
    boxes.clear()
    assert main([*teach, "--empty"]) == 0
    boxes.extend(kept)
    for name in classes:
        paint[0] = CLASS_RGB[name]
        assert main([*teach, "--class", name]) == 0
    paint[0] = CLASS_RGB["cap"]


def test_real_run_finds_a_taught_class_in_the_overview_and_grasps_it(taught_cell, monkeypatch, capsys):
    args, opened, boxes, out, _, _ = taught_cell
    _teach(taught_cell, "cap", "shaft", "spring")
    assert "every class taught" in capsys.readouterr().out
    monkeypatch.setattr(Agent, "act", _grasps_at((N // 2, N // 2)))
    assert main(args("--target", "cap")) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["success"] and run["target_class"] == "cap" and run["actions"] == 1
    np.testing.assert_allclose(run["center_xy"], TARGET, atol=0.01)  # where perception put the box
    np.testing.assert_allclose(boxes, [PLACE[:2]], atol=1e-6)


def test_teaching_the_empty_cell_keeps_the_colours_and_starts_afresh_for_another_set(taught_cell, capsys):
    from stablegrasp.perception.teaching import read_appearance

    args, _, _, out, _, teach = taught_cell
    _teach(taught_cell, "cap")
    folder = out.parent / "appearance"
    assert main([*teach, "--empty"]) == 0 and "kept the colours of cap (teach" in capsys.readouterr().out
    assert read_appearance(folder, "suspension").missing(["cap", "shaft"]) == ["shaft"]
    args(objects="ycb")  # the same cell.yaml, now for ycb
    assert main([*teach, "--empty"]) == 0
    assert "taught for suspension: starting afresh for ycb" in capsys.readouterr().out
    assert read_appearance(folder, "ycb").colours == {}


def test_a_class_target_on_an_untaught_cell_is_refused_before_any_device_opens(taught_cell, capsys):
    args, opened, _, _, _, teach = taught_cell
    assert main(args("--target", "cap")) == 2
    assert "teach the empty cell first" in _one_error_line(capsys) and opened == []
    assert main([*teach, "--class", "cap"]) == 2  # a colour needs the empty cell to tell the part from
    assert "teach the empty cell first" in _one_error_line(capsys) and opened == []
    _teach(taught_cell, "cap")
    opened.clear()
    capsys.readouterr()
    assert main(args("--target", "cap")) == 2
    assert "has not been taught shaft, spring" in _one_error_line(capsys) and opened == []
    for command in (args("--target", "gear"), [*teach, "--class", "gear"]):
        assert main(command) == 2
        assert "not a class of the object set suspension (cap, shaft, spring)" in _one_error_line(capsys)
    assert opened == []
    # The same cell.yaml, now with depth aligned to the infrared stream: no colour image to perceive.
    for command in (args("--target", "cap", camera={"align_to": "depth"}), [*teach, "--empty"]):
        assert main(command) == 2
        assert "needs the wrist camera's colour image: set camera.align_to: color" in _one_error_line(capsys)
    assert opened == []
