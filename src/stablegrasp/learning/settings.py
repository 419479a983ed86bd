"""What a training run is asked to do (:class:`TrainSettings`), as recorded in settings.json, and ε.

``resolved_settings`` is everything that decides a run, as plain data: settings.json holds it, and
``--resume`` compares it with the checkpoint's before it continues.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from stablegrasp import __version__
from stablegrasp.config import ObjectSetConfig, config_to_dict
from stablegrasp.learning.rollout import SEEDS_PER_RUN, TRAIN_SEED_BASE
from stablegrasp.method import Method


@dataclass(frozen=True)
class TrainSettings:
    """What a run was asked to do; recorded in settings.json and checked on --resume."""

    method: Method = Method()  # ours or vpg, its switches and phases
    steps: int = 3000  # actions in total, both phases
    seed: int = 0
    depth_noise: str | None = None  # wrist camera noise model (l515, d435) or None
    workers: int = 0  # Ray rollout actors; 0: act in this process
    eval_every: int = 0  # actions between greedy-curve points; 0: no greedy curve
    eval_episodes: int = 50  # scenes of each greedy-curve point
    until_converged: bool = False  # stop when the greedy curve has converged (steps is the cap)
    min_steps: int = 0  # with until_converged: never stop before this many actions
    select_episodes: int = 0  # at the end, re-evaluate the best points' policies on this many fresh scenes; 0: not
    select_top: int = 3  # how many of the best greedy points are kept for that choice


def resolved_settings(cfg: ObjectSetConfig, settings: TrainSettings) -> dict[str, Any]:
    """Everything that decides the run, as plain data. The method is spread flat, in the keys and
    order settings.json has always had (``two_phase`` last of the settings): --resume compares them."""
    m = settings.method
    rest = {f.name: getattr(settings, f.name) for f in fields(settings) if f.name != "method"}
    return {
        "version": __version__,
        "method": m.name,
        "entropy_gate": m.entropy_gate,
        "action_prior": m.action_prior,
        "stability_reward": m.stability_reward,
        "prior_exploration": m.prior_exploration,
        **rest,
        "two_phase": m.two_phase,
        "optimiser": "Adam",
        "learning_rate": cfg.learning.learning_rate,
        "weight_decay": cfg.learning.weight_decay,
        "loss": "Huber (smooth L1, delta 1) at the executed pixel",
        "centre_channel": "proximity",  # the networks' centre input (policy/network.py)
        "padding": "replicate",  # of the networks' convolutions (policy/network.py)
        "scene_seeds": f"{TRAIN_SEED_BASE} + seed * {SEEDS_PER_RUN} + episode",
        "config": config_to_dict(cfg),
    }


def epsilon_at(step_in_phase: int, cfg: ObjectSetConfig) -> float:
    """ε after ``step_in_phase`` actions of the current phase: linear decay, then constant."""
    lc = cfg.learning
    fraction = min(step_in_phase / max(lc.epsilon_decay_steps, 1), 1.0)
    return lc.epsilon_start + fraction * (lc.epsilon_end - lc.epsilon_start)
