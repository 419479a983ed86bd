"""Deep Q-learning of the push and grasp networks, as VPG, in the paper's two phases. Read top to bottom.

One training step = one action in the cell:

1. the agent picks an action on the current heightmap (ε-greedy, :mod:`stablegrasp.policy.agent`);
2. the cell executes it; the reward function scores it (:mod:`stablegrasp.learning.rewards`);
3. the label is y = r + γ V(s'), V(s') the Q value of the greedy action on the next heightmap, with
   VPG's rule that an action which changed nothing (no detectable heightmap change, nothing held)
   has no future (V = 0): a refused or empty action is worth 0, not half of the state's value, so a
   greedy policy stops repeating it at once. A budget truncation bootstraps. A terminated episode
   (target held, or gone) has V = 0 for ours; VPG's trainer knows no episode ends and bootstraps
   after a successful grasp too, from the heightmap left where the target was (without this its
   push Q, 0.5 + γ V on every push that moves something, reaches 1 = a perfect grasp's Q, and the
   larger-maximum rule chose pushes only);
4. Huber loss between y and Q(s, a) at the executed pixel only -- for a grasp at both rotations k
   and k + R/2, which are the same grasp -- and one optimiser step;
5. the sample goes into the replay buffer with its surprise |Q(s, a) - y|; ``replay_batch`` samples
   drawn by surprise are trained on the same way and their surprise updated.

Phases (method ``ours``): (1) grasps only, target alone at the centre ("alone" scenes), only the grasp
network learns, until the rolling grasp success over the last ``phase1_window`` grasps reaches
``phase1_success`` or ``phase1_max_steps`` actions have passed -- checked at episode ends; (2)
clutter, both primitives, both networks. VPG: phase 2 from the first step. ε decays linearly from
``epsilon_start`` to ``epsilon_end`` over ``epsilon_decay_steps`` actions, restarting with each phase
(phase 2 has a push network to learn from scratch).

Optimiser: Adam, learning rate ``learning.learning_rate``, weight decay ``learning.weight_decay``.

Seeds: the training scene of episode e in a run with seed S has seed
``TRAIN_SEED_BASE + S * SEEDS_PER_RUN + e`` (>= 1,000,000); evaluation uses seeds 0, 1, 2, ...,
so the two never overlap (:func:`training_scene_seed` refuses an episode past ``SEEDS_PER_RUN``).

Run directory: settings.json, actions.jsonl (one line per action), checkpoint.pt (atomic, at the
first episode end after every ``checkpoint_every`` actions, and at the end), weights.pt (the
policy, after every checkpoint), learning_curves.png.
"""

from __future__ import annotations

import json
import random
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
import torch.nn.functional as F

from stablegrasp import __version__
from stablegrasp.config import ObjectSetConfig, config_to_dict
from stablegrasp.geometry.heightmap import heightmap_changed
from stablegrasp.learning.checkpoint import load_checkpoint, save_checkpoint
from stablegrasp.learning.curves import plot_learning_curves
from stablegrasp.learning.replay import ReplayBuffer
from stablegrasp.learning.rewards import make_reward
from stablegrasp.policy.agent import Action, Agent
from stablegrasp.policy.selection import GRASP, PRIMITIVE_NAMES, PUSH
from stablegrasp.storage import write_json
from stablegrasp.world.env import GraspEnv, named_depth_noise

TRAIN_SEED_BASE = 1_000_000
SEEDS_PER_RUN = 100_000


def training_scene_seed(run_seed: int, episode: int) -> int:
    """Scene seed of a training episode; disjoint from evaluation seeds 0..TRAIN_SEED_BASE-1."""
    if not 0 <= episode < SEEDS_PER_RUN or run_seed < 0:
        raise ValueError(f"episode {episode} / run seed {run_seed} outside the training seed scheme")
    return TRAIN_SEED_BASE + run_seed * SEEDS_PER_RUN + episode


@dataclass(frozen=True)
class TrainSettings:
    """What a run was asked to do; recorded in settings.json and checked on --resume."""

    method: str = "ours"  # ours | vpg
    entropy_gate: bool = True
    action_prior: bool = True
    stability_reward: bool = True
    steps: int = 3000  # actions in total, both phases
    seed: int = 0
    depth_noise: str | None = None  # wrist camera noise model (l515, d435) or None


def resolved_settings(cfg: ObjectSetConfig, settings: TrainSettings) -> dict[str, Any]:
    """Everything that decides the run, as plain data."""
    return {
        "version": __version__,
        **asdict(settings),
        "optimiser": "Adam",
        "learning_rate": cfg.learning.learning_rate,
        "weight_decay": cfg.learning.weight_decay,
        "loss": "Huber (smooth L1, delta 1) at the executed pixel",
        "centre_channel": "proximity",  # the networks' second input (policy/network.py)
        "scene_seeds": f"{TRAIN_SEED_BASE} + seed * {SEEDS_PER_RUN} + episode",
        "config": config_to_dict(cfg),
    }


def epsilon_at(step_in_phase: int, cfg: ObjectSetConfig) -> float:
    """ε after ``step_in_phase`` actions of the current phase: linear decay, then constant."""
    lc = cfg.learning
    fraction = min(step_in_phase / max(lc.epsilon_decay_steps, 1), 1.0)
    return lc.epsilon_start + fraction * (lc.epsilon_end - lc.epsilon_start)


@dataclass
class StepTimes:
    """Wall seconds of one training step, by part."""

    sim: float = 0.0  # the primitive and the re-capture in the cell
    forward: float = 0.0  # both networks, all rotations, on the next heightmap
    backward: float = 0.0  # loss and optimiser step on the executed action
    replay: float = 0.0  # drawing and training on replayed samples


class Trainer:
    def __init__(
        self,
        cfg: ObjectSetConfig,
        settings: TrainSettings,
        out_dir: Path,
        *,
        make_env: Callable[[ObjectSetConfig, Any], GraspEnv] | None = None,
        start_phase: int | None = None,
    ) -> None:
        """``make_env(cfg, reward)``: the environment factory (tests pass one with a fake cell);
        ``start_phase``: begin in this phase instead of the method's first (benchmarks time phase 2)."""
        self.cfg, self.settings, self.out = cfg, settings, Path(out_dir)
        self.resolved = resolved_settings(cfg, settings)
        torch.manual_seed(settings.seed)
        random.seed(settings.seed)
        self.rng = np.random.default_rng(settings.seed)  # replay draws
        self.agent = Agent(
            cfg,
            settings.method,
            entropy_gate=settings.entropy_gate,
            action_prior=settings.action_prior,
            seed=settings.seed + 1,
        )
        self.optimiser = torch.optim.Adam(
            self.agent.nets.parameters(), lr=cfg.learning.learning_rate, weight_decay=cfg.learning.weight_decay
        )
        self.replay = ReplayBuffer(cfg.learning.replay_capacity, cfg.heightmap.pixels)
        reward = make_reward(settings.method, cfg.reward, stability=settings.stability_reward)
        if make_env:
            self.env = make_env(cfg, reward)
        else:
            self.env = GraspEnv(cfg, reward=reward, depth_noise=named_depth_noise(settings.depth_noise))
        # Progress, all saved in checkpoints.
        self.step = 0
        self.phase = start_phase or (1 if settings.method == "ours" else 2)
        self.phase_start_step = 0
        self.phase2_start_step: int | None = None if self.phase == 1 else 0
        self.episode = 0
        self.episodes: list[tuple[int, bool]] = []  # (step at its end, target held)
        self.grasps: list[tuple[int, bool]] = []  # (step, target held)
        self.times: list[StepTimes] = []
        self.reset_seconds: list[float] = []  # building each episode's scene (not part of a step)
        self.last_checkpoint_step = 0

    # -- the loop ------------------------------------------------------------------------------------

    def run(self, *, progress: bool = True) -> None:
        lc = self.cfg.learning
        write_json(self.out / "settings.json", self.resolved)
        bar = _progress_bar(self.settings.steps, self.step, progress)
        heightmap = self._new_episode()
        action = self._act(heightmap)
        log = (self.out / "actions.jsonl").open("a")
        try:
            while self.step < self.settings.steps:
                times = StepTimes()
                t0 = time.perf_counter()
                obs, reward, terminated, truncated, info = self.env.step(action.as_env_action())
                times.sim = time.perf_counter() - t0
                self.step += 1
                next_heightmap = obs["heightmap"]

                # Bootstrap from the greedy value of the next state (its forward pass picks the next action too).
                t0 = time.perf_counter()
                held = bool(info["target_held"])
                bootstraps = not terminated or (self.settings.method == "vpg" and held)
                next_action = self._act(next_heightmap) if bootstraps else None
                times.forward = time.perf_counter() - t0
                changed = held or heightmap_changed(heightmap, next_heightmap, self.cfg.reward)
                value = next_action.greedy.q_value if next_action is not None and changed else 0.0
                label = reward + lc.discount * value

                t0 = time.perf_counter()
                d = action.decision
                predicted = self._learn(heightmap, d.primitive, d.rotation, d.row, d.col, label)
                times.backward = time.perf_counter() - t0
                self.replay.add(heightmap, d.primitive, d.rotation, d.row, d.col, label, abs(predicted - label))

                t0 = time.perf_counter()
                primitives = (GRASP,) if self.phase == 1 else (GRASP, PUSH)
                for _ in range(lc.replay_batch):
                    sample = self.replay.sample(self.rng, primitives)
                    if sample is not None:
                        q = self._learn(sample.heightmap, sample.primitive, sample.rotation, sample.row, sample.col, sample.label)
                        self.replay.update_surprise(sample.index, abs(q - sample.label))
                times.replay = time.perf_counter() - t0
                self.times.append(times)

                if d.primitive == GRASP:
                    self.grasps.append((self.step, bool(info["target_held"])))
                log.write(json.dumps(self._log_line(action, reward, label, predicted, info, times)) + "\n")
                bar.update(1)
                bar.set_postfix_str(self._postfix(times))

                if terminated or truncated:
                    self.episodes.append((self.step, bool(info["target_held"])))
                    self.episode += 1
                    self._maybe_end_phase1()
                    if self.step - self.last_checkpoint_step >= lc.checkpoint_every:
                        log.flush()
                        self.save()
                    if self.step < self.settings.steps:
                        heightmap = self._new_episode()
                        action = self._act(heightmap)
                else:
                    heightmap, action = next_heightmap, next_action
        finally:
            log.close()
            bar.close()
        self.save()
        plot_learning_curves(self.episodes, self.grasps, self.out / "learning_curves.png",
                             title=self._title(), phase2_start=self.phase2_start_step)

    def _new_episode(self) -> np.ndarray:
        phase_name = "alone" if self.phase == 1 else "clutter"
        t0 = time.perf_counter()
        obs, _ = self.env.reset(seed=training_scene_seed(self.settings.seed, self.episode), options={"phase": phase_name})
        self.reset_seconds.append(time.perf_counter() - t0)
        return obs["heightmap"]

    def _act(self, heightmap: np.ndarray) -> Action:
        epsilon = epsilon_at(self.step - self.phase_start_step, self.cfg)
        return self.agent.act(heightmap, epsilon=epsilon, grasp_only=self.phase == 1, feasible=self.env.action_mask())

    def _learn(self, heightmap: np.ndarray, primitive: int, k: int, row: int, col: int, label: float) -> float:
        """One optimiser step on the Huber loss at the executed pixel; returns Q(s, a) before the step."""
        nets = self.agent.nets
        nets.train()
        net = nets.push if primitive == PUSH else nets.grasp
        r = nets.rotations
        ks = torch.tensor([k] if primitive == PUSH else [k, (k + r // 2) % r])
        q = net(torch.as_tensor(heightmap, dtype=torch.float32), ks)[:, row, col]
        loss = F.smooth_l1_loss(q, torch.full_like(q, label), reduction="sum")
        self.optimiser.zero_grad(set_to_none=True)
        loss.backward()
        self.optimiser.step()
        return float(q[0].detach())

    def _maybe_end_phase1(self) -> None:
        lc = self.cfg.learning
        if self.phase != 1:
            return
        recent = [held for _, held in self.grasps[-lc.phase1_window:]]
        converged = len(recent) >= lc.phase1_window and np.mean(recent) >= lc.phase1_success
        if converged or self.step >= lc.phase1_max_steps:
            self.phase, self.phase_start_step = 2, self.step
            self.phase2_start_step = self.step

    # -- reporting -----------------------------------------------------------------------------------

    def rolling_success(self, window: int = 200) -> tuple[float | None, float | None]:
        """(target success over the last ``window`` episodes, grasp success over the last ``window`` grasps)."""
        eps = [held for _, held in self.episodes[-window:]]
        grs = [held for _, held in self.grasps[-window:]]
        return (float(np.mean(eps)) if eps else None), (float(np.mean(grs)) if grs else None)

    def _postfix(self, times: StepTimes) -> str:
        target, grasp = self.rolling_success(self.cfg.learning.phase1_window)
        eps = epsilon_at(self.step - self.phase_start_step, self.cfg)
        fmt = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
        total = times.sim + times.forward + times.backward + times.replay
        return f"phase {self.phase} ε {eps:.2f} target {fmt(target)} grasp {fmt(grasp)} {total:.2f}s/step"

    def _log_line(self, action: Action, reward: float, label: float, predicted: float, info: dict, times: StepTimes) -> dict:
        d = action.decision
        return {
            "step": self.step,
            "phase": self.phase,
            "episode": self.episode,
            "primitive": PRIMITIVE_NAMES[d.primitive],
            "pixel": [d.row, d.col],
            "rotation": d.rotation,
            "explored": action.explored,
            "entropy": action.entropy,
            "q": predicted,
            "label": label,
            "reward": reward,
            "target_held": info["target_held"],
            "held_id": info["held_id"],
            "drift_mm": info["drift_mm"],
            "rotation_deg": info["rotation_deg"],
            "refused": info["refused"],
            "grasp_outcome": info["grasp_outcome"],
            "seconds": asdict(times),
        }

    def _title(self) -> str:
        s = self.settings
        off = [name for name, on in (("gate", s.entropy_gate), ("prior", s.action_prior), ("stability", s.stability_reward)) if not on]
        return f"{self.cfg.name} / {s.method}" + (f" (no {', no '.join(off)})" if off and s.method == "ours" else "")

    # -- checkpoints ---------------------------------------------------------------------------------

    def save(self) -> None:
        """Checkpoint (atomic) and the policy's weights file."""
        state = {
            "nets": self.agent.nets.state_dict(),
            "optimiser": self.optimiser.state_dict(),
            "replay": self.replay.state_dict(),
            "step": self.step,
            "phase": self.phase,
            "phase_start_step": self.phase_start_step,
            "phase2_start_step": self.phase2_start_step,
            "episode": self.episode,
            "episodes": self.episodes,
            "grasps": self.grasps,
            "times": [asdict(t) for t in self.times],
            "rng": {
                "replay": self.rng.bit_generator.state,
                "agent": self.agent.rng.bit_generator.state,
                "torch": torch.get_rng_state(),
                "python": list(random.getstate()[1]) + [random.getstate()[0], random.getstate()[2]],
            },
        }
        save_checkpoint(self.out / "checkpoint.pt", state, self.resolved)
        self.agent.save(self.out / "weights.pt")
        self.last_checkpoint_step = self.step

    def restore(self) -> None:
        """Continue from RUN_DIR/checkpoint.pt; the action log is cut back to the checkpoint's step."""
        # Without the gate the entropy threshold plays no part (VPG, --no-entropy-gate): a recalibrated
        # threshold must not stop such a run from resuming.
        unused = () if self.settings.entropy_gate else ("config.entropy.threshold",)
        state = load_checkpoint(self.out / "checkpoint.pt", self.resolved, unused)
        self.agent.nets.load_state_dict(state["nets"])
        self.optimiser.load_state_dict(state["optimiser"])
        self.replay.load_state_dict(state["replay"])
        self.step, self.phase = int(state["step"]), int(state["phase"])
        self.phase_start_step, self.phase2_start_step = int(state["phase_start_step"]), state["phase2_start_step"]
        self.episode = int(state["episode"])
        self.episodes = [(int(s), bool(h)) for s, h in state["episodes"]]
        self.grasps = [(int(s), bool(h)) for s, h in state["grasps"]]
        self.times = [StepTimes(**t) for t in state["times"]]
        self.rng.bit_generator.state = state["rng"]["replay"]
        self.agent.rng.bit_generator.state = state["rng"]["agent"]
        torch.set_rng_state(state["rng"]["torch"])
        py = state["rng"]["python"]
        random.setstate((py[-2], tuple(py[:-2]), py[-1]))
        self.last_checkpoint_step = self.step
        _truncate_log(self.out / "actions.jsonl", self.step)


def _truncate_log(path: Path, last_step: int) -> None:
    """Drop log lines written after the checkpoint (they will be redone)."""
    if not path.is_file():
        return
    kept = [line for line in path.read_text().splitlines() if line.strip() and json.loads(line)["step"] <= last_step]
    path.write_text("".join(line + "\n" for line in kept))


def _progress_bar(total: int, initial: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, disable=not enabled, unit="action", dynamic_ncols=True)
