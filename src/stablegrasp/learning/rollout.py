"""Acting for the trainer: one cell and a policy copy that turn (ε, phase) into labelled transitions.

A :class:`Rollout` owns an env and an :class:`~stablegrasp.policy.agent.Agent`; :meth:`Rollout.run`
executes ``n`` actions and returns them as :class:`Transition` s, each with its training label
y = r + γ V(s') already computed from the same policy copy (the greedy Q of the next state, with the
trainer's rules for when there is no future, :func:`next_value`). The in-process trainer keeps one
rollout whose agent *is* the learner's (``--workers 0``: every action sees the latest weights); each
Ray actor of ``--workers N`` keeps one with a CPU copy refreshed from the learner before every call
(:mod:`stablegrasp.learning.actors`). One piece of code acts in both.

Episodes: rollout ``index`` of ``count`` plays training episodes ``index, index + count, ...`` of its
run (:func:`training_scene_seed` below turns them into scene seeds), starting at
``next_episode``; a new episode starts lazily, at the first action asked for after the previous one
ended, so that it takes the phase the learner says then (the learner may have ended phase 1 on the
transition that ended it). A scene whose target the cell cannot reach at the start (every action
left no room by the fixtures: a tooth in a bin corner) is passed over for the next; an action that
leaves it out of reach truncates its episode (``info["out_of_reach"]``), with nothing to bootstrap from.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from stablegrasp.config import ObjectSetConfig
from stablegrasp.errors import NothingFeasible
from stablegrasp.geometry.heightmap import heightmap_changed
from stablegrasp.learning.rewards import make_reward
from stablegrasp.method import Method
from stablegrasp.policy.agent import Action, Agent
from stablegrasp.primitive import Primitive, RewardFn
from stablegrasp.world.env import GraspEnv, named_depth_noise

TRAIN_SEED_BASE = 1_000_000
SEEDS_PER_RUN = 100_000
# Scenes in a row passed over because their target starts out of reach before that is the user's
# error (a camera that sees nothing, a box around no surface): a bin corner is rare, a run of them is not.
MAX_SCENES_OUT_OF_REACH = 20


def training_scene_seed(run_seed: int, episode: int) -> int:
    """Scene seed of a training episode; disjoint from evaluation seeds 0..TRAIN_SEED_BASE-1."""
    if not 0 <= episode < SEEDS_PER_RUN or run_seed < 0:
        raise ValueError(f"episode {episode} / run seed {run_seed} outside the training seed scheme")
    return TRAIN_SEED_BASE + run_seed * SEEDS_PER_RUN + episode


@dataclass
class Transition:
    """One executed action, labelled; what the learner trains on and logs."""

    heightmap: np.ndarray  # (N, N) float32 metres, the state the action was chosen in
    action: Action
    reward: float
    label: float  # r + γ V(s')
    terminated: bool
    truncated: bool
    info: dict[str, Any]  # the env's step info (ground truth)
    phase: int
    episode: int  # the run's episode index
    rollout: int  # which rollout (actor) acted
    seconds: dict[str, float] = field(default_factory=dict)  # sim, capture, forward, reset

    @property
    def ended(self) -> bool:
        return self.terminated or self.truncated


def bootstraps(method: Method, terminated: bool, held: bool) -> bool:
    """Whether the label looks at the next state. A terminated episode has no future for ours; VPG's
    trainer knows no episode end and bootstraps after a held target too (from the heightmap left
    where the target was). A truncation bootstraps."""
    return not terminated or (method.name == "vpg" and held)


def next_value(greedy_q: float | None, changed: bool) -> float:
    """V(s') for the label: the greedy Q of the next state (None: the label does not bootstrap), or 0
    when the action changed nothing (no heightmap change, nothing held; VPG's rule): a refused or
    empty action is then worth 0, not half the state's value, so a greedy policy stops repeating it."""
    return 0.0 if greedy_q is None or not changed else float(greedy_q)


class Rollout:
    """An env and a policy copy that play a run's training episodes (see the module docstring)."""

    def __init__(self, cfg: ObjectSetConfig, settings: Any, *, index: int = 0, count: int = 1,
                 next_episode: int | None = None, agent: Agent | None = None,
                 make_env: Callable[[ObjectSetConfig, RewardFn], GraspEnv] | None = None) -> None:
        """``settings``: the run's :class:`~stablegrasp.learning.settings.TrainSettings`; ``agent``: act
        with this one (the in-process trainer shares its own); ``make_env(cfg, reward)``: the env factory
        (tests pass one with a fake cell), by default a GraspEnv on a SimCell."""
        self.cfg, self.settings, self.index, self.count = cfg, settings, index, count
        self.next_episode = index if next_episode is None else next_episode
        # An actor's own exploration stream, different per actor and per (resumed) starting episode.
        seed = settings.seed + 1 + 7919 * (index + 1) + 104_729 * self.next_episode
        self.agent = agent or Agent(cfg, settings.method, seed=seed)
        reward = make_reward(settings.method, cfg.reward)
        if make_env is not None:
            self.env = make_env(cfg, reward)
        else:
            self.env = GraspEnv(cfg, reward=reward, depth_noise=named_depth_noise(settings.depth_noise),
                                centre_error_m=cfg.learning.centre_error_m)
        self._state: tuple[np.ndarray, Action] | None = None  # heightmap and chosen action, mid-episode
        self._episode, self._phase = -1, 1

    def run(self, n: int, epsilon: float, phase: int) -> list[Transition]:
        """Execute ``n`` actions with exploration ``epsilon``; a new episode takes ``phase``."""
        return [self.step(epsilon, phase) for _ in range(n)]

    def step(self, epsilon: float, phase: int) -> Transition:
        seconds: dict[str, float] = {}
        passed_over = 0
        while self._state is None:
            t0 = time.perf_counter()
            self._episode, self._phase = self.next_episode, phase
            self.next_episode += self.count
            options = {"phase": "alone" if phase == 1 else "clutter"}
            obs, _ = self.env.reset(seed=training_scene_seed(self.settings.seed, self._episode), options=options)
            seconds["reset"] = seconds.get("reset", 0.0) + time.perf_counter() - t0
            try:
                self._state = (obs["heightmap"], self._act(obs["heightmap"], epsilon))
            except NothingFeasible as e:  # a scene whose target starts out of the cell's reach teaches nothing
                passed_over += 1
                if passed_over == MAX_SCENES_OUT_OF_REACH:
                    raise NothingFeasible(f"{passed_over} training scenes in a row start with the target out of "
                                          f"reach; the last: {e}") from None
        heightmap, action = self._state
        t0 = time.perf_counter()
        obs, reward, terminated, truncated, info = self.env.step(action.as_env_action())
        seconds["sim"] = time.perf_counter() - t0
        seconds.update(info.get("seconds", {}))
        next_heightmap = obs["heightmap"]
        t0 = time.perf_counter()
        held = bool(info["target_held"])
        next_action = None
        if bootstraps(self.settings.method, terminated, held):
            try:
                next_action = self._act(next_heightmap, epsilon)
            except NothingFeasible:  # the action left the target out of reach: the episode ends, worth nothing after
                truncated = info["out_of_reach"] = True
        seconds["forward"] = time.perf_counter() - t0
        changed = held or heightmap_changed(heightmap, next_heightmap, self.cfg.reward)
        value = next_value(None if next_action is None else next_action.greedy.q_value, changed)
        label = float(reward) + self.cfg.learning.discount * value
        ended = terminated or truncated
        if ended:
            self._state = None
        else:
            assert next_action is not None  # not terminated: the label bootstraps, so it was chosen
            self._state = (next_heightmap, next_action)
        return Transition(heightmap, action, float(reward), label, bool(terminated), bool(truncated), info,
                          self._phase, self._episode, self.index, seconds)

    def _act(self, heightmap: np.ndarray, epsilon: float) -> Action:
        return self.agent.act(heightmap, epsilon=epsilon, primitive=Primitive.GRASP if self._phase == 1 else None,
                              feasible=self.env.action_mask())
