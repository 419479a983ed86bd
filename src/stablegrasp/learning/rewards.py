"""Reward functions, pluggable into :class:`stablegrasp.world.env.GraspEnv` (README, "The method as implemented"):
each a :data:`~stablegrasp.primitive.RewardFn` of the :class:`~stablegrasp.primitive.Outcome` the env reports.

Ours:
  push   R = H(before) - H(after)                                         (eq. 2)
         both heightmaps are the box of the same size centred on the target (re-centred after it moved)
  grasp  R = α / |1 + sqrt(Δx² + Δy²) / u_d| + β / |1 + |Δq| / u_q|        (eq. 3)
         only when the target is held after the lift, else 0; u_d = reward.drift_unit_m (0.01: cm),
         u_q = reward.rotation_unit_rad (1: rad). ``--no-stability-reward``: 1 for a held target.
VPG:
  push   reward.vpg_push_reward (0.5) when the heightmap changed detectably: more than
         reward.change_min_pixels cells moved by more than reward.change_threshold_m; else 0
  grasp  reward.vpg_grasp_reward (1) when the target is held, else 0
A grasp that holds a non-target object earns 0 in both.
"""

from __future__ import annotations

import numpy as np

from stablegrasp.config import RewardConfig
from stablegrasp.geometry.heightmap import heightmap_changed
from stablegrasp.method import Method
from stablegrasp.primitive import Outcome, RewardFn


def stability_reward(drift_xy_m: np.ndarray, rotation_rad: float, cfg: RewardConfig) -> float:
    """Eq. 3 in the configured units: 1 for a perfectly still grasp with α = β = 0.5."""
    drift = float(np.hypot(*np.asarray(drift_xy_m, dtype=float))) / cfg.drift_unit_m
    turn = abs(float(rotation_rad)) / cfg.rotation_unit_rad
    return cfg.alpha / abs(1.0 + drift) + cfg.beta / abs(1.0 + turn)


def ours_reward(cfg: RewardConfig, *, stability: bool = True) -> RewardFn:
    def reward(o: Outcome) -> float:
        if o.primitive == "push":
            return float(o.entropy_before - o.entropy_after)
        if not o.target_held:
            return 0.0
        if not stability:
            return 1.0
        if o.drift_xy_m is None or o.rotation_rad is None:
            raise ValueError("a held target needs its in-hand drift and rotation for the stability reward")
        return stability_reward(o.drift_xy_m, o.rotation_rad, cfg)

    return reward


def vpg_reward(cfg: RewardConfig) -> RewardFn:
    def reward(o: Outcome) -> float:
        if o.primitive == "push":
            changed = o.executed and heightmap_changed(o.heightmap_before, o.heightmap_after, cfg)
            return cfg.vpg_push_reward if changed else 0.0
        return cfg.vpg_grasp_reward if o.target_held else 0.0

    return reward


def make_reward(method: Method, cfg: RewardConfig) -> RewardFn:
    """The reward function of ``ours`` (without the stability term when ``method.stability_reward`` is
    off) or ``vpg``."""
    if method.name == "vpg":
        return vpg_reward(cfg)
    return ours_reward(cfg, stability=method.stability_reward)
