"""Checks of command-line values that several sub-commands share: one line and exit 2 before any work."""

from __future__ import annotations

from stablegrasp.errors import UserError

MAX_STEPS = 100_000_000  # about four months of actions at 10 a second
MAX_SEED = 2**32 - 1  # numpy's and torch's usual seed range


def check_seed(seed: int) -> None:
    if not 0 <= seed <= MAX_SEED:
        raise UserError(f"--seed must be 0..{MAX_SEED}, not {seed}")


def check_budget(steps: int, seed: int) -> None:
    """A training budget and seed (train and benchmark)."""
    if not 0 < steps <= MAX_STEPS:
        raise UserError(f"--steps must be 1..{MAX_STEPS}, not {steps}")
    check_seed(seed)


def check_greedy_curve(eval_every: int, episodes: int, until_converged: bool) -> None:
    """A greedy curve's settings (train and benchmark)."""
    if eval_every < 0:
        raise UserError(f"--eval-every must be >= 0 actions, not {eval_every}")
    if not 1 <= episodes <= 10_000:
        raise UserError(f"--eval-episodes must be 1..10000, not {episodes}")
    if until_converged and eval_every == 0:
        raise UserError("--until-converged needs a greedy curve: give --eval-every N")
