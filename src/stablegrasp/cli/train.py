"""`stablegrasp train`: deep Q-learning of the push and grasp networks in the simulated cell.

    stablegrasp train --objects SET --method {ours,vpg} [--no-entropy-gate] [--no-action-prior]
                      [--no-stability-reward] [--two-phase] [--steps N] [--seed S] --out RUN_DIR [--resume]
                      [--depth-noise {l515,d435}] [--workers N [--ray-address HOST:PORT]]
                      [--device {auto,cpu,cuda}] [--eval-every N [--eval-episodes M] [--until-converged [--min-steps N]]
                      [--select-episodes E [--select-top K]]]

Writes into RUN_DIR: settings.json, actions.jsonl, checkpoint.pt, weights.pt (usable as
``--policy RUN_DIR``), learning_curves.png. See :mod:`stablegrasp.learning.trainer`.

``--workers N`` acts with N Ray actors (one CPU and one simulated cell each) while this process
learns (:mod:`stablegrasp.learning.actors`); 0, the default, acts in this process. Without
``--ray-address`` Ray starts inside the command; with it the actors run on that cluster.
``--device`` is the learner's (actors act on their CPU): auto takes CUDA when there is one.
``--eval-every N`` draws the greedy curve: every N actions the learner evaluates the greedy policy on
the same M fixed scenes (greedy_curve.json, greedy_curve.png); ``--until-converged`` stops the run
when its last three points agree within their 95% intervals, ``--steps`` being the cap and
``--min-steps`` the floor before which it never stops. ``--select-episodes E`` keeps the policies of
the curve's K best points (``--select-top``, default 3) and after the last action evaluates each on E
fresh scenes; the best there is selected_weights.pt (selection.json has every candidate's figures).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from stablegrasp.cli.checks import add_curve_arguments
from stablegrasp.config import load_config
from stablegrasp.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train the push and grasp Q-networks in simulation")
    p.add_argument("--objects", required=True, help="object set name or settings YAML")
    p.add_argument("--method", required=True, choices=("ours", "vpg"))
    p.add_argument("--no-entropy-gate", action="store_true", help="ours: choose the primitive by the larger Q maximum")
    p.add_argument("--no-action-prior", action="store_true", help="ours: grasp at the plain argmax of Q")
    p.add_argument("--no-stability-reward", action="store_true", help="ours: reward 1 for any held target")
    p.add_argument("--no-prior-exploration", action="store_true",
                   help="ours: explore grasps on every cell, not only occupied ones (the prior still selects)")
    p.add_argument("--two-phase", action="store_true",
                   help="vpg: start with the paper's phase 1 (grasps on the target alone), as ours does")
    p.add_argument("--steps", type=int, default=3000, help="training actions in total (default 3000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--depth-noise", choices=("l515", "d435"), default=None, help="simulate wrist camera noise")
    p.add_argument("--out", required=True, type=Path, help="run directory")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument("--workers", type=int, default=0, help="Ray rollout actors (default 0: act in this process)")
    p.add_argument("--ray-address", metavar="HOST:PORT", help="join this Ray cluster (default: start Ray here)")
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto", help="the learner's device (default auto)")
    add_curve_arguments(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from stablegrasp.cli.checks import check_budget, check_curve_arguments
    from stablegrasp.learning.settings import TrainSettings
    from stablegrasp.learning.trainer import Trainer
    from stablegrasp.method import Method

    check_budget(args.steps, args.seed)
    method = Method.from_flags(args.method, no_entropy_gate=args.no_entropy_gate, no_action_prior=args.no_action_prior,
                               no_stability_reward=args.no_stability_reward,
                               no_prior_exploration=args.no_prior_exploration, two_phase=args.two_phase)
    select_top = check_curve_arguments(args)
    from stablegrasp.cluster import check_workers

    check_workers(args.workers, args.ray_address)
    device = resolve_device(args.device)
    cfg = load_config(args.objects, args.set)
    settings = TrainSettings(
        method=method,
        steps=args.steps,
        seed=args.seed,
        depth_noise=args.depth_noise,
        workers=args.workers,
        eval_every=args.eval_every,
        eval_episodes=args.eval_episodes,
        until_converged=args.until_converged,
        min_steps=args.min_steps,
        select_episodes=args.select_episodes,
        select_top=select_top,
    )
    out: Path = args.out
    check_run_directory(out, args.resume)
    out.mkdir(parents=True, exist_ok=True)
    # The learner shares the machine with the actors started here (none on a cluster).
    local_actors = args.workers if args.ray_address is None else 0
    torch.set_num_threads(max(1, min(2, (os.cpu_count() or 1) - local_actors)))
    from stablegrasp.evaluation.evaluate import training_evaluators

    greedy_eval, select_eval = training_evaluators(cfg, settings)
    trainer = Trainer(cfg, settings, out, device=device, ray_address=args.ray_address, greedy_eval=greedy_eval,
                      select_eval=select_eval)
    if args.resume:
        trainer.restore()
        if trainer.progress.step >= settings.steps and not trainer.selection_pending():
            raise UserError(f"{out}: the run already has {trainer.progress.step} actions; pass a larger --steps to continue")
    try:
        trainer.run(progress=not args.quiet)
    except KeyboardInterrupt:
        print(f"stablegrasp train: interrupted after {trainer.progress.step} actions; checkpoint saved, --resume goes on",
              file=sys.stderr)
        return 130
    target, grasp = trainer.rolling_success()
    fmt = lambda v: "n/a" if v is None else f"{v:.3f}"  # noqa: E731
    print(
        f"{out}: {trainer.progress.step} actions, {trainer.progress.episode} episodes, phase {trainer.progress.phase}; "
        f"rolling target success {fmt(target)}, grasp success {fmt(grasp)} (last 200)"
    )
    return 0


def check_run_directory(out: Path, resume: bool) -> None:
    """UserError unless ``out`` can take this run: writable, and a run of its own (or the one resumed)."""
    from stablegrasp.storage import check_output

    check_output(out, "--out", folder=True)
    if resume and not (out / "checkpoint.pt").is_file():
        raise UserError(f"--resume: no checkpoint at {out / 'checkpoint.pt'}")
    if not resume and any((out / name).exists() for name in ("checkpoint.pt", "actions.jsonl")):
        raise UserError(f"{out} already holds a run; pass --resume to continue it or choose another --out")


def resolve_device(name: str) -> str:
    """cpu or cuda for ``--device auto|cpu|cuda``; cuda without a CUDA device is a UserError."""
    import torch

    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise UserError("--device cuda: no CUDA device here (torch.cuda.is_available() is False); use --device cpu or auto")
    return name
