"""Checks of command-line values that several sub-commands share: one line and exit 2 before any work;
and the greedy curve's options, which train and benchmark declare and check alike."""

from __future__ import annotations

import argparse

from stablegrasp.config import MAX_SEED
from stablegrasp.errors import UserError

MAX_STEPS = 100_000_000  # about four months of actions at 10 a second


def check_range(flag: str, value: int, low: int, high: int) -> None:
    """A count or seed given on the command line: ``low``..``high`` inclusive."""
    if not low <= value <= high:
        raise UserError(f"{flag} must be {low}..{high}, not {value}")


def check_seed(seed: int) -> None:
    check_range("--seed", seed, 0, MAX_SEED)


def check_budget(steps: int, seed: int) -> None:
    """A training budget and seed (train and benchmark)."""
    check_range("--steps", steps, 1, MAX_STEPS)
    check_seed(seed)


def add_curve_arguments(p: argparse.ArgumentParser) -> None:
    """The greedy curve, the convergence rule and the choice among the curve's best points."""
    p.add_argument("--eval-every", type=int, default=0, metavar="N",
                   help="greedy-curve point every N training actions (default 0: none)")
    p.add_argument("--eval-episodes", type=int, default=50, metavar="M", help="scenes per greedy-curve point (default 50)")
    p.add_argument("--until-converged", action="store_true",
                   help="stop training when the last three greedy-curve points agree (--steps is the cap)")
    p.add_argument("--min-steps", type=int, default=0, metavar="N",
                   help="with --until-converged: never stop before N actions (default 0)")
    p.add_argument("--select-episodes", type=int, default=0, metavar="E",
                   help="after training, evaluate the best greedy points' policies on E fresh scenes and keep the "
                        "best as selected_weights.pt, the policy a benchmark evaluates (default 0: not)")
    p.add_argument("--select-top", type=int, default=None, metavar="K",
                   help="with --select-episodes: how many of the best points (default 3)")


def check_curve_arguments(args: argparse.Namespace) -> int:
    """The options of :func:`add_curve_arguments`, against each other and ``args.steps``; returns
    how many points the selection chooses among (``--select-top``, default 3)."""
    if args.eval_every < 0:
        raise UserError(f"--eval-every must be >= 0 actions, not {args.eval_every}")
    check_range("--eval-episodes", args.eval_episodes, 1, 10_000)
    if args.until_converged and args.eval_every == 0:
        raise UserError("--until-converged needs a greedy curve: give --eval-every N")
    if args.min_steps and not args.until_converged:
        raise UserError("--min-steps is the floor of --until-converged: give both")
    check_range("--min-steps", args.min_steps, 0, args.steps)
    check_range("--select-episodes", args.select_episodes, 0, 10_000)
    if args.select_episodes and args.eval_every == 0:
        raise UserError("--select-episodes chooses among a greedy curve's points: give --eval-every N")
    if args.select_top is not None and not args.select_episodes:
        raise UserError("--select-top is how many points --select-episodes chooses among: give both")
    top = 3 if args.select_top is None else args.select_top
    check_range("--select-top", top, 1, 20)
    return top
