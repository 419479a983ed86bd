"""Greedy evaluation of a policy over seeded scenes or VPG test cases, in the env the trainer uses.

Evaluation scenes come from seeds ``seed, seed + 1, ...`` (default 0..N-1); training scenes come from
seeds of 1,000,000 and up (:func:`stablegrasp.learning.trainer.training_scene_seed`), so the two never
overlap. Every episode is in clutter (the set's own layout) with the set's action budget.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Iterator

from tqdm import tqdm

from stablegrasp import __version__
from stablegrasp.config import ObjectSetConfig, config_to_dict
from stablegrasp.evaluation.metrics import EpisodeRecord, summarise
from stablegrasp.learning.rewards import make_reward
from stablegrasp.learning.trainer import TRAIN_SEED_BASE
from stablegrasp.policy.agent import Agent
from stablegrasp.policy.repeat import RepeatGuard
from stablegrasp.policy.selection import GRASP
from stablegrasp.world.env import GraspEnv, named_depth_noise, refusal_kind
from stablegrasp.world.objects.model import Scene


def make_eval_env(cfg: ObjectSetConfig, agent: Agent, depth_noise: str | None = None) -> GraspEnv:
    """The env of an evaluation, in clutter; the method's own reward only feeds the log."""
    reward = make_reward(agent.method, cfg.reward, stability=True)
    return GraspEnv(cfg, reward=reward, phase="clutter", depth_noise=named_depth_noise(depth_noise))


def run_episode(env: GraspEnv, agent: Agent, *, seed: int, scene: Scene | None = None) -> EpisodeRecord:
    """One greedy episode: act until the target is held, lost, or the budget is spent; an action that
    was refused or changed nothing is not repeated in the same state (:mod:`stablegrasp.policy.repeat`)."""
    obs, _ = env.reset(seed=seed, options={"phase": "clutter", "scene": scene})
    record = EpisodeRecord(seed=seed)
    guard = RepeatGuard(agent.cfg.reward)
    done = False
    while not done:
        heightmap = obs["heightmap"]
        action = agent.act(heightmap, excluded=guard.skip(None, heightmap), feasible=env.action_mask())
        obs, _, terminated, truncated, info = env.step(action.as_env_action())
        guard.tried(None, heightmap, action.decision, refused=not info["executed"])
        done = terminated or truncated
        record.actions += 1
        if action.decision.primitive == GRASP:
            record.grasps += 1
            outcome = info["grasp_outcome"]
            record.grasp_outcomes[outcome] = record.grasp_outcomes.get(outcome, 0) + 1
        else:
            record.pushes += 1
        if info["refused"]:
            kind = f"{info['primitive']}: {refusal_kind(info['refused'])}"
            record.refusals[kind] = record.refusals.get(kind, 0) + 1
        if info["target_held"]:
            record.success = True
            record.grasps_held_target += 1
            record.drift_mm.append(info["drift_mm"])
            record.rotation_deg.append(info["rotation_deg"])
    return record


def evaluation_seeds(first: int, episodes: int) -> list[int]:
    seeds = list(range(first, first + episodes))
    if seeds and seeds[-1] >= TRAIN_SEED_BASE:
        raise ValueError(f"evaluation seeds must stay below {TRAIN_SEED_BASE}, where training seeds start")
    return seeds


def evaluate(
    env: GraspEnv,
    agent: Agent,
    jobs: Iterable[tuple[int, Scene | None]],
    *,
    total: int | None = None,
    progress: bool = True,
) -> list[EpisodeRecord]:
    """Run one episode per (seed, scene) job (scene None: built from the seed)."""
    records = []
    bar = tqdm(jobs, total=total, desc=f"evaluate {agent.cfg.name}/{agent.method}", disable=not progress, unit="ep")
    for seed, scene in bar:
        records.append(run_episode(env, agent, seed=seed, scene=scene))
        wins = sum(r.success for r in records)
        bar.set_postfix_str(f"success {wins}/{len(records)}")
    return records


def seeded_jobs(seeds: list[int]) -> Iterator[tuple[int, None]]:
    return ((s, None) for s in seeds)


def report(cfg: ObjectSetConfig, agent: Agent, records: list[EpisodeRecord], **settings) -> dict:
    """The JSON of an evaluation: the metrics of :mod:`stablegrasp.evaluation.metrics`, the episodes, the settings, the version."""
    return {
        **summarise(records),
        "object_set": cfg.name,
        "method": agent.method,
        "policy": agent.metadata(),
        "settings": {**settings, "config": config_to_dict(cfg)},
        "per_episode": [vars(r) for r in records],
        "version": __version__,
    }


def shipped_vpg_assets() -> Path:
    """The package's copy of VPG's data: ``objects/blocks/``, ``test-cases/``, ``goals.json``."""
    from stablegrasp.world.scenes import DEFAULT_MESH_DIR

    return DEFAULT_MESH_DIR.parent.parent
