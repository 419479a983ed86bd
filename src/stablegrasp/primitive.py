"""The two primitives, and what a reward function sees after one of them.

:class:`Primitive` numbers the primitives as every array and action does (the env's action, the
Q-networks, the feasibility mask's first axis, the replay buffer): grasp 0, push 1. Logs, reports
and :class:`Outcome` write them by name in lower case ("grasp", "push").

:class:`Outcome` is what the env (:class:`stablegrasp.world.env.GraspEnv`) hands a reward function
(:data:`RewardFn`) after one primitive; the reward functions themselves are in
:mod:`stablegrasp.learning.rewards`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Callable

import numpy as np


class Primitive(IntEnum):
    GRASP = 0
    PUSH = 1


@dataclass(frozen=True)
class Outcome:
    """What a reward function may look at after one primitive (ground truth included)."""

    primitive: str  # "grasp" | "push"
    executed: bool  # False when the cell refused the primitive
    target_held: bool
    drift_xy_m: np.ndarray | None  # (2,) target's in-hand Δx, Δy (gripper frame) when held
    rotation_rad: float | None  # target's in-hand rotation Δq when held
    heightmap_before: np.ndarray  # (N, N) metres, centred on the target before the action
    heightmap_after: np.ndarray  # (N, N) metres, centred on the target after the action
    entropy_before: float  # nats
    entropy_after: float


RewardFn = Callable[[Outcome], float]
