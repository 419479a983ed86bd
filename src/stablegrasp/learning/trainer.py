"""Deep Q-learning of the push and grasp networks, as VPG, in the paper's two phases. Read top to bottom.

One training step = one action in the cell:

1. a rollout (:mod:`stablegrasp.learning.rollout`) picks an action on the current heightmap
   (ε-greedy, :mod:`stablegrasp.policy.agent`), the cell executes it, the reward function scores it
   (:mod:`stablegrasp.learning.rewards`);
2. the label is y = r + γ V(s'), V(s') the Q value of the greedy action on the next heightmap, with
   VPG's rule that an action which changed nothing (no detectable heightmap change, nothing held)
   has no future (V = 0): a refused or empty action is worth 0, not half of the state's value, so a
   greedy policy stops repeating it at once. A budget truncation bootstraps. A terminated episode
   (target held, or gone) has V = 0 for ours; VPG's trainer knows no episode ends and bootstraps
   after a successful grasp too, from the heightmap left where the target was (without this its
   push Q, 0.5 + γ V on every push that moves something, reaches 1 = a perfect grasp's Q, and the
   larger-maximum rule chose pushes only);
3. the learner: Huber loss between y and Q(s, a) at the executed pixel only -- for a grasp at both
   rotations k and k + R/2, which are the same grasp -- and one optimiser step;
4. the sample goes into the replay buffer with its surprise |Q(s, a) - y|; then ``replay_ratio``
   updates, each on ``replay_batch`` samples drawn by surprise and trained together at their
   executed rotations, whose surprises are updated.

Where the actions come from (``TrainSettings.workers``): 0, one rollout in this process that shares
the learner's networks (each action sees the weights of every update before it); N, N Ray actors
(:mod:`stablegrasp.learning.actors`), each with its own cell and a CPU copy of the policy refreshed
every ``learning.actor_sync_every`` of its actions, while this process learns on what they send.

Phases (method ``ours``): (1) grasps only, target alone at the centre ("alone" scenes), only the grasp
network learns, until the rolling grasp success over the last ``phase1_window`` grasps reaches
``phase1_success`` or ``phase1_max_steps`` actions have passed, or for exactly ``phase1_steps``
actions where a set gives that -- checked at episode ends; (2)
clutter, both primitives, both networks. VPG: phase 2 from the first step, as VPG's paper trains it;
``Method.two_phase`` (:mod:`stablegrasp.method`) gives VPG the paper's phase 1 too (VPG's rewards and
rule, our phases). ε decays linearly from ``epsilon_start`` to ``epsilon_end`` over
``epsilon_decay_steps`` actions, restarting with each phase (phase 2 has a push network to learn from scratch).

Optimiser: Adam, learning rate ``learning.learning_rate``, weight decay ``learning.weight_decay``.

Seeds: the training scene of episode e in a run with seed S has seed
``TRAIN_SEED_BASE + S * SEEDS_PER_RUN + e`` (>= 1,000,000); evaluation uses seeds 0, 1, 2, ...,
so the two never overlap (:func:`training_scene_seed` refuses an episode past ``SEEDS_PER_RUN``).

Greedy curve (``eval_every`` > 0): every ``eval_every`` actions, and after the last, the learner
evaluates the greedy policy as it stands on the same ``eval_episodes`` fixed scenes (a seed range no
other run uses; the evaluator is the caller's, :func:`stablegrasp.evaluation.evaluate.greedy_curve_evaluator`)
and records target and grasp success with their 95% intervals. ``until_converged`` ends the run once
the last three points after phase 2 began agree within their intervals (:func:`stablegrasp.learning.curves.intervals_agree`),
but not before ``min_steps`` actions; ``steps`` is then the cap. Three points with 100-episode intervals
(about ±9 points) can agree on a plateau that a longer run climbs off: a floor is the rule's guard.
The policy at the best point after phase 2 began (target plus grasp success,
:func:`stablegrasp.learning.curves.curve_score`) is kept as ``best_weights.pt``: the curve's scenes are
a validation set, disjoint from the evaluation's, and a run's last weights can land on a dip.
One point of 100 episodes cannot rank a plateau's points, though: with ``select_episodes`` the
networks of the ``select_top`` best points are kept, and after the last action each is evaluated
greedily on that many fresh scenes (seeds from ``SELECTION_SEED_BASE``, which neither the curve nor
the evaluation uses); the best of them there (the same score, the later of equals) is
``selected_weights.pt``, and selection.json holds every candidate's figures (a run without a point
after phase 2 began has none, and its final policy is the selected one). The curve chose the
candidates, so they are chosen among on scenes that took no part in it.

Run directory: settings.json, actions.jsonl (one line per action), checkpoint.pt (atomic: at the
start, at the first episode end after every ``checkpoint_every`` actions, on Ctrl-C and at the end),
weights.pt (the policy of the newest checkpoint, rewritten on resume), learning_curves.png; with a
greedy curve, greedy_curve.json (with ``best_step``), greedy_curve.png and best_weights.pt (rewritten
from the checkpoint on resume); with a selection, selection.json and selected_weights.pt (a kill
during the selection resumes it: each candidate's figures are checkpointed). A resumed run keeps the
step count, ε, replay, each rollout's next episode and the log up to the checkpoint (trimmed
atomically; a line cut off by a kill is dropped with a warning); an episode that was under way at the
checkpoint is not continued (its rollout starts its next one). Temporary files a kill left mid-write are removed at the next start.
"""

from __future__ import annotations

import json
import random
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, Callable, Iterable, Protocol

import numpy as np
import torch
import torch.nn.functional as F

from stablegrasp.config import ObjectSetConfig
from stablegrasp.learning.checkpoint import load_checkpoint, save_checkpoint
from stablegrasp.learning.curves import curve_score, intervals_agree, plot_greedy_curve, plot_learning_curves
from stablegrasp.learning.progress import Progress, StepTimes, progress_bar, truncate_log
from stablegrasp.learning.replay import ReplayBuffer
from stablegrasp.learning.rollout import Rollout, Transition
from stablegrasp.learning.settings import TrainSettings, epsilon_at, resolved_settings
from stablegrasp.policy.agent import Agent
from stablegrasp.primitive import Primitive
from stablegrasp.storage import remove_stale_temporaries, write_json
from stablegrasp.world.env import GraspEnv

PROGRESS_WINDOW = 50  # episodes and grasps of the progress bar's rolling success rates
BEST_WEIGHTS = "best_weights.pt"  # the policy of the best greedy point after phase 2 began
SELECTED_WEIGHTS = "selected_weights.pt"  # the best of the best points' policies on the selection scenes


class ActionSource(Protocol):
    """Where the learner's transitions come from: the in-process rollout or the Ray actors."""

    def collect(self, epsilon: float, phase: int) -> Iterable[Transition]: ...

    def close(self) -> None: ...


class _InProcess:
    """One rollout sharing the learner's agent: one action per collect, the latest weights each time."""

    def __init__(self, rollout: Rollout) -> None:
        self.rollout = rollout

    def collect(self, epsilon: float, phase: int) -> list[Transition]:
        return [self.rollout.step(epsilon, phase)]

    def close(self) -> None:
        pass


class Trainer:
    def __init__(
        self,
        cfg: ObjectSetConfig,
        settings: TrainSettings,
        out_dir: Path,
        *,
        make_env: Callable[[ObjectSetConfig, Any], GraspEnv] | None = None,
        start_phase: int | None = None,
        device: str = "cpu",
        ray_address: str | None = None,
        greedy_eval: Callable[[Agent], dict] | None = None,
        select_eval: Callable[[Agent], dict] | None = None,
    ) -> None:
        """``make_env(cfg, reward)``: the environment factory of the in-process rollout (tests pass one
        with a fake cell); ``start_phase``: begin in this phase instead of the method's first
        (benchmarks time phase 2); ``device``: where the learner's networks live (cpu, cuda);
        ``ray_address``: the Ray cluster of the actors (None: a local Ray started for the run);
        ``greedy_eval(agent)``: one greedy-curve point, needed when ``settings.eval_every`` > 0;
        ``select_eval(agent)``: a candidate's figures on the selection scenes, needed when
        ``settings.select_episodes`` > 0."""
        if settings.eval_every > 0 and greedy_eval is None:
            raise ValueError("settings.eval_every needs a greedy_eval")
        if settings.select_episodes > 0 and (select_eval is None or settings.eval_every <= 0):
            raise ValueError("settings.select_episodes needs a greedy curve and a select_eval")
        if settings.select_top < 1:
            raise ValueError(f"settings.select_top must be >= 1, not {settings.select_top}")
        if settings.until_converged and settings.eval_every <= 0:
            raise ValueError("settings.until_converged needs settings.eval_every > 0")
        if settings.min_steps and not settings.until_converged:
            raise ValueError("settings.min_steps is the floor of until_converged")
        self.cfg, self.settings, self.out = cfg, settings, Path(out_dir)
        self.greedy_eval, self.select_eval = greedy_eval, select_eval
        self.resolved = resolved_settings(cfg, settings)
        self.device, self.ray_address = torch.device(device), ray_address
        torch.manual_seed(settings.seed)
        random.seed(settings.seed)
        self.rng = np.random.default_rng(settings.seed)  # replay draws
        self.agent = Agent(cfg, settings.method, seed=settings.seed + 1)
        self.agent.nets.to(self.device)
        self.optimiser = torch.optim.Adam(
            self.agent.nets.parameters(), lr=cfg.learning.learning_rate, weight_decay=cfg.learning.weight_decay
        )
        self.replay = ReplayBuffer(cfg.learning.replay_capacity, cfg.heightmap.pixels)
        self._make_env = make_env
        phase = start_phase or (1 if settings.method.phase1 else 2)
        self.progress = Progress(phase=phase, phase2_start_step=None if phase == 1 else 0,
                                 next_episodes=list(range(max(settings.workers, 1))))
        self.reset_seconds: list[float] = []  # building each episode's scene (not part of a step)
        self.arrivals: list[float] = []  # perf_counter when each action of this process reached the learner
        self.last_checkpoint_step = 0
        self.source: ActionSource | None = None
        # The networks at the best greedy points after phase 2 began, by step: the best one, or the
        # select_top best for a selection.
        self.candidates: dict[int, dict[str, torch.Tensor]] = {}

    # -- the loop ------------------------------------------------------------------------------------

    def run(self, *, progress: bool = True) -> None:
        """Train to ``steps`` actions (or convergence). Ctrl-C (KeyboardInterrupt) saves a checkpoint
        first, so that ``--resume`` goes on from the last action."""
        remove_stale_temporaries(self.out)
        write_json(self.out / "settings.json", self.resolved)
        if self.progress.step == 0:  # a checkpoint from the start: a run killed at any moment resumes
            self.save()
        bar = progress_bar(self.settings.steps, self.progress.step, progress)
        log = (self.out / "actions.jsonl").open("a")
        try:
            self.source = self._open_source()
            while self.progress.step < self.settings.steps and not self.converged():
                epsilon = epsilon_at(self.progress.step - self.progress.phase_start_step, self.cfg)
                for transition in self.source.collect(epsilon, self.progress.phase):
                    if self.progress.step >= self.settings.steps or self.converged():
                        break  # actors may send more than the run needs; what is left over is dropped
                    self._consume(transition, log)
                    bar.update(1)
                    bar.set_postfix_str(self._postfix(self.progress.times[-1]))
                    if self.settings.eval_every > 0 and self.progress.step % self.settings.eval_every == 0:
                        self._greedy_point()
        except KeyboardInterrupt:
            log.flush()
            self.save()
            raise
        finally:
            log.close()
            bar.close()
            if self.source is not None:
                self.source.close()
        if self.settings.eval_every > 0 and (not self.progress.curve or self.progress.curve[-1]["step"] != self.progress.step):
            self._greedy_point()
        self.save()
        if self.settings.select_episodes > 0:
            self._select()
        plot_learning_curves(self.progress.episodes, self.progress.grasps, self.out / "learning_curves.png",
                             title=self._title(), phase2_start=self.progress.phase2_start_step)

    def converged(self) -> bool:
        """Whether the run asked to stop at convergence, has passed its floor, and its greedy curve has converged."""
        return (self.settings.until_converged and self.progress.step >= self.settings.min_steps
                and self.curve_converged())

    def curve_converged(self) -> bool:
        """Whether the greedy curve's last points agree, counting only points after phase 2 began: in
        phase 1 the push network has not trained, and a curve that agreed there would stop a run
        before it ever trained in clutter."""
        return intervals_agree(self._phase2_points())

    def best_step(self) -> int | None:
        """The step of the best greedy point after phase 2 began (:func:`curve_score`; the later of
        equals), whose policy is ``best_weights.pt``; None before there is one."""
        ranked = ranked_steps(self._phase2_points())
        return ranked[0] if ranked else None

    def selection_pending(self) -> bool:
        """Whether a selection was asked for and some candidate has no figures on its scenes yet."""
        return self.settings.select_episodes > 0 and bool(set(self.candidates) - {p["step"] for p in self._selected()})

    def _selected(self) -> list[dict]:
        """The selection figures that still count: of a kept candidate, on the asked number of scenes
        (a resumed run may have gone on, or been given another ``select_episodes``)."""
        return [p for p in self.progress.selection
                if p["step"] in self.candidates and p["episodes"] == self.settings.select_episodes]

    def _phase2_points(self) -> list[dict]:
        start = self.progress.phase2_start_step
        return [] if start is None else [p for p in self.progress.curve if p["step"] > start]

    def _greedy_point(self) -> None:
        """Evaluate the greedy policy as it stands; keep and draw the point."""
        # (greedy_eval is None only with eval_every 0, when no point is drawn: __init__ checks; hence the ignore)
        self.progress.curve.append({"step": self.progress.step, **self.greedy_eval(self.agent)})  # type: ignore[misc]
        kept = ranked_steps(self._phase2_points())[: self.settings.select_top if self.settings.select_episodes else 1]
        if self.progress.step in kept:
            state = self.agent.nets.state_dict()
            self.candidates[self.progress.step] = {k: v.detach().cpu().clone() for k, v in state.items()}
        self.candidates = {step: nets for step, nets in self.candidates.items() if step in kept}
        if self.best_step() == self.progress.step:  # the best point so far: keep this policy
            self.agent.save(self.out / BEST_WEIGHTS)
        write_json(self.out / "greedy_curve.json", {"points": self.progress.curve, "converged": self.curve_converged(),
                                                    "best_step": self.best_step(), "eval_every": self.settings.eval_every})
        plot_greedy_curve(self.progress.curve, self.out / "greedy_curve.png", title=self._title(),
                          phase2_start=self.progress.phase2_start_step)

    def _select(self) -> None:
        """Evaluate each candidate not yet evaluated on the selection scenes (checkpointing after
        each), then write selection.json and the chosen one's policy as selected_weights.pt."""
        self.progress.selection = self._selected()
        done = {p["step"] for p in self.progress.selection}
        scratch = Agent(self.cfg, self.settings.method, seed=self.settings.seed + 1)
        for step in sorted(set(self.candidates) - done):
            scratch.nets.load_state_dict(self.candidates[step])
            print(f"{self.out}: the policy of step {step} on {self.settings.select_episodes} selection scenes",
                  file=sys.stderr)
            self.progress.selection.append({"step": step, **self.select_eval(scratch)})  # type: ignore[misc]
            self.save()
        if self.progress.selection:
            chosen = ranked_steps(self.progress.selection)[0]
            self.agent.save(self.out / SELECTED_WEIGHTS, state_dict=self.candidates[chosen])
        else:  # no point after phase 2 began: the final policy is the only one there is
            chosen = self.progress.step
            self.agent.save(self.out / SELECTED_WEIGHTS)
        write_json(self.out / "selection.json", {
            "selected_step": chosen, "best_step": self.best_step(), "episodes": self.settings.select_episodes,
            "candidates": sorted(self.progress.selection, key=lambda p: p["step"]),
        })

    def _open_source(self) -> ActionSource:
        if self.settings.workers == 0:
            return _InProcess(Rollout(self.cfg, self.settings, next_episode=self.progress.next_episodes[0],
                                      agent=self.agent, make_env=self._make_env))
        from stablegrasp.learning.actors import ActorPool

        return ActorPool(self.cfg, self.settings, self.progress.next_episodes, self.agent.nets, address=self.ray_address)

    def _consume(self, t: Transition, log) -> None:
        """Learn from one transition, log it, and keep the run's books (episodes, phase, checkpoints)."""
        lc = self.cfg.learning
        self.progress.step += 1
        self.arrivals.append(time.perf_counter())
        times = StepTimes(sim=t.seconds.get("sim", 0.0), capture=t.seconds.get("capture", 0.0),
                          forward=t.seconds.get("forward", 0.0))
        if "reset" in t.seconds:
            self.reset_seconds.append(t.seconds["reset"])
        d = t.action.decision
        with times.timing("backward"):
            predicted = float(self._learn([(t.heightmap, d.primitive, d.rotation, d.row, d.col, t.label)])[0])
        self.replay.add(t.heightmap, d.primitive, d.rotation, d.row, d.col, t.label, abs(predicted - t.label))
        with times.timing("replay"):
            self._learn_from_replay()
        self.progress.times.append(times)

        if d.primitive == Primitive.GRASP:
            self.progress.grasps.append((self.progress.step, bool(t.info["target_held"])))
        log.write(json.dumps(self._log_line(t, predicted, times)) + "\n")
        self.progress.next_episodes[t.rollout] = t.episode + len(self.progress.next_episodes)
        if t.ended:
            self.progress.episodes.append((self.progress.step, bool(t.info["target_held"])))
            self.progress.episode += 1
            self._maybe_end_phase1()
            if self.progress.step - self.last_checkpoint_step >= lc.checkpoint_every:
                log.flush()
                self.save()

    def _learn_from_replay(self) -> None:
        """``replay_ratio`` optimiser steps on batches drawn from replay (grasps only in phase 1),
        each updating its samples' surprise."""
        lc = self.cfg.learning
        primitives = (Primitive.GRASP,) if self.progress.phase == 1 else (Primitive.GRASP, Primitive.PUSH)
        for _ in range(lc.replay_ratio):
            samples = [s for s in (self.replay.sample(self.rng, primitives) for _ in range(lc.replay_batch)) if s]
            if samples:
                q = self._learn([(s.heightmap, s.primitive, s.rotation, s.row, s.col, s.label) for s in samples])
                for sample, value in zip(samples, q):
                    self.replay.update_surprise(sample.index, abs(float(value) - sample.label))

    def _learn(self, samples: list[tuple[np.ndarray, int, int, int, int, float]]) -> np.ndarray:
        """One optimiser step on the summed Huber loss of (heightmap, primitive, k, row, col, label)
        samples, each at its executed pixel (a grasp at k and k + R/2); returns each Q(s, a) before it."""
        nets = self.agent.nets
        nets.train()
        r = nets.rotations
        loss = torch.zeros((), device=self.device)
        predicted = torch.zeros(len(samples))
        for primitive, net in ((Primitive.PUSH, nets.push), (Primitive.GRASP, nets.grasp)):
            chosen = [i for i, s in enumerate(samples) if s[1] == primitive]
            if not chosen:
                continue
            copies = 1 if primitive == Primitive.PUSH else 2
            heightmaps = torch.as_tensor(np.stack([samples[i][0] for i in chosen]), dtype=torch.float32,
                                         device=self.device).repeat_interleave(copies, dim=0)
            ks = torch.tensor([(samples[i][2] + c * (r // 2)) % r for i in chosen for c in range(copies)])
            rows = torch.tensor([samples[i][3] for i in chosen]).repeat_interleave(copies)
            cols = torch.tensor([samples[i][4] for i in chosen]).repeat_interleave(copies)
            labels = torch.tensor([samples[i][5] for i in chosen], dtype=torch.float32).repeat_interleave(copies)
            q = net(heightmaps, ks)[torch.arange(len(ks)), rows, cols]
            loss = loss + F.smooth_l1_loss(q, labels.to(self.device), reduction="sum")
            predicted[chosen] = q.detach().cpu()[::copies]
        self.optimiser.zero_grad(set_to_none=True)
        loss.backward()
        self.optimiser.step()
        return predicted.numpy()

    def _maybe_end_phase1(self) -> None:
        lc = self.cfg.learning
        if self.progress.phase != 1:
            return
        if lc.phase1_steps is not None:
            ended = self.progress.step >= lc.phase1_steps
        else:
            recent = [held for _, held in self.progress.grasps[-lc.phase1_window:]]
            converged = len(recent) >= lc.phase1_window and float(np.mean(recent)) >= lc.phase1_success
            ended = converged or self.progress.step >= lc.phase1_max_steps
        if ended:
            self.progress.phase, self.progress.phase_start_step = 2, self.progress.step
            self.progress.phase2_start_step = self.progress.step

    # -- reporting -----------------------------------------------------------------------------------

    def rolling_success(self, window: int = 200) -> tuple[float | None, float | None]:
        """(target success over the last ``window`` episodes, grasp success over the last ``window`` grasps)."""
        eps = [held for _, held in self.progress.episodes[-window:]]
        grs = [held for _, held in self.progress.grasps[-window:]]
        return (float(np.mean(eps)) if eps else None), (float(np.mean(grs)) if grs else None)

    def _postfix(self, times: StepTimes) -> str:
        target, grasp = self.rolling_success(PROGRESS_WINDOW)
        eps = epsilon_at(self.progress.step - self.progress.phase_start_step, self.cfg)
        fmt = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
        total = times.sim + times.forward + times.backward + times.replay
        return f"phase {self.progress.phase} ε {eps:.2f} target {fmt(target)} grasp {fmt(grasp)} {total:.2f}s/step"

    def _log_line(self, t: Transition, predicted: float, times: StepTimes) -> dict:
        d, info = t.action.decision, t.info
        return {
            "step": self.progress.step,
            "phase": t.phase,
            "episode": t.episode,
            "rollout": t.rollout,
            "primitive": Primitive(d.primitive).name.lower(),
            "pixel": [d.row, d.col],
            "rotation": d.rotation,
            "explored": t.action.explored,
            "entropy": t.action.entropy,
            "q": predicted,
            "label": t.label,
            "reward": t.reward,
            "target_held": info["target_held"],
            "held_id": info["held_id"],
            "drift_mm": info["drift_mm"],
            "rotation_deg": info["rotation_deg"],
            "refused": info["refused"],
            "grasp_outcome": info["grasp_outcome"],
            **({"out_of_reach": True} if info.get("out_of_reach") else {}),  # it truncated its episode (rollout)
            "seconds": {**asdict(times), **{k: v for k, v in t.seconds.items() if k not in asdict(times)}},
        }

    def _title(self) -> str:
        m = self.settings.method
        off = [name for name, on in (("gate", m.entropy_gate), ("prior", m.action_prior), ("stability", m.stability_reward),
                                     ("prior in exploration", m.prior_exploration)) if not on]
        phases = " (two phases)" if m.name == "vpg" and m.phase1 else ""
        return f"{self.cfg.name} / {m.name}{phases}" + (f" (no {', no '.join(off)})" if off and m.name == "ours" else "")

    # -- checkpoints ---------------------------------------------------------------------------------

    def save(self) -> None:
        """Checkpoint (atomic) and the policy's weights file."""
        state = {
            "nets": {k: v.cpu() for k, v in self.agent.nets.state_dict().items()},
            "optimiser": self.optimiser.state_dict(),
            "replay": self.replay.state_dict(),
            **self.progress.state_dict(),
            "candidates": self.candidates,
            "rng": {
                "replay": self.rng.bit_generator.state,
                "agent": self.agent.rng.bit_generator.state,
                "torch": torch.get_rng_state(),
                "python": list(random.getstate()[1]) + [random.getstate()[0], random.getstate()[2]],
            },
        }
        save_checkpoint(self.out / "checkpoint.pt", state, self.resolved)
        self.agent.save(self.out / "weights.pt")
        self.last_checkpoint_step = self.progress.step

    def restore(self) -> None:
        """Continue from RUN_DIR/checkpoint.pt; the action log is cut back to the checkpoint's step."""
        # Without the gate the entropy threshold plays no part (VPG, --no-entropy-gate): a recalibrated
        # threshold must not stop such a run from resuming.
        unused = () if self.settings.method.entropy_gate else ("config.entropy.threshold",)
        state = load_checkpoint(self.out / "checkpoint.pt", self.resolved, unused)
        self.agent.nets.load_state_dict(state["nets"])
        self.optimiser.load_state_dict(state["optimiser"])
        self.replay.load_state_dict(state["replay"])
        self.progress = Progress.from_state_dict(state)
        self.rng.bit_generator.state = state["rng"]["replay"]
        self.agent.rng.bit_generator.state = state["rng"]["agent"]
        torch.set_rng_state(state["rng"]["torch"])
        py = state["rng"]["python"]
        random.setstate((py[-2], tuple(py[:-2]), py[-1]))
        self.last_checkpoint_step = self.progress.step
        truncate_log(self.out / "actions.jsonl", self.progress.step)
        # A kill between the checkpoint and the weights file leaves weights older than the checkpoint,
        # and a greedy point after the checkpoint may have written best weights the curve no longer has.
        self.agent.save(self.out / "weights.pt")
        # 0.8.5's checkpoints hold the best point's networks alone; those from before 0.8.5 none.
        best = self.best_step()
        legacy = {best: state["best_nets"]} if state.get("best_nets") is not None and best is not None else {}
        self.candidates = {int(step): nets for step, nets in state.get("candidates", legacy).items()}
        if best is not None and best in self.candidates:
            self.agent.save(self.out / BEST_WEIGHTS, state_dict=self.candidates[best])
        else:
            (self.out / BEST_WEIGHTS).unlink(missing_ok=True)
        if self.selection_pending():  # a selection from before the run went on no longer describes it
            for name in (SELECTED_WEIGHTS, "selection.json"):
                (self.out / name).unlink(missing_ok=True)


def ranked_steps(points: list[dict]) -> list[int]:
    """The steps of greedy points, best first by :func:`curve_score`, the later of equals first."""
    return [int(p["step"]) for p in sorted(points, key=lambda p: (curve_score(p), p["step"]), reverse=True)]
