"""SIGKILL a short training run at random moments, resume it each time, compare with an unbroken run.

A kill can land anywhere: in an action, in the log write, in a checkpoint or weights write. Each
resume must continue to exactly the run that was never killed: the same action log (timings aside),
the same replay buffer and the same weights. ``STABLEGRASP_KILLS`` sets the number of kills (default
4; the README's figure comes from 50).
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import torch

SCRIPT = Path(__file__).with_name("killable_training.py")
STEPS = 30
KILLS = int(os.environ.get("STABLEGRASP_KILLS", "4"))


def _start(out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(SCRIPT), str(out), str(STEPS)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _log(out: Path) -> list[dict]:
    lines = [json.loads(line) for line in (out / "actions.jsonl").read_text().splitlines()]
    for line in lines:
        line.pop("seconds")
    return lines


def _finished(out: Path) -> dict:
    checkpoint = torch.load(out / "checkpoint.pt", weights_only=False)["state"]
    weights = torch.load(out / "weights.pt", weights_only=True)["state_dict"]
    return {"log": _log(out), "checkpoint": checkpoint, "weights": weights}


def _lines(out: Path) -> int:
    try:
        return (out / "actions.jsonl").read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def _finish_and_compare(killed: Path, expected: dict) -> None:
    finish = _start(killed)
    assert finish.wait(timeout=300) == 0, finish.stderr.read().decode()
    got = _finished(killed)
    assert got["log"] == expected["log"]
    assert [line["step"] for line in got["log"]] == list(range(1, STEPS + 1))
    for name, tensor in expected["weights"].items():
        assert torch.equal(tensor, got["weights"][name]), name
    a, b = expected["checkpoint"], got["checkpoint"]
    assert a["step"] == b["step"] == STEPS and a["episodes"] == b["episodes"] and a["next_episodes"] == b["next_episodes"]
    assert a["replay"].keys() == b["replay"].keys()
    for key, va in a["replay"].items():
        vb = b["replay"][key]
        assert torch.equal(torch.as_tensor(va), torch.as_tensor(vb)) if hasattr(va, "shape") else va == vb, key
    assert not list(killed.glob(".*.tmp"))


def test_every_kill_resumes_to_the_unbroken_run(tmp_path):
    unbroken = _start(tmp_path / "unbroken")
    assert unbroken.wait(timeout=300) == 0, unbroken.stderr.read().decode()
    expected = _finished(tmp_path / "unbroken")

    # Each kill comes after a random number of logged actions plus up to an action's time more, so
    # kills land in actions, log writes and checkpoint writes all through the run. A run killed near
    # its end is finished, compared, and a new one started.
    killed = tmp_path / "killed"
    rng = random.Random(0)
    kills = 0
    while kills < KILLS:
        if _lines(killed) >= STEPS - 1:
            _finish_and_compare(killed, expected)
            shutil.rmtree(killed)
            continue
        process = _start(killed)
        after = rng.randint(_lines(killed), STEPS - 1)
        while _lines(killed) < after and process.poll() is None:
            time.sleep(0.005)
        time.sleep(rng.uniform(0.0, 0.15))
        process.send_signal(signal.SIGKILL)
        process.wait()
        kills += 1
    _finish_and_compare(killed, expected)
