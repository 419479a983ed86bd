"""A run's books: what it has done (:class:`Progress`, saved with every checkpoint and restored whole),
the wall time of each step (:class:`StepTimes`), and the action log's repair on resume."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from stablegrasp.errors import UserError
from stablegrasp.storage import write_text


@dataclass
class StepTimes:
    """Wall seconds of one training step, by part."""

    sim: float = 0.0  # the primitive and the re-capture in the cell
    capture: float = 0.0  # of which the re-capture
    forward: float = 0.0  # both networks, all rotations, on the next heightmap
    backward: float = 0.0  # loss and optimiser step on the executed action
    replay: float = 0.0  # drawing and training on replayed samples

    @contextmanager
    def timing(self, part: str) -> Iterator[None]:
        """Add the wall seconds of the ``with`` body to ``part``."""
        started = time.perf_counter()
        try:
            yield
        finally:
            setattr(self, part, getattr(self, part) + time.perf_counter() - started)


@dataclass
class Progress:
    """What a run has done so far: saved with every checkpoint and restored whole."""

    phase: int
    phase2_start_step: int | None  # the step phase 2 began at; None while in phase 1
    next_episodes: list[int]  # each rollout's next episode index
    step: int = 0  # actions consumed
    phase_start_step: int = 0
    episode: int = 0  # episodes ended
    episodes: list[tuple[int, bool]] = field(default_factory=list)  # (step at its end, target held)
    grasps: list[tuple[int, bool]] = field(default_factory=list)  # (step, target held)
    curve: list[dict] = field(default_factory=list)  # greedy-curve points
    selection: list[dict] = field(default_factory=list)  # the best points' policies on the selection scenes
    times: list[StepTimes] = field(default_factory=list)

    def state_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> "Progress":
        """From a checkpoint's state (its keys are these fields; older checkpoints have no curve or selection)."""
        return cls(
            phase=int(state["phase"]), phase2_start_step=state["phase2_start_step"],
            next_episodes=[int(e) for e in state["next_episodes"]], step=int(state["step"]),
            phase_start_step=int(state["phase_start_step"]), episode=int(state["episode"]),
            episodes=[(int(s), bool(h)) for s, h in state["episodes"]],
            grasps=[(int(s), bool(h)) for s, h in state["grasps"]],
            curve=list(state.get("curve", [])), selection=list(state.get("selection", [])),
            times=[StepTimes(**t) for t in state["times"]],
        )


def truncate_log(path: Path, last_step: int) -> None:
    """Drop log lines written after the checkpoint (they will be redone), atomically; a cut-off last
    line (a kill mid-write) is dropped with a warning, a damaged line before it is a UserError."""
    if not path.is_file():
        return
    lines = [line for line in path.read_text(errors="replace").splitlines() if line.strip()]
    kept = []
    for number, line in enumerate(lines, 1):
        try:
            step = json.loads(line)["step"]
        except (json.JSONDecodeError, KeyError, TypeError):
            if number < len(lines):
                raise UserError(f"{path}: line {number} is not an action record; the log is damaged") from None
            print(f"{path}: dropped its cut-off last line (the run was killed while writing it)", file=sys.stderr)
            continue
        if step <= last_step:
            kept.append(line)
    write_text(path, "".join(line + "\n" for line in kept))


def progress_bar(total: int, initial: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, disable=not enabled, unit="action", dynamic_ncols=True)
