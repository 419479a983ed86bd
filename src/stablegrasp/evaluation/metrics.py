"""The metrics, defined once: every JSON file and table computes them here.

An episode is one target with a budget of actions; it succeeds when the target is grasped, lifted and
held within the budget. Rates carry their 95% Wilson score interval and the count they came from.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Iterable, Sequence

import numpy as np

Z95 = 1.959963984540054


@dataclass
class EpisodeRecord:
    """What one evaluation episode did, action by action."""

    seed: int
    success: bool = False
    actions: int = 0
    pushes: int = 0
    grasps: int = 0
    grasps_held_target: int = 0
    drift_mm: list[float] = field(default_factory=list)  # per grasp that held the target
    rotation_deg: list[float] = field(default_factory=list)
    grasp_outcomes: dict[str, int] = field(default_factory=dict)  # outcome -> count (world.env.GRASP_OUTCOMES)
    refusals: dict[str, int] = field(default_factory=dict)  # refusal reason, coordinates left out -> count
    # the same, of the better greedy actions the cell was asked about and refused before one it took
    refused_ahead: dict[str, int] = field(default_factory=dict)
    out_of_reach: bool = False  # ended in a state where the cell allowed no action (a failure)


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion; (0, 1) when n is 0."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def rate(successes: int, n: int) -> dict[str, Any]:
    lo, hi = wilson_interval(successes, n)
    return {"value": successes / n if n else None, "ci95": [lo, hi], "successes": successes, "n": n}


def summarise(episodes: Sequence[EpisodeRecord]) -> dict[str, Any]:
    """The headline metrics of a list of episodes, under the names every JSON file uses."""
    n = len(episodes)
    wins = [e for e in episodes if e.success]
    actions = sum(e.actions for e in episodes)
    grasps = sum(e.grasps for e in episodes)
    drift = [d for e in episodes for d in e.drift_mm]
    rot = [r for e in episodes for r in e.rotation_deg]
    return {
        "episodes": n,
        "target_success_rate": rate(len(wins), n),
        "grasp_success_rate": rate(sum(e.grasps_held_target for e in episodes), grasps),
        "mean_actions": float(np.mean([e.actions for e in wins])) if wins else None,
        "push_ratio": sum(e.pushes for e in episodes) / actions if actions else None,
        "in_hand_drift_mm": float(np.mean(drift)) if drift else None,
        "in_hand_rotation_deg": float(np.mean(rot)) if rot else None,
        "grasp_outcomes": _total(e.grasp_outcomes for e in episodes),
        "refusals": _total(e.refusals for e in episodes),
        "refused_ahead": _total(e.refused_ahead for e in episodes),
        "episodes_out_of_reach": sum(e.out_of_reach for e in episodes),
    }


def _total(counts: Iterable[dict[str, int]]) -> dict[str, int]:
    """Counts by key summed over episodes, the most frequent first."""
    return dict(sum((Counter(c) for c in counts), Counter()).most_common())


def sample_efficiency(
    success: Sequence[bool],
    end_action: Sequence[int],
    window: int = 200,
    level: float = 0.8,
) -> int | None:
    """Training actions until the rolling success over ``window`` events first reaches ``level``.

    An event is an episode (its target held or not) or a grasp (it held the target or not), ending at
    training action ``end_action``. Only full windows count, so a short run that never saw ``window``
    events gives None rather than a number from a handful of lucky ones.
    """
    return _first_reach(_rolling(success, window), end_action, window, level)


def _first_reach(rolling: np.ndarray, end_action: Sequence[int], window: int, level: float) -> int | None:
    """The training action that ends the first full window whose rate is at least ``level``."""
    hits = np.nonzero(rolling >= level)[0]
    return int(end_action[hits[0] + window - 1]) if len(hits) else None


def _rolling(success: Sequence[bool], window: int) -> np.ndarray:
    """The mean of every full window of ``window`` consecutive outcomes (empty if there is none).

    Counted in integers and divided once, so that 140 of 200 is exactly the level 0.7.
    """
    if len(success) < window:
        return np.zeros(0)
    counts = np.concatenate([[0], np.cumsum(np.asarray(success, dtype=int))])
    return (counts[window:] - counts[:-window]) / window


GRASP_LEVELS = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)


def level_ladder(success: Sequence[bool], end_action: Sequence[int], window: int = 200,
                 levels: Sequence[float] = GRASP_LEVELS) -> dict[str, Any]:
    """Training actions to each rolling-success level (None: never reached), and the first full
    window's rate.

    A level at or below the first full window is reached before the curve can show learning (the
    action count is only the cost of the first ``window`` events): :func:`ladder_ratio` skips it.
    """
    rolling = _rolling(success, window)
    return {
        "window": window,
        "first_window": float(rolling[0]) if len(rolling) else None,
        "actions": {f"{lv:.1f}": _first_reach(rolling, end_action, window, lv) for lv in levels},
    }


def ladder_ratio(ours: dict[str, Any], other: dict[str, Any]) -> dict[str, Any] | None:
    """Ours' actions over another method's at the highest level both reach after their first window.

    A fixed level saturates on one set (both methods above it from their first window) and is out of
    reach on another, so the comparison climbs one ladder of levels and takes the highest rung that
    both runs climbed to by learning. None where there is no such rung (or a run is too short).
    """
    shared = [lv for lv, a in ours["actions"].items()
              if a is not None and other["actions"].get(lv) is not None
              and float(lv) > max(ours["first_window"], other["first_window"])]
    if not shared:
        return None
    level = max(shared, key=float)
    a, b = ours["actions"][level], other["actions"][level]
    return {"level": float(level), "window": ours["window"], "ours_actions": a, "other_actions": b, "ratio": a / b}
