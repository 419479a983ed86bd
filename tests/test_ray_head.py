"""``train --ray-address``: a tiny run on a Ray head this test starts on 127.0.0.1 and stops again.

The head gets a temporary directory of its own, and only the processes that name it are stopped:
``ray stop`` would stop every Ray on the machine, a user's training included (it once killed a
benchmark running beside the test suite).
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import ray

from stablegrasp.cluster import ray_session

RAY = Path(sys.executable).parent / "ray"
PORT = 26379


def _processes_naming(text: str) -> list[int]:
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if text.encode() in (entry / "cmdline").read_bytes():
                    pids.append(int(entry.name))
            except OSError:  # gone meanwhile
                pass
    return pids


def _with_descendants(pids: list[int]) -> list[int]:
    """The processes and every process below them: the head's agents rename their command line
    ("ray::DashboardAgent"), so only their parent, the raylet, still names the temporary folder."""
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                parents[int(entry.name)] = int((entry / "stat").read_text().rpartition(")")[2].split()[1])
            except (OSError, ValueError, IndexError):  # gone meanwhile
                pass
    found, frontier = set(pids), list(pids)
    while frontier:
        children = [pid for pid, parent in parents.items() if parent in frontier and pid not in found]
        found.update(children)
        frontier = children
    return sorted(found)


def _stop_head(temp_dir: str) -> None:
    """Stop the Ray processes of the head started with ``temp_dir``, and only those."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in _with_descendants(_processes_naming(temp_dir)):
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        for _ in range(50):
            if not _processes_naming(temp_dir):
                return
            time.sleep(0.1)


@pytest.mark.skipif(not RAY.is_file(), reason="needs the ray command beside this Python")
def test_train_joins_a_ray_head_at_an_address(tmp_path):
    temp_dir = tempfile.mkdtemp(prefix="sg-ray-", dir="/tmp")  # short: Ray's socket paths must fit
    subprocess.run([str(RAY), "start", "--head", "--node-ip-address=127.0.0.1", f"--port={PORT}", "--num-cpus=1",
                    "--include-dashboard=false", "--disable-usage-stats", f"--temp-dir={temp_dir}"],
                   check=True, capture_output=True, timeout=120)
    try:
        out = tmp_path / "run"
        done = subprocess.run(
            [str(RAY.parent / "stablegrasp"), "train", "--objects", "suspension", "--method", "vpg", "--steps", "4",
             "--workers", "1", "--ray-address", f"127.0.0.1:{PORT}", "--out", str(out), "--quiet"],
            capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr[-2000:]
        lines = [json.loads(line) for line in (out / "actions.jsonl").read_text().splitlines()]
        assert [line["step"] for line in lines] == [1, 2, 3, 4]
        assert (out / "weights.pt").is_file()
        # Without an address a command starts a Ray of its own, even with the head up beside it and
        # RAY_ADDRESS naming it (ray.init's default would join that head).
        with pytest.MonkeyPatch.context() as mp:
            mp.setenv("RAY_ADDRESS", f"127.0.0.1:{PORT}")
            with ray_session(None, num_cpus=1):
                assert ray.get_runtime_context().gcs_address != f"127.0.0.1:{PORT}"
        assert not ray.is_initialized()
    finally:
        _stop_head(temp_dir)
        shutil.rmtree(temp_dir, ignore_errors=True)
