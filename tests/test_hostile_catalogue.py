"""Issue 13's catalogue of hostile inputs: each bad input a new user tried, one parameter an item.

The promise: every bad input gets exactly one clear line on stderr and exit code 2 from
``stablegrasp.cli.main.main(argv)``, never a traceback and never silence, and output paths are checked
before the work starts. Each parameter meets its input as a user would: on the command line, or as a
file (settings, cell config, case file, mesh folder, checkpoint) given to the option that reads it.
docs/hostile-inputs.md lists every item.

stderr is read at the file-descriptor level (capfd), so that what C code (MuJoCo) prints counts too.
No parameter trains or runs an episode: each must be refused within ``WORK_STARTED_S`` seconds, or it
has taken a bad value for a good one and started the work.
"""

from __future__ import annotations

import math
import shutil
import signal
import socket
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from stablegrasp.cli.main import main
from stablegrasp.errors import UserError
from stablegrasp.world.objects.blocks import DEFAULT_MESH_DIR

WORK_STARTED_S = 20
VPG = DEFAULT_MESH_DIR.parent.parent  # the shipped copy of VPG's data: meshes, frames.json, goals.json, cases
SHIPPED_CASE = str(VPG / "test-cases" / "test-10-obj-00.txt")
HOME = [-1.571, -1.571, 1.571, -1.571, -1.571, 0.0]  # joints inside the default limits
CASE_LINE = "0.obj 0.3 0.5 0.6 -0.45 0.02 0.025 0.3 -0.2 1.1\n"
LONG = "n" * 300  # a name longer than the 255 bytes a Linux file name may have
BINARY = bytes(range(256))
NAN, INF = math.nan, math.inf


class _Files:
    """What a user hands the commands, made in ``tmp_path``; paths are returned as strings."""

    def __init__(self, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
        self.tmp, self.monkeypatch = tmp_path, monkeypatch

    def __call__(self, name: str) -> str:
        return str(self.tmp / name)

    def write(self, name: str, content: str | bytes) -> str:
        (self.tmp / name).write_bytes(content if isinstance(content, bytes) else content.encode())
        return self(name)

    def cell(self, poses: list | None = None, **sections: dict) -> str:
        """A cell config whose devices cannot be reached (127.0.0.1, a free port), beside its calibration poses."""
        with socket.create_server(("127.0.0.1", 0)) as s:
            port = s.getsockname()[1]
        raw = {"robot": {"ip": "127.0.0.1"}, "gripper": {"port": port, "timeout_s": 0.3}}
        for key, values in sections.items():
            raw[key] = {**raw.get(key, {}), **values}
        self.write("calibration_poses.yaml", yaml.safe_dump(poses or [HOME] * 3))
        return self.write("cell.yaml", yaml.safe_dump(raw))

    def with_camera(self) -> str:
        """A cell config, with a RealSense on the bus (tests/test_hardware_realsense.py's fake)."""
        from test_hardware_realsense import fake_rs

        from stablegrasp.hardware import realsense

        self.monkeypatch.setattr(realsense, "import_pyrealsense2", lambda: fake_rs(["123"], []))
        return self.cell()

    def mesh_dir(self, block_0: bytes) -> str:
        """The shipped blocks and their frames.json, with 0.obj replaced by ``block_0``."""
        shutil.copytree(DEFAULT_MESH_DIR, self.tmp / "meshes")
        shutil.copy(VPG / "frames.json", self.tmp / "meshes")
        self.write("meshes/0.obj", block_0)
        return self("meshes")

    def a_folder(self) -> str:
        (self.tmp / "results").mkdir(exist_ok=True)
        return self("results")

    def read_only(self) -> Path:
        """A folder no file can be created in: mode 555, or /sys where the tests run as root (who writes anyway)."""
        folder = self.tmp / "read-only"
        folder.mkdir(exist_ok=True)
        folder.chmod(0o555)
        try:
            (folder / "trial").touch()
        except OSError:
            return folder
        (folder / "trial").unlink()
        return Path("/sys")

    def checkpoint_without_state(self) -> str:
        import torch

        from stablegrasp.learning.checkpoint import CHECKPOINT_FORMAT

        (self.tmp / "run").mkdir()
        torch.save({"format": CHECKPOINT_FORMAT, "settings": {}}, self.tmp / "run" / "checkpoint.pt")
        return self("run")

    def resume_cut_off_log(self) -> int:
        """What ``train --resume`` first does to the log of a run killed mid-line (the loader alone: no training)."""
        from stablegrasp.learning.progress import truncate_log

        log = self.tmp / "actions.jsonl"
        log.write_text('{"step": 1}\n{"step": 2}\n{"step": 3, "pha')
        truncate_log(log, 2)  # the checkpoint's step
        assert log.read_text() == '{"step": 1}\n{"step": 2}\n'
        return 0  # the run goes on


def item(id: str, build, message: str | None, code: int = 2):
    """``build(files)``: argv for main, or a loader returning an exit code. ``message``: a piece of the one
    line on stderr (None: any one line)."""
    return pytest.param(build, message, code, id=id)


# -- outputs: folders given as --out, result files given as --json / --save / --out ----------------

FOLDER_OUT = {
    "train": lambda f: ["train", "--objects", "suspension", "--method", "ours", "--steps", "1", "--quiet"],
    "demo": lambda f: ["demo", "--objects", "suspension", "--no-gif"],
    "benchmark": lambda f: ["benchmark", "--objects", "teeth", "--variants", "vpg", "--steps", "2", "--episodes", "1",
                            "--workers", "0", "--quiet"],
    "record": lambda f: ["record", "--objects", "teeth", "--seeds", "0"],
    "real-record": lambda f: ["real", "record", "--config", f.cell()],
    "real-run": lambda f: ["real", "run", "--dry-run", "--config", f.cell(), "--target-xy", "0", "0"],
    "real-check": lambda f: ["real", "check", "--camera-only", "--config", f.with_camera()],
    "real-calibrate": lambda f: ["real", "calibrate", "--config", f.cell()],
}
BAD_FOLDERS = {
    "on-an-existing-file": (lambda f: f.write("a_file.txt", "x\n"), "is a file, not a folder"),
    "under-a-file": (lambda f: f.write("a_file.txt", "x\n") + "/run", "is a file, not a folder"),
    "read-only": (lambda f: str(f.read_only() / "run"), "is not writable"),
}
FILE_OUT = {
    "evaluate-json": (lambda f: ["evaluate", "--objects", "suspension", "--policy", "pretrained", "--episodes", "1",
                                 "--quiet", "--json"], ".json"),
    "bench-json": (lambda f: ["bench", "sim", "--repeats", "1", "--json"], ".json"),
    "calibrate-entropy-json": (lambda f: ["calibrate-entropy", "--objects", "suspension", "--scenes", "2", "--json"],
                               ".json"),
    "calibrate-entropy-out": (lambda f: ["calibrate-entropy", "--objects", "suspension", "--scenes", "2", "--out"],
                              ".png"),
    "scene-save": (lambda f: ["scene", "--objects", "blocks", "--save"], ".png"),
    "scene-json": (lambda f: ["scene", "--objects", "blocks", "--save", f("s.png"), "--json"], ".json"),
    "demo-json": (lambda f: ["demo", "--objects", "suspension", "--no-gif", "--out", f("demo"), "--json"], ".json"),
}
BAD_FILES = {
    "on-a-folder": (lambda f, suffix: f.a_folder(), "is a folder, not a file"),
    "in-a-read-only-folder": (lambda f, suffix: str(f.read_only() / ("result" + suffix)), "is not writable"),
    "in-proc": (lambda f, suffix: "/proc/result" + suffix, "/proc is not writable"),
}
OUTPUTS = [
    *(item(f"{name}-out-{kind}", lambda f, c=command, v=value: [*c(f), "--out", v(f)], message)
      for kind, (value, message) in BAD_FOLDERS.items() for name, command in FOLDER_OUT.items()),
    *(item(f"{name}-{kind}", lambda f, c=command, s=suffix, v=value: [*c(f), v(f, s)],
           "give a .png file name" if (name, kind) == ("scene-save", "on-a-folder") else message)
      for kind, (value, message) in BAD_FILES.items() for name, (command, suffix) in FILE_OUT.items()),
]

# -- 300-character names ---------------------------------------------------------------------------

LONG_OUTPUTS = {
    "evaluate-json": lambda f: ["evaluate", "--objects", "suspension", "--policy", "pretrained", "--episodes", "1",
                                "--quiet", "--json", f(LONG + ".json")],
    "bench-json": lambda f: ["bench", "sim", "--repeats", "1", "--json", f(LONG + ".json")],
    "calibrate-entropy-out": lambda f: ["calibrate-entropy", "--objects", "suspension", "--scenes", "2", "--out",
                                        f(LONG + ".png")],
    "scene-save": lambda f: ["scene", "--objects", "blocks", "--save", f(LONG + ".png")],
    "train-out": lambda f: ["train", "--objects", "suspension", "--method", "ours", "--steps", "1", "--out", f(LONG)],
    "demo-out": lambda f: ["demo", "--objects", "suspension", "--no-gif", "--out", f(LONG)],
    "record-out": lambda f: ["record", "--objects", "teeth", "--seeds", "0", "--out", f(LONG)],
}
LONG_INPUTS = {
    "objects": lambda f: ["scene", "--objects", f(LONG + ".yaml"), "--save", f("s.png")],
    "evaluate-cases": lambda f: ["evaluate", "--objects", "blocks", "--policy", "pretrained", "--cases",
                                 f(LONG + ".txt")],
    "scene-case": lambda f: ["scene", "--objects", "blocks", "--case", f(LONG + ".txt"), "--save", f("s.png")],
    "policy": lambda f: ["evaluate", "--objects", "suspension", "--policy", f(LONG)],
    "goals": lambda f: ["evaluate", "--objects", "blocks", "--policy", "pretrained", "--cases", SHIPPED_CASE,
                        "--goals", f(LONG + ".json")],
    "mesh-dir": lambda f: ["scene", "--objects", "blocks", "--case", SHIPPED_CASE, "--mesh-dir", f(LONG),
                           "--save", f("s.png")],
    "config": lambda f: ["real", "check", "--config", f(LONG + ".yaml")],
    "replay": lambda f: ["real", "run", "--replay", f(LONG), "--out", f("out")],
    "recorded": lambda f: ["real", "calibrate", "--config", f.cell(), "--recorded", f(LONG + ".yaml")],
}
LONG_NAMES = [
    *(item(f"long-name-{name}", build, "longer than 255") for name, build in LONG_OUTPUTS.items()),
    *(item(f"long-name-{name}", build, "file name too long") for name, build in LONG_INPUTS.items()),
]

# -- negative seeds --------------------------------------------------------------------------------

SEEDS = {
    "demo": lambda f: ["demo", "--objects", "suspension", "--no-gif", "--out", f("demo"), "--seed", "-1"],
    "train": lambda f: ["train", "--objects", "suspension", "--method", "ours", "--out", f("run"), "--seed", "-1"],
    "evaluate": lambda f: ["evaluate", "--objects", "suspension", "--policy", "pretrained", "--seed", "-1"],
    "benchmark": lambda f: ["benchmark", "--out", f("bench"), "--seed", "-1"],
    "scene": lambda f: ["scene", "--objects", "blocks", "--save", f("s.png"), "--seed", "-1"],
    "record": lambda f: ["record", "--objects", "teeth", "--out", f("rec"), "--seeds", "-1"],
    "bench": lambda f: ["bench", "sim", "--repeats", "1", "--seed", "-1"],
}
NEGATIVE_SEEDS = [
    item(f"negative-seed-{name}", build, "seed") for name, build in SEEDS.items()
]

# -- settings files (--objects FILE), cell configs (real ... --config), block meshes (--mesh-dir) -----

SETTINGS = {  # id: (YAML after `base: suspension`, message)
    "resolution-nan": ("heightmap: {resolution_m: .nan}", "resolution_m must be a finite number"),
    "size-inf": ("heightmap: {size_m: .inf}", "size_m must be a finite number"),
    "20m-box": ("heightmap: {size_m: 20.0}", "8000 pixels a side; at most 512"),
    "entropy-threshold-nan": ("entropy: {threshold: .nan}", "threshold must be a finite number"),
    "hfov-400": ("camera: {hfov_deg: 400}", "hfov_deg must be < 170"),
    "epsilon-decay-negative": ("learning: {epsilon_decay_steps: -5}", "epsilon_decay_steps must be >= 0"),
    "phase1-window-0": ("learning: {phase1_window: 0}", "phase1_window must be > 0"),
    "grasp-depth-negative": ("primitive: {grasp_depth_m: -0.01}", "grasp_depth_m must be 0 to 0.1 m"),
    "push-height-100": ("primitive: {push_height_m: 100}", "push_height_m must be 0 to 0.1 m"),
}
CELLS = {  # id: (sections, message)
    "robot-ip-5000-chars": ({"robot": {"ip": "1" * 5000}}, "robot.ip must be an IP address or a host name"),
    "gripper-host-5000-chars": ({"gripper": {"host": "a" * 5000}}, "gripper.host must be an IP address or a host name"),
    "gripper-timeout-inf": ({"gripper": {"timeout_s": INF}}, "timeout_s must be a finite number"),
    "workspace-min-nan": ({"robot": {"workspace_min": [NAN, 0, 0]}}, "workspace_min[0] must be a finite number"),
    "base-pose-nan": ({"robot": {"base_pose": [0, -0.5, 0, NAN, 0, 0]}}, "base_pose[3] must be a finite number"),
    "place-pose-outside": ({"robot": {"place_pose": [2.0, 0, 0.2, 3.14, 0, 0]}}, "outside the workspace"),
}
MESHES = {  # id: (0.obj's bytes, message)
    "empty": (b"", "not a solid mesh"),
    "text": (b"this is not a mesh\n", "not a solid mesh"),
    "random-bytes": (np.random.default_rng(13).bytes(300), "not a solid mesh"),  # once: "install charset_normalizer"
}
FILES = [
    *(item(f"settings-{name}",
           lambda f, t=text: ["scene", "--objects", f.write("mine.yaml", f"base: suspension\n{t}\n"),
                              "--save", f("s.png")],
           message)
      for name, (text, message) in SETTINGS.items()),
    item("settings-binary", lambda f: ["scene", "--objects", f.write("mine.yaml", BINARY), "--save", f("s.png")],
         "not a text file"),
    item("settings-empty-yaml", lambda f: ["scene", "--objects", f.write("mine.yaml", ""), "--save", f("s.png")],
         "say which set it starts from with `base: SET`"),
    *(item(f"cell-{name}", lambda f, s=sections: ["real", "check", "--config", f.cell(**s), "--out", f("out")],
           message)
      for name, (sections, message) in CELLS.items()),
    item("cell-binary", lambda f: ["real", "check", "--config", f.write("cell.yaml", BINARY)], "not a text file"),
    item("case-binary", lambda f: ["evaluate", "--objects", "blocks", "--policy", "pretrained", "--cases",
                                   f.write("case.txt", BINARY)], "not a text file"),
    *(item(f"mesh-{name}", lambda f, b=block: ["scene", "--objects", "blocks", "--case", f.write("case.txt", CASE_LINE),
                                               "--mesh-dir", f.mesh_dir(b), "--save", f("s.png")], message)
      for name, (block, message) in MESHES.items()),
]

# -- the rest, one at a time -----------------------------------------------------------------------

CATALOGUE = [
    *FILES,
    *OUTPUTS,
    *LONG_NAMES,
    *NEGATIVE_SEEDS,
    item("checkpoint-tag-without-state", lambda f: ["train", "--objects", "suspension", "--method", "ours", "--steps",
                                                    "1", "--resume", "--out", f.checkpoint_without_state()],
         "not a stablegrasp checkpoint"),
    item("resume-cut-off-log-line", lambda f: f.resume_cut_off_log, "dropped its cut-off last line", code=0),
    item("real-run-target-xy-nan-inf", lambda f: ["real", "run", "--dry-run", "--config", f.cell(), "--out", f("out"),
                                                  "--target-xy", "nan", "inf"], "inside the workspace"),
    item("real-run-target-xy-100", lambda f: ["real", "run", "--dry-run", "--config", f.cell(), "--out", f("out"),
                                              "--target-xy", "100", "-100"], "inside the workspace"),
    item("real-run-target-class", lambda f: ["real", "run", "--dry-run", "--config", f.cell(), "--out", f("out"),
                                             "--target", "spring"], "teach the empty cell first"),
    item("real-run-target-unknown-class", lambda f: ["real", "run", "--dry-run", "--config", f.cell(), "--out", f("out"),
                                                     "--target", "gear"], "not a class of the object set suspension"),
    item("real-teach-class-untaught", lambda f: ["real", "teach", "--config", f.cell(), "--class", "cap"],
         "teach the empty cell first"),
    item("real-calibrate-method-bogus", lambda f: ["real", "calibrate", "--config", f.cell(), "--out", f("out"),
                                                   "--method", "bogus"], "unknown hand-eye method 'bogus'"),
    item("real-calibrate-pose-99", lambda f: ["real", "calibrate", "--config", f.cell([HOME, [99.0, 0, 0, 0, 0, 0]]),
                                              "--out", f("out")], "outside robot.joint_lower/joint_upper"),
    item("evaluate-cases-without-goals", lambda f: ["evaluate", "--objects", "blocks", "--policy", "pretrained",
                                                    "--cases", f.write("mine.txt", CASE_LINE)],
         "assets/vpg/goals.json: no goal for case mine.txt"),
    item("evaluate-case-on-another-set", lambda f: ["evaluate", "--objects", "teeth", "--policy", "pretrained",
                                                    "--cases", SHIPPED_CASE], "VPG's test cases hold blocks"),
    item("scene-case-on-another-set", lambda f: ["scene", "--objects", "teeth", "--case", SHIPPED_CASE,
                                                 "--save", f("s.png")], "--case holds VPG blocks"),
    item("case-pose-1e300-x", lambda f: ["scene", "--objects", "blocks", "--save", f("s.png"), "--case",
                                         f.write("case.txt", CASE_LINE + "4.obj 0.3 0.5 0.6 1e300 0.02 0.025 0 0 0\n")],
         "position must lie within 10 m of VPG's origin"),
    item("case-pose-1e300-z", lambda f: ["scene", "--objects", "blocks", "--save", f("s.png"), "--case",
                                         f.write("case.txt", "0.obj 0.3 0.5 0.6 -0.45 0.02 1e300 0.3 -0.2 1.1\n")],
         "position must lie within 10 m of VPG's origin"),
]


@pytest.mark.parametrize("build, message, code", CATALOGUE)
def test_hostile_input(build, message, code, tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)  # default outputs (runs/demo, real_out) land here
    action = build(_Files(tmp_path, monkeypatch))
    capfd.readouterr()

    def work_started(signum, frame):
        pytest.fail(f"still running after {WORK_STARTED_S} s: the bad input was taken for a good one")

    previous = signal.signal(signal.SIGALRM, work_started)
    signal.alarm(WORK_STARTED_S)
    try:
        if callable(action):  # a loader: its UserError is what main would print
            try:
                got = action()
            except UserError as exc:
                print(f"error: {exc}", file=sys.stderr)
                got = 2
        else:
            try:
                got = main(action)
            except SystemExit as exc:  # argparse's own errors
                got = exc.code
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    err = capfd.readouterr().err
    lines = err.strip().splitlines()
    assert got == code, f"exit {got}, stderr {lines[-3:]}"
    assert len(lines) == 1 and "Traceback" not in err, lines[:5]
    assert message is None or message in lines[0], lines[0]
