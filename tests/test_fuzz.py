"""Hostile input, property-based (Hypothesis): every input is accepted or refused with one line.

Readers (settings, ``--set``, case and goals files, block meshes, cell configs, recordings) must return or raise
:class:`UserError` with a one-line message, never another exception. The command line must answer a
bad value with exit code 2 and one line on stderr before any work starts (a command that is still
running after ``WORK_STARTED_S`` has taken a bad value for a good one).

Fast in ``make test`` (``FUZZ_EXAMPLES`` examples per property); a longer run:
``STABLEGRASP_FUZZ_EXAMPLES=2000 .venv/bin/python -m pytest tests/test_fuzz.py``.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import shutil
import signal
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stablegrasp.cli.main import main
from stablegrasp.config import OBJECT_SETS, ObjectSetConfig, config_to_dict, load_config
from stablegrasp.errors import UserError
from stablegrasp.geometry.heightmap import Intrinsics
from stablegrasp.hardware.cell_config import CellConfig, load_cell_config
from stablegrasp.recording import INDEX, Header, RecordingWriter, read_recording
from stablegrasp.world.objects.blocks import block_model
from stablegrasp.world.objects.vpg_cases import read_case, read_goals

FUZZ_EXAMPLES = int(os.environ.get("STABLEGRASP_FUZZ_EXAMPLES", "25"))
WORK_STARTED_S = 15  # seconds
EXAMPLE = Path(__file__).resolve().parents[1] / "docs" / "cell.example.yaml"

fuzz = settings(max_examples=FUZZ_EXAMPLES, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# Values no setting should take silently: non-finite, huge, negative, of the wrong type.
hostile_scalars = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, -1, 0, 1e9, "", "x" * 5000, None, True, [], {}]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**12), max_value=10**12),
    st.text(max_size=30),
)
yaml_values = st.recursive(hostile_scalars, lambda inner: st.lists(inner, max_size=4)
                           | st.dictionaries(st.text(max_size=8), inner, max_size=3), max_leaves=8)


def _schema(tree: dict, prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    """Every leaf key path of a nested mapping."""
    out = []
    for key, value in tree.items():
        out += _schema(value, (*prefix, key)) if isinstance(value, dict) and value else [(*prefix, key)]
    return out


SETTINGS_KEYS = _schema(config_to_dict(load_config("suspension")))
CELL_RAW = yaml.safe_load(EXAMPLE.read_text())
CELL_KEYS = _schema(CELL_RAW)


def _assign(tree: dict, path: tuple[str, ...], value) -> dict:
    out = json.loads(json.dumps(tree))  # a deep copy of plain data
    target = out
    for key in path[:-1]:
        if not isinstance(target.get(key), dict):
            target[key] = {}
        target = target[key]
    target[path[-1]] = value
    return out


def _refused_in_one_line(call) -> None:
    """``call()`` returns, or raises a UserError whose message is one line."""
    try:
        call()
    except UserError as exc:
        message = str(exc)
        assert message and "\n" not in message.strip(), message


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


def _write(folder: Path, name: str, content: str | bytes) -> Path:
    path = folder / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return path


# -- readers ---------------------------------------------------------------------------------------

@fuzz
@given(base=st.sampled_from([*OBJECT_SETS, "nosuch", None]),
       changes=st.lists(st.tuples(st.sampled_from(SETTINGS_KEYS), yaml_values), max_size=3),
       junk=st.dictionaries(st.text(max_size=8), yaml_values, max_size=2))
def test_settings_files_load_or_are_refused_in_one_line(folder, base, changes, junk):
    raw: dict = {"base": base} if base is not None else {}
    for path, value in changes:
        raw = _assign(raw, path, value)
    raw.update(junk)
    file = _write(folder, "settings.yaml", yaml.safe_dump(raw, allow_unicode=True))
    _refused_in_one_line(lambda: load_config(str(file)))


@fuzz
@given(content=st.one_of(st.binary(max_size=200), st.text(max_size=200)))
def test_any_bytes_as_settings_are_refused_in_one_line(folder, content):
    file = _write(folder, "bytes.yaml", content)
    _refused_in_one_line(lambda: load_config(str(file)))


@fuzz
@given(overrides=st.lists(st.one_of(
    st.builds(lambda key, value: f"{'.'.join(key)}={value}", st.sampled_from(SETTINGS_KEYS),
              st.one_of(st.sampled_from([".nan", ".inf", "-1", "1e300", "[1, 2]", "{a: 1}", "'x'", ":", "[", ""]),
                        st.text(max_size=12))),
    st.text(max_size=30)), max_size=3))
def test_set_overrides_apply_or_are_refused_in_one_line(overrides):
    def load():
        cfg = load_config("teeth", overrides)
        assert isinstance(cfg, ObjectSetConfig)

    _refused_in_one_line(load)


case_line = st.one_of(
    st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.text(max_size=5)),
             min_size=9, max_size=9).map(lambda f: " ".join(["blocks/0.obj", *f])),
    st.text(max_size=60),
)


@fuzz
@given(content=st.one_of(st.lists(case_line, max_size=6).map("\n".join), st.binary(max_size=200)))
def test_case_files_read_or_are_refused_in_one_line(folder, content):
    file = _write(folder, "case.txt", content)
    _refused_in_one_line(lambda: read_case(file))


@fuzz
@given(content=st.one_of(st.binary(max_size=100), st.text(max_size=100),
                         st.recursive(hostile_scalars, lambda i: st.dictionaries(st.text(max_size=6), i, max_size=3),
                                      max_leaves=6).map(lambda v: json.dumps({"goals": v}, allow_nan=True))))
def test_goals_files_read_or_are_refused_in_one_line(folder, content):
    file = _write(folder, "goals.json", content)
    _refused_in_one_line(lambda: read_goals(file))


obj_text = st.lists(st.one_of(
    st.tuples(st.floats(allow_nan=True, allow_infinity=True, width=32),
              st.floats(-1, 1, width=32), st.floats(-1, 1, width=32)).map(lambda v: "v " + " ".join(map(repr, v))),
    st.tuples(st.integers(-2, 5), st.integers(-2, 5), st.integers(-2, 5)).map(lambda f: f"f {f[0]} {f[1]} {f[2]}"),
    st.text(max_size=20),
), max_size=8).map("\n".join)


@fuzz
@given(content=st.one_of(st.binary(max_size=200), obj_text))
def test_block_meshes_load_or_are_refused_in_one_line(folder, content):
    # At most 4 vertices: a mesh that loads is convex, so no decomposition runs here.
    file = _write(folder, "m.obj", content)
    _refused_in_one_line(lambda: block_model(file, {"m": np.eye(3)}))


@fuzz
@given(changes=st.lists(st.tuples(st.sampled_from(CELL_KEYS), yaml_values), min_size=1, max_size=3))
def test_cell_configs_load_or_are_refused_in_one_line(folder, changes):
    raw = CELL_RAW
    for path, value in changes:
        raw = _assign(raw, path, value)
    file = _write(folder, "cell.yaml", yaml.safe_dump(raw, allow_unicode=True))

    def load():
        assert isinstance(load_cell_config(file), CellConfig)

    _refused_in_one_line(load)


@fuzz
@given(content=st.binary(max_size=200))
def test_any_bytes_as_cell_config_are_refused_in_one_line(folder, content):
    file = _write(folder, "cellbytes.yaml", content)
    _refused_in_one_line(lambda: load_cell_config(file))


@pytest.fixture(scope="module")
def recording(folder) -> Path:
    """A good recording of two frames (a camera 0.45 m above the table, looking down), one with colour."""
    pose = np.array([[1.0, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 0.45], [0, 0, 0, 1]])
    writer = RecordingWriter(folder / "recording", Header("suspension", Intrinsics(32, 24, 40.0, 40.0, 15.5, 11.5), 0.0, None))
    writer.add(np.full((24, 32), 0.45, np.float32), pose, target_xy=(0.0, 0.0), rgb=np.zeros((24, 32, 3), np.uint8))
    writer.add(np.full((24, 32), 0.44, np.float32), pose)
    return folder / "recording"


def _load_all(path: Path) -> None:
    rec = read_recording(path)
    for frame in rec.frames:
        rec.depth_m(frame)
        rec.rgb(frame)


@fuzz
@given(data=st.data(),
       content=st.one_of(st.none(), st.binary(max_size=200), st.text(max_size=200)),
       damage=st.sampled_from([None, "remove", "truncate", "garbage"]),
       victim=st.sampled_from(["frame_0000_depth.npy", "frame_0000_rgb.png", "frame_0001_depth.npy"]))
def test_recordings_load_or_are_refused_in_one_line(folder, recording, data, content, damage, victim):
    work = folder / "recording_fuzz"
    shutil.rmtree(work, ignore_errors=True)
    shutil.copytree(recording, work)
    raw = json.loads((work / INDEX).read_text())
    paths = (_schema(raw) + [("frames", i, key) for i, f in enumerate(raw["frames"]) for key in f]
             + [("frames", 0, "world_T_camera", r, c) for r in range(4) for c in range(4)])
    for path, value in data.draw(st.lists(st.tuples(st.sampled_from(paths), yaml_values), max_size=3), label="changes"):
        target = raw
        with contextlib.suppress(TypeError, KeyError, IndexError):  # an earlier change replaced the path's parent
            for key in path[:-1]:
                target = target[key]
            target[path[-1]] = value
    _write(work, INDEX, json.dumps(raw, allow_nan=True) if content is None else content)
    file = work / victim
    if damage == "remove":
        file.unlink()
    elif damage == "truncate":
        file.write_bytes(file.read_bytes()[:60])
    elif damage == "garbage":
        file.write_bytes(bytes(range(256)) * 3)
    _refused_in_one_line(lambda: _load_all(work))


# -- the command line ------------------------------------------------------------------------------

def _files(folder: Path) -> dict[str, Path]:
    """Hostile files and folders, made once."""
    made = {
        "binary": _write(folder, "binary.yaml", bytes(range(256))),
        "empty": _write(folder, "empty.yaml", ""),
        "no_base": _write(folder, "nobase.yaml", "heightmap:\n  resolution_m: 0.003\n"),
        "nan_set": _write(folder, "nanset.yaml", "base: teeth\nentropy:\n  threshold: .nan\n"),
        "regular": _write(folder, "regular.txt", "just a file\n"),
        "cell_nan": _write(folder, "cellnan.yaml", EXAMPLE.read_text().replace("workspace_min: [-0.35", "workspace_min: [.nan")),
    }
    made["dir"] = folder / "a_folder"
    made["dir"].mkdir(exist_ok=True)
    return made


def _bad_values(files: dict[str, Path]) -> dict[str, list[list[str]]]:
    """For each option, values it must refuse (each a list of argv words)."""
    missing = str(files["dir"] / "missing" / "nothing.here")
    under_file = str(files["regular"] / "x.json")
    long_name = str(files["dir"] / ("x" * 300 + ".json"))
    ints = [["-3"], ["abc"], ["1.5"], ["nan"], ["9" * 30]]
    outputs = [[str(files["dir"])], [under_file], ["/proc/stablegrasp/x.json"], [long_name]]
    return {
        "--objects": [["nosuch"], [str(files["binary"])], [str(files["empty"])], [str(files["no_base"])],
                      [str(files["nan_set"])], [missing + ".yaml"], ["x" * 300]],
        "--seed": [["-1"], ["abc"], ["1.5"], ["nan"], ["9" * 30]],
        "--steps": ints, "--episodes": ints, "--scenes": ints, "--targets": ints, "--repeats": ints,
        "--eval-episodes": ints, "--eval-every": [["-5"], ["abc"]], "--workers": [["-1"], ["abc"]],
        "--entropy-threshold": [["nan"], ["inf"], ["-1"], ["abc"]],
        "--json": outputs, "--save": [[str(files["dir"])], [under_file], [long_name]],
        "--out": [[str(files["regular"])], [under_file], ["/proc/stablegrasp/run"]],
        "--policy": [[missing], [str(files["binary"])], [str(files["dir"])]],
        "--cases": [[missing], [str(files["binary"])], [str(files["empty"])]],
        "--case": [[missing], [str(files["binary"])], [str(files["empty"])]],
        "--mesh-dir": [[missing], [str(files["regular"])]],
        "--goals": [[missing], [str(files["binary"])]],
        "--set": [["a"], ["=1"], ["heightmap.resolution_m=.nan"], ["heightmap.pixels=100000"], ["nosuch.key=1"],
                  ["camera.hfov_deg=400"], ["learning.phase1_window=0"]],
        "--config": [[missing], [str(files["binary"])], [str(files["empty"])], [str(files["cell_nan"])]],
        "--target-xy": [["nan", "inf"], ["100", "-100"]],
        "--method": [["bogus"]],
        "--seeds": [["-1"], ["abc"], ["3-1"], [""], ["0-99999"], ["9" * 30]],
        "--frames": ints,
        "--replay": [[missing], [str(files["binary"])], [str(files["regular"])], [str(files["dir"])]],
    }


def _commands(folder: Path, recording: Path) -> dict[str, list[str]]:
    """A runnable command line per sub-command: the bad value is added to it."""
    return {
        "demo": ["demo", "--objects", "teeth", "--out", str(folder / "demo"), "--no-gif"],
        "train": ["train", "--objects", "teeth", "--method", "vpg", "--steps", "2", "--out", str(folder / "run")],
        "evaluate": ["evaluate", "--objects", "teeth", "--policy", "pretrained", "--episodes", "1"],
        "benchmark": ["benchmark", "--out", str(folder / "bench"), "--objects", "teeth", "--variants", "vpg",
                      "--steps", "2", "--episodes", "1", "--workers", "0"],
        "scene": ["scene", "--objects", "teeth", "--save", str(folder / "scene.png")],
        "calibrate-entropy": ["calibrate-entropy", "--objects", "teeth", "--scenes", "1"],
        "train-perception": ["train-perception", "--objects", "teeth", "--scenes", "10", "--epochs", "1",
                             "--out", str(folder / "perception")],
        "real calibrate": ["real", "calibrate", "--config", str(EXAMPLE)],
        "real run": ["real", "run", "--dry-run", "--config", str(EXAMPLE), "--target-xy", "0", "0"],
        "real teach": ["real", "teach", "--config", str(EXAMPLE), "--empty"],
        "record": ["record", "--objects", "teeth", "--seeds", "0", "--out", str(folder / "rec")],
        "real record": ["real", "record", "--config", str(EXAMPLE), "--out", str(folder / "realrec")],
        "real run --replay": ["real", "run", "--replay", str(recording), "--out", str(folder / "replay")],
    }


def _options(command: list[str]) -> set[str]:
    from stablegrasp.cli.main import build_parser

    parser = build_parser()
    for word in command[: 2 if command[0] == "real" else 1]:
        parser = next(a for a in parser._actions if hasattr(a, "choices") and isinstance(a.choices, dict)).choices[word]
    return {s for a in parser._actions for s in a.option_strings}


@pytest.fixture(scope="module")
def cli_cases(folder, recording):
    files = _files(folder)
    bad, commands = _bad_values(files), _commands(folder, recording)
    cases = []
    for name, argv in commands.items():
        accepted = _options(argv)
        cases += [(name, argv, option, value) for option, values in bad.items() if option in accepted
                  for value in values]
    return cases


class WorkStarted(Exception):
    pass


def _alarm(signum, frame):
    raise WorkStarted


@fuzz
@given(data=st.data())
def test_the_command_line_refuses_bad_values_in_one_line_before_working(cli_cases, data):
    name, argv, option, value = data.draw(st.sampled_from(cli_cases), label="case")
    err = io.StringIO()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(WORK_STARTED_S)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main([*argv, option, *value])
    except SystemExit as exc:  # argparse
        code = exc.code
    except WorkStarted:
        pytest.fail(f"{name} {option} {value}: still running after {WORK_STARTED_S} s, the work started")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    lines = err.getvalue().strip().splitlines()
    assert code == 2 and len(lines) == 1, f"{name} {option} {value}: exit {code}, stderr {lines}"
