"""The policy: both Q-networks, the selection rule and epsilon-greedy exploration; weights on disk.

Exploration (with probability ε) is each method's own. VPG explores as VPG's trainer does: the
primitive is drawn at random and executed at the greedy rotation and pixel of its Q map (a uniformly
random pixel of a target-centred heightmap almost never lies on the target, so a target-only grasp
reward stayed out of reach and VPG never learnt to grasp). Ours: a uniformly random rotation and pixel
for the primitive; with the action prior a random grasp is drawn among occupied pixels (AP = 1) -- the
paper credits the prior with "an enhanced exploration strategy" -- without it, anywhere on the
heightmap. With the entropy gate the primitive stays the gate's (the gate is a rule, not something to
explore); ``--no-entropy-gate`` draws it at random. Every draw stays inside the ``feasible`` mask
(:mod:`stablegrasp.policy.selection`).

Weights files (``weights.pt``) hold both networks' state dicts plus what is needed to use them right:
object set, method, switches, entropy threshold, rotations, heightmap size. ``--policy pretrained``
reads ``stablegrasp/weights/<set>/<method>.pt`` inside the package; ``--policy RUN_DIR`` reads
``RUN_DIR/weights.pt``; any other path is read as a weights file.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import torch

from stablegrasp.config import ObjectSetConfig
from stablegrasp.errors import NothingFeasible, UserError
from stablegrasp.geometry.entropy import heightmap_entropy
from stablegrasp.method import Method
from stablegrasp.policy.network import QNetworks
from stablegrasp.policy.selection import (
    Check,
    Decision,
    FingerCheck,
    SelectionRule,
    best_accepted,
    best_pixel,
    choose_primitive,
    fingers_clear,
    gated_primitive,
    occupied_cells,
)
from stablegrasp.primitive import Primitive
from stablegrasp.storage import atomic_torch_save, read_torch

# 2: the state knows its unknown cells (a third input channel, 0.4.0); files of format 1 hold
# networks of two input channels that no longer match the state.
WEIGHTS_FORMAT = "stablegrasp-weights-2"
NETWORK_WIDTH = 32


@dataclass(frozen=True)
class Action:
    """What the agent does in one state, and what it knows about it."""

    decision: Decision  # the action to execute (greedy or exploratory)
    greedy: Decision  # the greedy action; its Q is the state's value for bootstrapping
    entropy: float  # H(heightmap), nats
    explored: bool
    # The better greedy actions the cell refused, asked before this one: (their primitive, why). A grasp
    # the finger check turned into a push leaves its refusals here too.
    refused_ahead: tuple[tuple[Primitive, str], ...] = ()

    def as_env_action(self) -> tuple[int, int, int, int]:
        d = self.decision
        return d.primitive, d.rotation, d.row, d.col


class Agent:
    def __init__(
        self,
        cfg: ObjectSetConfig,
        method: Method = Method(),
        *,
        threshold: float | None = None,
        prior_height_unit_m: float | None = None,
        finger_check: bool | None = None,
        centre_channel: str = "proximity",
        padding: str = "replicate",
        seed: int = 0,
    ) -> None:
        self.cfg = cfg
        self.method = method
        self.rule = SelectionRule.for_method(
            method,
            cfg.entropy.threshold if threshold is None else threshold,
            cfg.entropy.max_height_m,
            prior_height_unit_m=cfg.learning.prior_height_unit_m if prior_height_unit_m is None else prior_height_unit_m,
            fingers=self._fingers(cfg.entropy.finger_check if finger_check is None else finger_check),
        )
        self.nets = QNetworks(cfg.heightmap.pixels, cfg.learning.rotations, cfg.entropy.max_height_m, NETWORK_WIDTH,
                              centre_channel, padding)
        self.rng = np.random.default_rng(seed)

    def _fingers(self, on: bool) -> FingerCheck | None:
        """The gate's finger check for this set's grasps, or None (off)."""
        cfg = self.cfg
        return FingerCheck(cfg.heightmap.resolution_m, cfg.learning.rotations, cfg.primitive.grasp_depth_m) if on else None

    def set_rule(self, *, threshold: float | None = None, action_prior: bool | None = None,
                 finger_check: bool | None = None) -> None:
        """Select with another gate threshold (nats), or with the action prior or the gate's finger
        check switched on or off: the rule is not learnt, so the networks stay as trained. None keeps
        that part as it is."""
        if threshold is not None:
            self.rule = dataclasses.replace(self.rule, threshold=float(threshold))
        if action_prior is not None:
            self.rule = dataclasses.replace(self.rule, action_prior=bool(action_prior))
        if finger_check is not None:
            if finger_check and not self.rule.entropy_gate:
                raise ValueError("the finger check is part of the entropy gate, which this agent's method has not")
            self.rule = dataclasses.replace(self.rule, fingers=self._fingers(finger_check))

    @property
    def rotations(self) -> int:
        return self.nets.rotations

    def q_maps(self, heightmap: np.ndarray, *, push: bool = True, grasp: bool = True
               ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Q maps (R, N, N) of push and grasp for a heightmap in metres (None for one not asked for)."""
        was_training = self.nets.training
        self.nets.eval()
        device = next(self.nets.parameters()).device
        maps = self.nets.q_maps(torch.as_tensor(np.asarray(heightmap, dtype=np.float32), device=device),
                                push=push, grasp=grasp)
        self.nets.train(was_training)
        push_q, grasp_q = (None if q is None else q.cpu().numpy() for q in maps)
        return push_q, grasp_q

    def act(
        self, heightmap: np.ndarray, *, epsilon: float = 0.0, primitive: Primitive | None = None,
        excluded: Sequence[Decision] = (), feasible: np.ndarray | None = None, check: Check | None = None,
    ) -> Action:
        """Choose an action for a heightmap (N, N) metres; ε = 0 is the greedy policy. ``primitive``:
        one the caller has decided (grasps only in phase 1 of training, a push after a grasp that closed
        on nothing, :mod:`stablegrasp.policy.repeat`), None for the policy's own choice; ``excluded``:
        actions the greedy choice must not repeat; ``feasible``: the (2, R, N, N) mask of actions the
        cell's fixtures allow; ``check``: the cell's answer to whether it would refuse an action, asked
        about the greedy one until it accepts one (see :mod:`stablegrasp.policy.selection`)."""
        if feasible is not None and not feasible.any():
            # Else the argmax would pick a masked action: a push or grasp where the camera saw nothing.
            unknown = int(np.isnan(heightmap).sum())
            hint = ": is the camera above the work surface?" if 2 * unknown > heightmap.size else ""
            raise NothingFeasible(f"no action is feasible on this heightmap ({unknown} of {heightmap.size} cells "
                                  f"unknown, the rest left no room by the fixtures){hint}")
        entropy = heightmap_entropy(heightmap, self.cfg.entropy)
        # With the gate (or the caller) the primitive is known before any Q map, greedy or exploring:
        # only its network runs.
        decided = primitive
        if decided is None and self.rule.entropy_gate:
            decided = gated_primitive(entropy, self.rule, heightmap, feasible)
        push_q, grasp_q = self.q_maps(heightmap, push=decided != Primitive.GRASP, grasp=decided != Primitive.PUSH)
        chosen = decided if decided is not None else choose_primitive(push_q, grasp_q, heightmap, entropy, self.rule, feasible)
        greedy, refused_ahead = self._greedy(chosen, push_q, grasp_q, heightmap, excluded, feasible, check)
        if (primitive is None and self.rule.fingers is not None and chosen == Primitive.GRASP
                and not fingers_clear(greedy, heightmap, self.rule.fingers)):
            # The gate's finger check on the grasp it would make (selection.gated_primitive).
            chosen = decided = Primitive.PUSH
            push_q, _ = self.q_maps(heightmap, grasp=False)
            greedy, push_refused = self._greedy(chosen, push_q, grasp_q, heightmap, excluded, feasible, check)
            refused_ahead += push_refused
        if epsilon <= 0 or self.rng.random() >= epsilon:
            return Action(greedy, greedy, entropy, explored=False, refused_ahead=tuple(refused_ahead))
        # VPG's exploration draws the primitive at random where nothing decided it (both Q maps were computed).
        explored = chosen if decided is not None else Primitive(int(self.rng.integers(2)))
        if self.method.name == "vpg":
            decision = best_pixel(explored, push_q, grasp_q, heightmap, self.rule, excluded, feasible)
            return Action(decision, greedy, entropy, explored=True)
        k, row, col = self._random_action(explored, heightmap, feasible)
        q_maps = push_q if explored == Primitive.PUSH else grasp_q
        assert q_maps is not None  # the primitive explored is one whose Q maps were computed
        return Action(Decision(explored, k, row, col, float(q_maps[k, row, col])), greedy, entropy, explored=True)

    def _greedy(self, chosen: Primitive, push_q: np.ndarray | None, grasp_q: np.ndarray | None, heightmap: np.ndarray,
                excluded: Sequence[Decision], feasible: np.ndarray | None, check: Check | None
                ) -> tuple[Decision, list[tuple[Primitive, str]]]:
        """The greedy action of ``chosen``, and why the cell refused better ones (asked with ``check``)."""
        if check is None:
            return best_pixel(chosen, push_q, grasp_q, heightmap, self.rule, excluded, feasible), []
        decision, reasons = best_accepted(chosen, push_q, grasp_q, heightmap, self.rule, check, excluded, feasible)
        return decision, [(chosen, reason) for reason in reasons]

    def _random_action(self, primitive: Primitive, heightmap: np.ndarray, feasible: np.ndarray | None) -> tuple[int, int, int]:
        """A uniformly random (k, row, col) of the primitive: feasible, and occupied for a grasp with the
        prior (unless the method frees exploration from it, ``Method.prior_exploration``)."""
        allowed = np.ones((self.rotations, *heightmap.shape), bool) if feasible is None else feasible[primitive]
        if primitive == Primitive.GRASP and self.rule.action_prior and self.method.prior_exploration:
            allowed = allowed & occupied_cells(heightmap)[None]
        candidates = np.argwhere(allowed)
        if not len(candidates):  # nothing occupied, or a mask that allows nothing: anywhere
            k = int(self.rng.integers(self.rotations))
            row, col = (int(v) for v in self.rng.integers(heightmap.shape[0], size=2))
            return k, row, col
        k, row, col = (int(v) for v in candidates[self.rng.integers(len(candidates))])
        return k, row, col

    # -- weights on disk ---------------------------------------------------------------------------

    def metadata(self) -> dict[str, Any]:
        return {
            "format": WEIGHTS_FORMAT,
            "object_set": self.cfg.name,
            "method": self.method.name,
            "entropy_gate": self.rule.entropy_gate,
            "action_prior": self.rule.action_prior,
            "entropy_threshold": self.rule.threshold,
            "finger_check": self.rule.fingers is not None,
            "rotations": self.rotations,
            "pixels": self.cfg.heightmap.pixels,
            "max_height_m": self.cfg.entropy.max_height_m,
            "prior_height_unit_m": self.rule.prior_height_unit_m,
            "centre_channel": self.nets.grasp.centre_channel,
            "padding": self.nets.grasp.padding,
            "network_width": NETWORK_WIDTH,
        }

    def save(self, path: Path, state_dict: dict[str, torch.Tensor] | None = None) -> None:
        """Write the weights file atomically (a reader never sees half a file); ``state_dict``: these
        networks' weights in place of the agent's own (a training run's best greedy point)."""
        nets = self.nets.state_dict() if state_dict is None else state_dict
        state = {k: v.cpu() for k, v in nets.items()}  # readable without the learner's GPU
        atomic_torch_save({**self.metadata(), "state_dict": state}, Path(path))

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
            # The rule's switches (VPG's off); the stability reward, a training matter, is not recorded.
            Method(data["method"], entropy_gate=data["entropy_gate"], action_prior=data["action_prior"]),
            threshold=data["entropy_threshold"],
            # Files from before the setting divided the prior's heights by max_height_m.
            prior_height_unit_m=data.get("prior_height_unit_m", data["max_height_m"]),
            finger_check=data.get("finger_check", False),  # files before 0.8.14 gated without it
            centre_channel=data.get("centre_channel", "radius"),
            padding=data.get("padding", "zeros"),  # files of 0.4.0 padded with zeros
            seed=seed,
        )
        agent.nets.load_state_dict(data["state_dict"])
        return agent


def read_weights(path: Path) -> dict[str, Any]:
    data = read_torch(path, "weights")
    if isinstance(data, dict) and data.get("format") == "stablegrasp-weights-1":
        raise UserError(f"{path}: weights from before 0.4.0, whose state read unseen cells as bare table; "
                        "they do not fit this version's networks: train again")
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
