"""Greedy evaluation of a policy over seeded scenes or VPG test cases, in the env the trainer uses.

Evaluation scenes come from seeds ``seed, seed + 1, ...`` (default 0..N-1); training scenes come from
seeds of 1,000,000 and up (:func:`stablegrasp.learning.trainer.training_scene_seed`), so the two never
overlap. Every episode is in clutter (the set's own layout) with the set's action budget. The greedy
curve a training run draws (:func:`greedy_curve_evaluator`) uses seeds from CURVE_SEED_BASE
(700,000), which nothing else uses: not the final evaluation (0, 1, ...), nor studies of the gate
(development seeds from 800,000), nor calibration (900,000), nor training.

    stablegrasp evaluate --objects SET --policy P [--episodes N] [--workers N [--ray-address HOST:PORT]]

An episode depends on its job (seed, scene) alone: the env rebuilds the cell and reseeds its depth
noise at every reset, and the greedy policy draws no random numbers. So :func:`evaluate` (one env in
this process) and :func:`evaluate_parallel` (one env per Ray worker) return the same records, in job
order.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Protocol
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from stablegrasp import __version__
from stablegrasp.config import ObjectSetConfig, config_to_dict
from stablegrasp.errors import NothingFeasible, UserError
from stablegrasp.evaluation.metrics import EpisodeRecord, summarise
from stablegrasp.learning.rewards import make_reward
from stablegrasp.learning.settings import TrainSettings
from stablegrasp.learning.rollout import TRAIN_SEED_BASE
from stablegrasp.policy.agent import Action, Agent
from stablegrasp.policy.repeat import RepeatGuard
from stablegrasp.primitive import Primitive, RewardFn
from stablegrasp.world.env import GraspEnv, named_depth_noise, refusal_kind
from stablegrasp.world.objects.model import Scene


# (cfg, reward) -> env, as the trainer's: tests pass one that puts a fake cell in place of SimCell.
EnvFactory = Callable[[ObjectSetConfig, RewardFn], GraspEnv]


def make_eval_env(cfg: ObjectSetConfig, agent: Agent, depth_noise: str | None = None,
                  make_env: EnvFactory | None = None) -> GraspEnv:
    """The env of an evaluation, in clutter; the method's own reward only feeds the log. ``make_env``
    replaces the simulated cell's env (depth noise is then the factory's business)."""
    reward = make_reward(replace(agent.method, stability_reward=True), cfg.reward)  # whatever the run trained with
    if make_env is not None:
        return make_env(cfg, reward)
    return GraspEnv(cfg, reward=reward, phase="clutter", depth_noise=named_depth_noise(depth_noise))


def load_agent(weights: Path, cfg: ObjectSetConfig, entropy_threshold: float | None = None,
               action_prior: bool | None = None, finger_check: bool | None = None) -> Agent:
    """The policy of a weights file, gated at ``entropy_threshold`` nats instead of the file's own
    threshold, and selecting with the action prior or the gate's finger check on or off
    (``action_prior``, ``finger_check``) instead of as trained, when given. A UserError for a
    threshold or a finger check on weights without the gate, a threshold not finite and >= 0, and a
    prior on VPG's weights (its rule, the larger maximum of two plain Q maps, has none)."""
    agent = Agent.load(weights, cfg)
    if entropy_threshold is not None:
        if not agent.rule.entropy_gate:
            raise UserError(f"--entropy-threshold: {weights} chooses its primitive without the entropy gate")
        if not 0 <= entropy_threshold < math.inf:
            raise UserError(f"--entropy-threshold must be a finite number >= 0, not {entropy_threshold}")
    if action_prior is not None and agent.method.name != "ours":
        raise UserError(f"--action-prior: {weights} are {agent.method.name}'s, whose rule has no action prior")
    if finger_check is not None and not agent.rule.entropy_gate:
        raise UserError(f"--finger-check: {weights} chooses its primitive without the entropy gate, whose check it is")
    agent.set_rule(threshold=entropy_threshold, action_prior=action_prior, finger_check=finger_check)
    return agent


@dataclass(frozen=True)
class EvalSetup:
    """What an evaluation builds its env and policy from: plain data, so that it pickles to a Ray
    worker, which loads its own CPU copy of the policy from ``weights``. That path must be readable
    on every node: the shipped weights are in each node's package, a run directory needs a shared
    filesystem."""

    cfg: ObjectSetConfig
    weights: Path
    entropy_threshold: float | None = None  # nats; None: the weights' own
    depth_noise: str | None = None  # l515, d435 or None
    make_env: EnvFactory | None = None  # a module-level function, which a worker can import
    action_prior: bool | None = None  # None: as the weights were trained
    finger_check: bool | None = None  # None: as the weights were trained

    def build(self) -> tuple[GraspEnv, Agent]:
        agent = load_agent(self.weights, self.cfg, self.entropy_threshold, self.action_prior, self.finger_check)
        return make_eval_env(self.cfg, agent, self.depth_noise, self.make_env), agent


class StepObserver(Protocol):
    """Looks at every action of :func:`run_episode`: a study that classifies actions by the state they
    were chosen in (``scripts/grasp_failures.py``) without a loop of its own."""

    def before(self, env: GraspEnv, heightmap: np.ndarray, feasible: np.ndarray | None, action: Action) -> None:
        """The action chosen, before the env runs it (the cell still in the state it was chosen in)."""

    def after(self, info: dict) -> None:
        """The env's info of that action's step."""


def run_episode(env: GraspEnv, agent: Agent, *, seed: int, scene: Scene | None = None,
                observer: StepObserver | None = None) -> EpisodeRecord:
    """One greedy episode: act until the target is held, lost, or the budget is spent; the cell is
    asked about the greedy action first, and one it would refuse is passed over for the next best
    (:func:`~stablegrasp.policy.selection.best_accepted`); an action that was refused or changed
    nothing is not repeated in the same state, and a grasp that closed on nothing is followed by a
    push (:mod:`stablegrasp.policy.repeat`). A state in which the cell allows no action at all (the
    target out of its reach) ends the episode as a failure, ``out_of_reach``."""
    obs, _ = env.reset(seed=seed, options={"phase": "clutter", "scene": scene})
    record = EpisodeRecord(seed=seed)
    guard = RepeatGuard(agent.cfg.reward)
    done = False
    while not done:
        heightmap = obs["heightmap"]
        feasible = env.action_mask()
        try:
            action = agent.act(heightmap, primitive=guard.primitive(), excluded=guard.skip(None, heightmap),
                               feasible=feasible, check=lambda d: env.check((d.primitive, d.rotation, d.row, d.col)))
        except NothingFeasible:
            record.out_of_reach = True  # a failure: the cell leaves no action on the target
            break
        for primitive, reason in action.refused_ahead:
            _count(record.refused_ahead, primitive, reason)
        if observer:
            observer.before(env, heightmap, feasible, action)
        obs, _, terminated, truncated, info = env.step(action.as_env_action())
        if observer:
            observer.after(info)
        guard.tried(None, heightmap, action.decision, refused=not info["executed"],
                    missed=info["grasp_outcome"] == "closed_on_nothing")
        done = terminated or truncated
        record.actions += 1
        if action.decision.primitive == Primitive.GRASP:
            record.grasps += 1
            outcome = info["grasp_outcome"]
            record.grasp_outcomes[outcome] = record.grasp_outcomes.get(outcome, 0) + 1
        else:
            record.pushes += 1
        if info["refused"]:
            _count(record.refusals, action.decision.primitive, info["refused"])
        if info["target_held"]:
            record.success = True
            record.grasps_held_target += 1
            record.drift_mm.append(info["drift_mm"])
            record.rotation_deg.append(info["rotation_deg"])
    return record


def _count(counts: dict[str, int], primitive: Primitive, reason: str) -> None:
    kind = f"{Primitive(primitive).name.lower()}: {refusal_kind(reason)}"
    counts[kind] = counts.get(kind, 0) + 1


CURVE_SEED_BASE = 700_000  # greedy-curve scenes (--eval-episodes up to 10,000)
SELECTION_SEED_BASE = 750_000  # scenes of the choice among a run's best points (--select-episodes up to 10,000)


def greedy_curve_evaluator(cfg: ObjectSetConfig, episodes: int, depth_noise: str | None = None,
                           make_env: EnvFactory | None = None, first_seed: int = CURVE_SEED_BASE) -> Callable[[Agent], dict]:
    """What a training run calls every ``eval_every`` actions: the greedy policy of the agent as it
    stands, on the same ``episodes`` scenes each time (seeds ``first_seed``, +1, ...: CURVE_SEED_BASE
    for the curve, SELECTION_SEED_BASE for the choice among its best points), in an env of its own;
    returns a greedy-curve point without its step (:mod:`stablegrasp.learning.curves`)."""
    seeds = evaluation_seeds(first_seed, episodes)
    built: list[GraspEnv] = []

    def point(agent: Agent) -> dict:
        if not built:
            built.append(make_eval_env(cfg, agent, depth_noise, make_env))
        summary = summarise(evaluate(built[0], agent, seeded_jobs(seeds), progress=False))
        target, grasp = summary["target_success_rate"], summary["grasp_success_rate"]
        return {"target_success": target["value"], "target_ci": target["ci95"],
                "grasp_success": grasp["value"], "grasp_ci": grasp["ci95"] if grasp["n"] else None,
                "grasps": grasp["n"], "episodes": summary["episodes"], "push_ratio": summary["push_ratio"],
                "grasp_outcomes": summary["grasp_outcomes"], "seeds": f"{seeds[0]}..{seeds[-1]}"}

    return point


def training_evaluators(cfg: ObjectSetConfig, settings: TrainSettings, make_env: EnvFactory | None = None
                        ) -> tuple[Callable[[Agent], dict] | None, Callable[[Agent], dict] | None]:
    """The evaluators a run's settings ask the trainer for: the greedy curve's (with ``eval_every``)
    and the selection's (with ``select_episodes``), each under the run's depth noise; None where not."""
    greedy = select = None
    if settings.eval_every:
        greedy = greedy_curve_evaluator(cfg, settings.eval_episodes, settings.depth_noise, make_env)
    if settings.select_episodes:
        select = greedy_curve_evaluator(cfg, settings.select_episodes, settings.depth_noise, make_env,
                                        first_seed=SELECTION_SEED_BASE)
    return greedy, select


def evaluation_seeds(first: int, episodes: int) -> list[int]:
    """Seeds first..first+episodes-1, which must lie in 0..TRAIN_SEED_BASE-1 (ValueError if not)."""
    if first < 0 or first + episodes > TRAIN_SEED_BASE:
        raise ValueError(f"evaluation seeds must lie in 0..{TRAIN_SEED_BASE - 1}, below the training seeds")
    return list(range(first, first + episodes))


Job = tuple[int, Scene | None]  # (seed, scene); scene None: built from the seed


def evaluate(
    env: GraspEnv,
    agent: Agent,
    jobs: Iterable[Job],
    *,
    total: int | None = None,
    progress: bool = True,
) -> list[EpisodeRecord]:
    """One episode per (seed, scene) job, one after another in this process."""
    finished = ((i, run_episode(env, agent, seed=seed, scene=scene)) for i, (seed, scene) in enumerate(jobs))
    return _in_job_order(finished, total, f"evaluate {agent.cfg.name}/{agent.method.name}", progress)


def evaluate_parallel(setup: EvalSetup, jobs: Sequence[Job], *, workers: int, progress: bool = True) -> list[EpisodeRecord]:
    """The records :func:`evaluate` returns for these jobs, from ``workers`` Ray actors of one CPU
    each (Ray must be running: :func:`stablegrasp.cluster.ray_session`).

    Actors rather than tasks: an actor builds its env and policy once (about a second) and then takes
    episodes one at a time, as the serial loop does; a task per episode would rebuild them each time.
    An episode whose actor died is redone once on a fresh actor (:func:`stablegrasp.fanout.fan_out`).
    """
    import ray

    from stablegrasp.fanout import fan_out

    actor = ray.remote(num_cpus=1, max_restarts=0)(EpisodeWorker)
    finished = fan_out(jobs, lambda job, worker: worker.run.remote(*job), slots=workers,
                       new_slot=lambda: actor.remote(setup), label=lambda job: f"episode of seed {job[0]}")
    return _in_job_order(finished, len(jobs), f"evaluate {setup.cfg.name} on {workers} workers", progress)


class EpisodeWorker:
    """A Ray actor's state: one env and one CPU copy of the policy, for many episodes.

    Both are built on the first episode, not in ``__init__``: a UserError there (weights a node cannot
    read) then comes back as that episode's error rather than as an actor death that would be retried.
    """

    def __init__(self, setup: EvalSetup) -> None:
        self.setup = setup
        self.built: tuple[GraspEnv, Agent] | None = None

    def run(self, seed: int, scene: Scene | None) -> EpisodeRecord:
        if self.built is None:
            import torch

            torch.set_num_threads(1)  # the one CPU Ray gives the actor
            self.built = self.setup.build()
        env, agent = self.built
        return run_episode(env, agent, seed=seed, scene=scene)


def _in_job_order(finished: Iterable[tuple[int, EpisodeRecord]], total: int | None, desc: str,
                  progress: bool) -> list[EpisodeRecord]:
    """The records in job order, from (job index, record) pairs in the order the episodes finished;
    a progress bar over finished episodes meanwhile."""
    done: dict[int, EpisodeRecord] = {}
    wins = 0
    with tqdm(finished, total=total, desc=desc, disable=not progress, unit="ep") as bar:
        for index, record in bar:
            done[index] = record
            wins += record.success
            bar.set_postfix_str(f"success {wins}/{len(done)}")
    return [done[i] for i in sorted(done)]


def seeded_jobs(seeds: list[int]) -> Iterator[tuple[int, None]]:
    return ((s, None) for s in seeds)


CASE_TRIAL_SEEDS = 1000  # trial t of the i-th case draws its perturbation (and depth noise) from seed 1000 i + t


def case_jobs(cases: Sequence[Path], mesh_dir: Path | None = None, goals: Path | None = None,
              trials: int = 1) -> list[Job]:
    """``trials`` jobs per VPG test case, case after case, each with the case's goal as target (from
    ``goals``, default the shipped goals.json): the case as laid out when ``trials`` is 1, else each
    trial perturbed by :func:`stablegrasp.world.scenes.perturb_case`, so that no two trials are alike.
    Every case file is read (and refused when bad) before any episode runs."""
    from stablegrasp.world.scenes import DEFAULT_MESH_DIR, load_vpg_case, perturb_case

    if not 1 <= trials <= CASE_TRIAL_SEEDS:
        raise ValueError(f"trials must be 1..{CASE_TRIAL_SEEDS}, not {trials}")
    goals = goals or shipped_vpg_assets() / "goals.json"
    scenes = [load_vpg_case(case, mesh_dir or DEFAULT_MESH_DIR, goals) for case in cases]
    if trials == 1:
        return [(i, scene) for i, scene in enumerate(scenes)]
    seeds = [CASE_TRIAL_SEEDS * i + t for i in range(len(scenes)) for t in range(trials)]
    return [(seed, perturb_case(scenes[seed // CASE_TRIAL_SEEDS], seed)) for seed in seeds]


def xu_case_files() -> list[Path]:
    """The shipped case files of Xu et al.'s (2021) ten challenging cases, in their order."""
    from stablegrasp.world.objects.vpg_cases import read_xu_cases

    vpg = shipped_vpg_assets()
    return [vpg / "test-cases" / name for name in read_xu_cases(vpg / "goals.json")]


CASE_KEYS = ("target_success_rate", "grasp_success_rate", "mean_actions", "push_ratio")


def per_case(records: Sequence[EpisodeRecord], jobs: Sequence[Job]) -> dict[str, dict]:
    """The metrics of each case's trials, by case file name, from records in job order. Under Xu et
    al.'s names: completion is target success, goal grasp success is grasp success, and motions per
    completed trial is mean actions."""
    trials: dict[str, list[EpisodeRecord]] = {}
    for record, (_, scene) in zip(records, jobs, strict=True):
        if scene is None:
            raise ValueError("per_case takes the records of case jobs, not of seeded ones")
        trials.setdefault(Path(scene.meta["case"]).name, []).append(record)
    return {name: {k: v for k, v in summarise(group).items() if k in ("episodes", *CASE_KEYS)}
            for name, group in trials.items()}


def report(cfg: ObjectSetConfig, agent: Agent, records: list[EpisodeRecord], *,
           case_jobs_run: Sequence[Job] | None = None, **settings) -> dict:
    """The JSON of an evaluation: the metrics of :mod:`stablegrasp.evaluation.metrics`, the episodes, the
    settings, the version; with ``case_jobs_run`` (the case jobs the records came from, in order), each
    case's metrics under ``per_case`` (:func:`per_case`)."""
    result = {
        **summarise(records),
        "object_set": cfg.name,
        "method": agent.method.name,
        "policy": agent.metadata(),
        "settings": {**settings, "config": config_to_dict(cfg)},
        "per_episode": [vars(r) for r in records],
        "version": __version__,
    }
    if case_jobs_run is not None:
        result["per_case"] = per_case(records, case_jobs_run)
    return result


def shipped_vpg_assets() -> Path:
    """The package's copy of VPG's data: ``objects/blocks/``, ``test-cases/``, ``goals.json``."""
    from stablegrasp.world.scenes import DEFAULT_MESH_DIR

    return DEFAULT_MESH_DIR.parent.parent
