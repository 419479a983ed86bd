"""The Gymnasium face of the simulated cell: what ``gymnasium.make("stablegrasp/TargetGrasp-<Set>-v0")`` builds.

``import stablegrasp`` registers one id per object set (Suspension, Teeth, Ycb, Blocks) with
:func:`make_env` as its entry point, by name, so that registering imports neither this module nor
MuJoCo nor torch. The env is :class:`stablegrasp.world.env.GraspEnv` (what training and evaluation
run, unchanged) behind :class:`TargetGrasp`, which gives it an observation Gymnasium's spaces can hold.

    env = gymnasium.make("stablegrasp/TargetGrasp-Teeth-v0", method="vpg", depth_noise="l515")
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium
import numpy as np

from stablegrasp.config import load_config
from stablegrasp.learning.rewards import make_reward
from stablegrasp.method import Method
from stablegrasp.world.env import GraspEnv, named_depth_noise


class TargetGrasp(gymnasium.ObservationWrapper):
    """A :class:`GraspEnv` whose observation marks unknown cells with a mask instead of NaN.

    Observation, a dict (N = ``cfg.heightmap.pixels``):

    - ``"heightmap"``: (N, N) float32, metres above the work surface, centred on the target. 0 is the
      bare surface (or a fixture outside it, such as a bin's wall) -- and an unknown cell, which only
      ``"unknown"`` tells apart. At most ``cfg.camera.capture_height_m``: the camera looks straight
      down from that height, so nothing it sees is higher.
    - ``"unknown"``: (N, N) int8, 1 where the camera saw nothing (a shadow, a dropout), 0 where the
      height was measured (docs/state.md). Height and mask are the two channels the Q-networks read.

    Actions, rewards and ``terminated``/``truncated`` are GraspEnv's, and so is ``info`` but for
    ``"seconds"`` (wall time), the one entry that differs between two runs of the same seed and
    actions: Gymnasium's contract, which ``check_env`` tests, makes info a function of them.
    """

    def __init__(self, env: GraspEnv) -> None:
        super().__init__(env)
        n = env.cfg.heightmap.pixels
        self.observation_space = gymnasium.spaces.Dict({
            **env.observation_space.spaces,
            "heightmap": gymnasium.spaces.Box(0.0, env.cfg.camera.capture_height_m, shape=(n, n), dtype=np.float32),
            "unknown": gymnasium.spaces.MultiBinary((n, n)),
        })

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        unknown = np.isnan(observation["heightmap"])
        return {**observation, "heightmap": np.where(unknown, np.float32(0.0), observation["heightmap"]),
                "unknown": unknown.astype(np.int8)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        """As GraspEnv's, but an unseeded reset builds a new scene: GraspEnv builds scene 0 for every
        one, while a Gymnasium loop resets without a seed and expects the next episode. Its seed comes
        from the env's generator, so a seeded reset fixes the scenes after it; ``info["seed"]`` says
        which it was."""
        if seed is None and "scene" not in (options or {}):
            seed = int(self.np_random.integers(2**31))
        return super().reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[dict, SupportsFloat, bool, bool, dict]:
        obs, reward, terminated, truncated, info = super().step(action)
        del info["seconds"]
        return obs, reward, terminated, truncated, info


def make_env(objects: str, *, method: str = "ours", depth_noise: str | None = None,
             phase: str = "clutter") -> TargetGrasp:
    """The registered env of an object set (or a settings file, :func:`stablegrasp.config.load_config`):
    rewards of ``method`` (ours, with the stability term, or vpg), wrist depth through the noise model
    ``depth_noise`` (l515, d435; None: perfect depth), scenes of ``phase`` (clutter or alone)."""
    noise = named_depth_noise(depth_noise)  # an unknown name: ValueError, before anything is built
    cfg = load_config(objects)
    env = GraspEnv(cfg, reward=make_reward(Method(method), cfg.reward), phase=phase, depth_noise=noise)
    return TargetGrasp(env)
