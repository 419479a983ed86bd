"""Training checkpoints: written atomically, read back with a clear error when damaged or mismatched.

A checkpoint (``RUN_DIR/checkpoint.pt``) holds everything a killed run needs to go on as if it had
not stopped: both networks, the optimiser, the replay buffer, ε's schedule position, step, phase,
episode counter, the learning histories, every random generator's state, and the resolved settings.
It is written to a temporary file in the same folder, flushed to disk and renamed over the old one
(``os.replace`` is atomic), so a kill during the write leaves the previous checkpoint intact.

Only tensors and plain Python data are stored, so it loads with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from stablegrasp.errors import UserError
from stablegrasp.storage import atomic_torch_save

# 2: networks of three input channels and a state with unknown cells (0.4.0)
CHECKPOINT_FORMAT = "stablegrasp-checkpoint-2"
# Settings that may differ on resume: a resumed run may be given a longer --steps, and a greedy curve
# (which measures the policy and changes nothing it learns) may be started, spaced or stopped anew;
# each point records its own episode count; so may the convergence rule's floor (runs from before
# 0.8.5 have none) and the choice among the best points at the end (before 0.8.6, none), which
# changes nothing the run learns.
RESUMABLE_CHANGES = ("steps", "eval_every", "eval_episodes", "until_converged", "min_steps", "select_episodes",
                     "select_top")


def save_checkpoint(path: Path, state: dict[str, Any], settings: dict[str, Any]) -> None:
    atomic_torch_save({"format": CHECKPOINT_FORMAT, "settings": settings, "state": state}, path)


def load_checkpoint(path: Path, settings: dict[str, Any], unused: tuple[str, ...] = ()) -> dict[str, Any]:
    """The saved state, after checking that the checkpoint is whole and made with the same settings
    (but for ``unused`` ones, dotted names of settings the run does not read)."""
    if not path.is_file():
        raise UserError(f"--resume: no checkpoint at {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # a truncated or foreign file fails in many ways inside torch
        raise UserError(f"{path}: checkpoint is corrupt or unreadable ({type(exc).__name__})") from None
    if isinstance(data, dict) and data.get("format") == "stablegrasp-checkpoint-1":
        raise UserError(f"{path}: a checkpoint from before 0.4.0, whose state and networks this version "
                        "does not use: start the run again")
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT or "state" not in data:
        raise UserError(f"{path}: not a stablegrasp checkpoint (expected format {CHECKPOINT_FORMAT})")
    difference = first_difference(data.get("settings", {}), settings, ignore=RESUMABLE_CHANGES + unused)
    if difference:
        raise UserError(f"{path}: checkpoint was made with different settings ({difference}); resume with the same ones")
    return data["state"]


def first_difference(saved: Any, current: Any, *, ignore: tuple[str, ...] = (), where: str = "") -> str | None:
    """'key: saved -> current' for the first differing setting (nested dicts by dotted key, in the saved
    order: the method before its switches), or None; ``ignore``: dotted keys left out."""
    if isinstance(saved, dict) and isinstance(current, dict):
        for key in [*saved, *(k for k in current if k not in saved)]:
            name = f"{where}.{key}" if where else str(key)
            if name in ignore:
                continue
            if key not in saved or key not in current:
                return f"{name}: {'missing' if key not in saved else saved[key]!r} -> {current.get(key, 'missing')!r}"
            found = first_difference(saved[key], current[key], ignore=ignore, where=name)
            if found:
                return found
        return None
    if isinstance(saved, (list, tuple)) and isinstance(current, (list, tuple)):
        saved, current = list(saved), list(current)
    return None if saved == current else f"{where}: {saved!r} -> {current!r}"
