"""Learning curves like the paper's Fig. 6: rolling success rates against training actions."""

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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4), dpi=120)
    for events, label in ((episodes, "target success (per episode)"), (grasps, "grasp success (per grasp)")):
        x, y = rolling_rate(events, window)
        ax.plot(x, y, label=f"{label}, rolling {window}")
    if phase2_start:
        ax.axvline(phase2_start, color="grey", linestyle="--", label="phase 2 (clutter) starts")
    ax.set_xlabel("training actions")
    ax.set_ylabel("success rate")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
