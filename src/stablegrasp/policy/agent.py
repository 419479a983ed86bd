"""The policy: both Q-networks, the selection rule and epsilon-greedy exploration; weights on disk.

Exploration (with probability ε): a uniformly random rotation and pixel for the primitive. Methods
without the entropy gate (VPG, ``--no-entropy-gate``) also draw the primitive at random, as VPG does;
with the gate the primitive stays the gate's (the gate is a rule, not something to explore). With the
action prior a random grasp is drawn among occupied pixels (AP = 1) -- the paper credits the prior with
"an enhanced exploration strategy" -- without it, anywhere on the heightmap.

Weights files (``weights.pt``) hold both networks' state dicts plus what is needed to use them right:
object set, method, switches, entropy threshold, rotations, heightmap size. ``--policy pretrained``
reads ``stablegrasp/weights/<set>/<method>.pt`` inside the package; ``--policy RUN_DIR`` reads
``RUN_DIR/weights.pt``; any other path is read as a weights file.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import torch

from stablegrasp.config import ObjectSetConfig
from stablegrasp.errors import UserError
from stablegrasp.geometry.entropy import heightmap_entropy
from stablegrasp.policy.network import QNetworks
from stablegrasp.policy.selection import (
    GRASP,
    PUSH,
    Decision,
    SelectionRule,
    choose_primitive,
    occupied_cells,
    select,
)

WEIGHTS_FORMAT = "stablegrasp-weights-1"
NETWORK_WIDTH = 32


@dataclass(frozen=True)
class Action:
    """What the agent does in one state, and what it knows about it."""

    decision: Decision  # the action to execute (greedy or exploratory)
    greedy: Decision  # the greedy action; its Q is the state's value for bootstrapping
    entropy: float  # H(heightmap), nats
    explored: bool

    def as_env_action(self) -> tuple[int, int, int, int]:
        d = self.decision
        return d.primitive, d.rotation, d.row, d.col


class Agent:
    def __init__(
        self,
        cfg: ObjectSetConfig,
        method: str = "ours",
        *,
        entropy_gate: bool = True,
        action_prior: bool = True,
        threshold: float | None = None,
        seed: int = 0,
    ) -> None:
        self.cfg = cfg
        self.method = method
        self.rule = SelectionRule.for_method(
            method,
            cfg.entropy.threshold if threshold is None else threshold,
            cfg.entropy.max_height_m,
            entropy_gate=entropy_gate,
            action_prior=action_prior,
        )
        self.nets = QNetworks(cfg.heightmap.pixels, cfg.learning.rotations, cfg.entropy.max_height_m, NETWORK_WIDTH)
        self.rng = np.random.default_rng(seed)

    @property
    def rotations(self) -> int:
        return self.nets.rotations

    def q_maps(self, heightmap: np.ndarray, *, push: bool = True) -> tuple[np.ndarray | None, np.ndarray]:
        """Q maps (R, N, N) of push (None when ``push`` is False) and grasp for a heightmap in metres."""
        was_training = self.nets.training
        self.nets.eval()
        push_q, grasp_q = self.nets.q_maps(torch.as_tensor(np.asarray(heightmap, dtype=np.float32)), push=push)
        self.nets.train(was_training)
        return (None if push_q is None else push_q.numpy()), grasp_q.numpy()

    def act(
        self, heightmap: np.ndarray, *, epsilon: float = 0.0, grasp_only: bool = False,
        excluded: Sequence[Decision] = (),
    ) -> Action:
        """Choose an action for a heightmap (N, N) metres; ε = 0 is the greedy policy. ``excluded``:
        actions the greedy choice must not repeat (see :mod:`stablegrasp.policy.selection`)."""
        entropy = heightmap_entropy(heightmap, self.cfg.entropy)
        push_q, grasp_q = self.q_maps(heightmap, push=not grasp_only)
        greedy = select(push_q, grasp_q, heightmap, entropy, self.rule, excluded)
        if epsilon <= 0 or self.rng.random() >= epsilon:
            return Action(greedy, greedy, entropy, explored=False)
        if push_q is None:
            primitive = GRASP
        elif self.rule.entropy_gate:
            primitive = choose_primitive(push_q, grasp_q, entropy, self.rule)
        else:
            primitive = int(self.rng.integers(2))
        k = int(self.rng.integers(self.rotations))
        candidates = np.argwhere(occupied_cells(heightmap)) if (primitive == GRASP and self.rule.action_prior) else None
        if candidates is not None and len(candidates):
            row, col = (int(v) for v in candidates[self.rng.integers(len(candidates))])
        else:
            row, col = (int(v) for v in self.rng.integers(heightmap.shape[0], size=2))
        q = (push_q if primitive == PUSH else grasp_q)[k, row, col]
        return Action(Decision(primitive, k, row, col, float(q)), greedy, entropy, explored=True)

    # -- weights on disk ---------------------------------------------------------------------------

    def metadata(self) -> dict[str, Any]:
        return {
            "format": WEIGHTS_FORMAT,
            "object_set": self.cfg.name,
            "method": self.method,
            "entropy_gate": self.rule.entropy_gate,
            "action_prior": self.rule.action_prior,
            "entropy_threshold": self.rule.threshold,
            "rotations": self.rotations,
            "pixels": self.cfg.heightmap.pixels,
            "max_height_m": self.cfg.entropy.max_height_m,
            "network_width": NETWORK_WIDTH,
        }

    def save(self, path: Path) -> None:
        """Write the weights file atomically (a reader never sees half a file)."""
        from stablegrasp.learning.checkpoint import atomic_torch_save

        atomic_torch_save({**self.metadata(), "state_dict": self.nets.state_dict()}, Path(path))

    @classmethod
    def load(cls, path: Path, cfg: ObjectSetConfig, *, seed: int = 0) -> "Agent":
        """An agent from a weights file; a file for another set or heightmap size is a UserError."""
        data = read_weights(Path(path))
        if data["object_set"] != cfg.name:
            raise UserError(f"{path}: weights were trained on {data['object_set']}, not {cfg.name}")
        for key, expected in (("pixels", cfg.heightmap.pixels), ("rotations", cfg.learning.rotations)):
            if data[key] != expected:
                raise UserError(f"{path}: weights are for {key}={data[key]}, settings of {cfg.name} say {expected}")
        agent = cls(
            cfg,
            data["method"],
            entropy_gate=data["entropy_gate"],
            action_prior=data["action_prior"],
            threshold=data["entropy_threshold"],
            seed=seed,
        )
        agent.nets.load_state_dict(data["state_dict"])
        return agent


def read_weights(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise UserError(f"weights file not found: {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds for a damaged file
        raise UserError(f"{path}: not a readable weights file ({type(exc).__name__})") from None
    if not isinstance(data, dict) or data.get("format") != WEIGHTS_FORMAT:
        raise UserError(f"{path}: not a stablegrasp weights file (expected format {WEIGHTS_FORMAT})")
    return data


def resolve_policy(policy: str, objects: str, method: str) -> Path:
    """The weights file that ``--policy`` names: ``pretrained``, a run directory or a file."""
    if policy == "pretrained":
        path = Path(str(resources.files("stablegrasp").joinpath("weights", objects, f"{method}.pt")))
        if not path.is_file():
            raise UserError(
                f"no pretrained weights for {objects}/{method} (looked for {path}); "
                f"train with `stablegrasp train --objects {objects} --method {method} --out RUN_DIR` "
                "and pass --policy RUN_DIR"
            )
        return path
    path = Path(policy)
    if path.is_dir():
        path = path / "weights.pt"
    if not path.is_file():
        raise UserError(f"--policy {policy}: no weights file at {path}")
    return path
