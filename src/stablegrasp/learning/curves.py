"""Learning curves like the paper's Fig. 6: rolling training success rates against training actions,
and the greedy curve: periodic greedy evaluations on fixed scenes, with their 95% intervals.

A greedy curve is a list of points, each a dict with ``step`` and, for ``target`` and ``grasp``, the
rate and its interval (``target_success``, ``target_ci`` = [low, high]; ``grasp_success``,
``grasp_ci``; a rate is None when there was nothing to count, such as no grasp at all).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

WINDOW = 200  # sample efficiency (evaluation.metrics) is read off the rolling target success over 200


def rolling_rate(events: Sequence[tuple[int, bool]], window: int = WINDOW) -> tuple[np.ndarray, np.ndarray]:
    """(step of each event, mean outcome over the last ``window`` events up to it)."""
    if not events:
        return np.zeros(0), np.zeros(0)
    steps = np.array([s for s, _ in events], dtype=float)
    hits = np.array([h for _, h in events], dtype=float)
    cumulative = np.concatenate([[0.0], np.cumsum(hits)])
    idx = np.arange(1, len(hits) + 1)
    start = np.maximum(idx - window, 0)
    return steps, (cumulative[idx] - cumulative[start]) / (idx - start)


def plot_learning_curves(
    episodes: Sequence[tuple[int, bool]],
    grasps: Sequence[tuple[int, bool]],
    path: Path,
    *,
    title: str = "",
    phase2_start: int | None = None,
    window: int = WINDOW,
) -> None:
    """Save a PNG: rolling target success (per episode) and grasp success (per grasp) vs actions."""
    fig, ax = success_axes()
    for events, label in ((episodes, "target success (per episode)"), (grasps, "grasp success (per grasp)")):
        x, y = rolling_rate(events, window)
        ax.plot(x, y, label=f"{label}, rolling {window}")
    save_success_plot(fig, ax, path, "success rate", title, phase2_start)


def success_axes():
    """(figure, axes) for success rates against training actions (headless)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=(7, 4), dpi=120)


def save_success_plot(fig, ax, path: Path, ylabel: str, title: str, phase2_start: int | None = None) -> None:
    """Axes of success against training actions, the phase-2 line, saved to ``path`` and closed."""
    import matplotlib.pyplot as plt

    if phase2_start:
        ax.axvline(phase2_start, color="grey", linestyle="--", label="phase 2 (clutter) starts")
    ax.set_xlabel("training actions")
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


CONVERGED_POINTS = 3  # a run has converged when its last this many greedy points agree


def intervals_agree(points: Sequence[dict], window: int = CONVERGED_POINTS) -> bool:
    """Whether the last ``window`` points agree within their intervals: for target and for grasp
    success, some value lies in every point's interval (the largest low end is at most the smallest
    high end). False with fewer points, or when a point has no grasp to count."""
    last = list(points)[-window:]
    if len(last) < window:
        return False
    for key in ("target_ci", "grasp_ci"):
        if any(p.get(key) is None for p in last):
            return False
        if max(p[key][0] for p in last) > min(p[key][1] for p in last):
            return False
    return True


def curve_score(point: dict) -> float:
    """A greedy point's score for choosing a run's best weights: target plus grasp success (0 where
    no grasp was made), the issue's two measures weighted alike."""
    return float(point["target_success"]) + float(point.get("grasp_success") or 0.0)


def plot_greedy_curve(points: Sequence[dict], path: Path, *, title: str = "",
                      phase2_start: int | None = None) -> None:
    """Save a PNG: greedy target and grasp success against training actions, with 95% interval bands."""
    fig, ax = success_axes()
    for key, label in (("target", "target success"), ("grasp", "grasp success")):
        shown = [p for p in points if p.get(f"{key}_success") is not None]
        x = [p["step"] for p in shown]
        ax.plot(x, [p[f"{key}_success"] for p in shown], marker="o", label=f"greedy {label}")
        ax.fill_between(x, [p[f"{key}_ci"][0] for p in shown], [p[f"{key}_ci"][1] for p in shown], alpha=0.2)
    save_success_plot(fig, ax, path, "success rate (95% interval)", title, phase2_start)
