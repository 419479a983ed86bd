"""Checks of command-line values that several sub-commands share: one line and exit 2 before any work."""

from __future__ import annotations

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


def check_greedy_curve(eval_every: int, episodes: int, until_converged: bool, min_steps: int = 0,
                       steps: int = MAX_STEPS) -> None:
    """A greedy curve's settings and the convergence rule's floor (train and benchmark)."""
    if eval_every < 0:
        raise UserError(f"--eval-every must be >= 0 actions, not {eval_every}")
    check_range("--eval-episodes", episodes, 1, 10_000)
    if until_converged and eval_every == 0:
        raise UserError("--until-converged needs a greedy curve: give --eval-every N")
    if min_steps and not until_converged:
        raise UserError("--min-steps is the floor of --until-converged: give both")
    check_range("--min-steps", min_steps, 0, steps)


def check_selection(select_episodes: int, select_top: int | None, eval_every: int) -> int:
    """The choice among a run's best greedy points (train and benchmark): its scene count and how
    many points; returns the number of points (default 3)."""
    check_range("--select-episodes", select_episodes, 0, 10_000)
    if select_episodes and eval_every == 0:
        raise UserError("--select-episodes chooses among a greedy curve's points: give --eval-every N")
    if select_top is not None and not select_episodes:
        raise UserError("--select-top is how many points --select-episodes chooses among: give both")
    top = 3 if select_top is None else select_top
    check_range("--select-top", top, 1, 20)
    return top
