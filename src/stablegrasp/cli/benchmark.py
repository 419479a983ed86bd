"""`stablegrasp benchmark`: train and evaluate methods and ablations on object sets; tables and plots.

    stablegrasp benchmark --out DIR [--objects SET ...] [--variants ours vpg ...] [--steps N]
                          [--episodes N] [--seed S] [--workers N] [--ray-address HOST:PORT]
                          [--eval-every N [--eval-episodes M] [--until-converged [--min-steps N]]
                          [--select-episodes E [--select-top K]]]

Every (set, variant) run trains and then evaluates as one Ray task of one CPU, ``--workers`` of them
at a time (default: one per CPU of this machine, or of the cluster at ``--ray-address``, where
``--out`` must be on a filesystem every node shares); ``--workers 0`` runs them one after another in
this process, with progress bars. Resumable: run it again with the same arguments after a kill and
it continues. ``--eval-every`` gives every run a greedy curve (``stablegrasp train --eval-every``), and
``--until-converged`` trains each until that curve converges, ``--steps`` being the cap and ``--min-steps`` the floor.
``--select-episodes`` chooses each run's policy among its curve's best points on fresh scenes
(``stablegrasp train --select-episodes``), and that policy is the one evaluated. See
:mod:`stablegrasp.evaluation.benchmark` for what it writes.
"""

from __future__ import annotations

import argparse
from functools import partial
from pathlib import Path

from stablegrasp.cli.checks import add_curve_arguments
from stablegrasp.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    from stablegrasp.config import OBJECT_SETS

    p = sub.add_parser("benchmark", help="train and evaluate several methods and object sets")
    p.add_argument("--out", required=True, type=Path, help="benchmark directory")
    p.add_argument("--objects", nargs="+", default=list(OBJECT_SETS), help="object sets (default: all)")
    p.add_argument("--variants", nargs="+", default=["ours", "vpg"],
                   help="ours, vpg, vpg-two-phase, ours-no-entropy-gate, ours-no-action-prior, ours-no-stability-reward, "
                        "ours-no-prior-exploration")
    p.add_argument("--steps", type=int, default=3000, help="training actions per run (default 3000)")
    p.add_argument("--episodes", type=int, default=100, help="evaluation episodes per run (default 100)")
    p.add_argument("--seed", type=int, default=0, help="training seed of every run")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--workers", type=int, metavar="N",
                   help="runs at a time, as Ray tasks (default: one per CPU; 0: one after another in this process)")
    p.add_argument("--ray-address", metavar="HOST:PORT", help="join this Ray cluster")
    add_curve_arguments(p)
    p.add_argument("--case-trials", type=int, default=30, metavar="T",
                   help="blocks: evaluate each run on Xu et al.'s ten cases, T perturbed trials a case (default 30; 0: not)")
    p.add_argument("--quick", action="store_true",
                   help="a smoke run in minutes: " + ", ".join(f"--{k.replace('_', '-')} {v}" for k, v in QUICK.items()))
    p.set_defaults(func=run)


# `--quick`: every stage of the benchmark (training with a greedy curve, evaluation, tables, plots) on
# budgets that say nothing about learning; for checking a checkout or a cluster, not for results.
QUICK = {"steps": 40, "episodes": 4, "eval_every": 20, "eval_episodes": 4, "case_trials": 2}


def run(args: argparse.Namespace) -> int:
    import torch

    from stablegrasp.config import load_config
    from stablegrasp.evaluation.benchmark import run_benchmark
    from stablegrasp.cli.checks import check_budget, check_curve_arguments, check_range
    from stablegrasp.evaluation.evaluate import CASE_TRIAL_SEEDS, evaluation_seeds
    from stablegrasp.cluster import check_workers, ray_session
    from stablegrasp.method import Method

    if args.quick:
        for key, value in QUICK.items():
            setattr(args, key, value)
    variants = [Method.from_variant(v) for v in dict.fromkeys(args.variants)]  # an unknown name: UserError
    check_budget(args.steps, args.seed)
    if args.episodes <= 0:
        raise UserError(f"--episodes must be > 0, not {args.episodes}")
    try:
        evaluation_seeds(0, args.episodes)
    except ValueError as exc:
        raise UserError(f"--episodes {args.episodes}: {exc}") from None
    select_top = check_curve_arguments(args)
    check_range("--case-trials", args.case_trials, 0, CASE_TRIAL_SEEDS)
    from stablegrasp.storage import check_output

    check_output(args.out, "--out", folder=True)
    check_workers(args.workers, args.ray_address)
    # A set named twice would be two jobs training the same run directory at once.
    configs = list({cfg.name: cfg for cfg in (load_config(o, args.set) for o in args.objects)}.values())
    # Another node's workers start in another directory; local ones in this one.
    out = args.out.resolve() if args.ray_address else args.out
    bench = partial(run_benchmark, configs, variants, out, steps=args.steps, episodes=args.episodes,
                    seed=args.seed, progress=not args.quiet, case_trials=args.case_trials, eval_every=args.eval_every,
                    eval_episodes=args.eval_episodes, until_converged=args.until_converged,
                    min_steps=args.min_steps, select_episodes=args.select_episodes, select_top=select_top)
    if args.workers == 0:
        torch.set_num_threads(1 if len(configs) * len(variants) > 1 else 2)
        bench(workers=0)
    else:
        with ray_session(args.ray_address, num_cpus=args.workers) as cpus:
            bench(workers=args.workers or cpus)
    print((args.out / "results.md").read_text())
    return 0
