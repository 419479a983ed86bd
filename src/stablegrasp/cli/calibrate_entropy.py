"""`stablegrasp calibrate-entropy`: the push threshold of the entropy gate (paper eq. 1), measured.

    stablegrasp calibrate-entropy --objects SET [--scenes N] [--out PNG] [--json FILE]

For N seeded scenes of each kind it builds the scene in the simulated cell, captures the
target-centred heightmap and takes its entropy: the target alone (phase "alone": nothing to push
away, grasp) and the target in clutter (phase "clutter": push first). The proposed threshold is the
one that best separates the two (highest balanced accuracy of "push when H > threshold"), taken at
the clutter end of that range: just below the least cluttered scene. Put it into the set's settings as
``entropy.threshold``.

Why the clutter end, not the middle of the gap (the first rule): with the middle, the greedy policy
pushes until the scene looks almost like the target alone, which dense sets never reach within a
budget (teeth in a bin, blocks). Measured with the first rule: blocks and teeth pushed 99-100% of their
actions and grasped nothing (0/5 demos each); suspension without any gate scored 91.7% against 63.3%
with it. With the clutter end a push is spent only while the surroundings are as complex as freshly
poured clutter, and the grasp (with the action prior) takes over once a push has made a difference.

Scene seeds are CALIBRATION_SEED_BASE + i: apart from evaluation seeds (0, 1, ...) and from
training seeds (>= 1,000,000, :mod:`stablegrasp.learning.trainer`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from stablegrasp.cli.checks import check_range
from stablegrasp.config import load_config
from stablegrasp.storage import check_output, write_json

CALIBRATION_SEED_BASE = 900_000
MAX_SCENES = 100_000  # seeds up to 999,999: below the training seeds


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate-entropy", help="measure heightmap entropy alone vs in clutter, propose a push threshold")
    p.add_argument("--objects", required=True, help="object set name or settings YAML")
    p.add_argument("--scenes", type=int, default=30, help="scenes of each kind (default 30)")
    p.add_argument("--out", type=Path, help="histogram PNG")
    p.add_argument("--json", type=Path, help="both distributions and the proposal as JSON")
    p.set_defaults(func=run)


CLUTTER_MARGIN_NATS = 1e-3  # the threshold sits this far below the least cluttered value it keeps above


def propose_threshold(alone: np.ndarray, clutter: np.ndarray) -> tuple[float, float]:
    """(threshold, balanced accuracy) of the rule "clutter when H > threshold" that separates best,
    at the clutter end of the best range (see the module docstring)."""
    values = np.unique(np.concatenate([alone, clutter]))
    candidates = np.concatenate([[values[0] - 1e-6], (values[:-1] + values[1:]) / 2.0, [values[-1] + 1e-6]])
    accuracy = np.array([((alone <= t).mean() + (clutter > t).mean()) / 2.0 for t in candidates])
    best = candidates[np.flatnonzero(accuracy == accuracy.max())[-1]]
    above = values[values > best]
    threshold = above.min() - CLUTTER_MARGIN_NATS if len(above) else best
    return float(max(threshold, best)), float(accuracy.max())


def measure(cfg, scenes: int) -> dict[str, list[float]]:
    """Entropy (nats) of the first target-centred heightmap of each seeded scene, per phase."""
    from tqdm import tqdm

    from stablegrasp.geometry.entropy import heightmap_entropy
    from stablegrasp.world.scenes import make_scene
    from stablegrasp.world.sim import SimCell

    sim = SimCell(cfg)
    out: dict[str, list[float]] = {"alone": [], "clutter": []}
    with tqdm(total=2 * scenes, unit="scene") as bar:
        for phase in out:
            for i in range(scenes):
                scene = make_scene(cfg, CALIBRATION_SEED_BASE + i, phase)
                sim.load_scene(scene)
                heightmap, _, _ = sim.capture_heightmap(sim.object_xy(scene.target_id))
                out[phase].append(heightmap_entropy(heightmap, cfg.entropy))
                bar.update(1)
    return out


def _describe(name: str, values: np.ndarray) -> str:
    q = np.quantile(values, [0.0, 0.1, 0.5, 0.9, 1.0])
    return f"{name:8s} n={len(values):3d}  min {q[0]:.3f}  p10 {q[1]:.3f}  median {q[2]:.3f}  p90 {q[3]:.3f}  max {q[4]:.3f}"


def _text_histogram(alone: np.ndarray, clutter: np.ndarray, bins: int = 12) -> list[str]:
    edges = np.linspace(min(alone.min(), clutter.min()), max(alone.max(), clutter.max()) + 1e-9, bins + 1)
    a, _ = np.histogram(alone, edges)
    c, _ = np.histogram(clutter, edges)
    lines = ["   H (nats)        alone | clutter"]
    for lo, hi, na, nc in zip(edges[:-1], edges[1:], a, c):
        lines.append(f"  {lo:6.3f}-{hi:6.3f} {'#' * na:>12s} | {'#' * nc}")
    return lines


def run(args: argparse.Namespace) -> int:
    check_range("--scenes", args.scenes, 2, MAX_SCENES)
    check_output(args.out, "--out")
    check_output(args.json, "--json")
    cfg = load_config(args.objects, args.set)
    measured = measure(cfg, args.scenes)
    alone, clutter = np.array(measured["alone"]), np.array(measured["clutter"])
    threshold, accuracy = propose_threshold(alone, clutter)
    print(f"entropy of the target-centred heightmap, {cfg.name}, {cfg.entropy.bins} bins over 0-{cfg.entropy.max_height_m} m:")
    print(_describe("alone", alone))
    print(_describe("clutter", clutter))
    print("\n".join(_text_histogram(alone, clutter)))
    print(f"proposed entropy.threshold: {threshold:.3f} nats (balanced accuracy {accuracy:.3f}; current setting {cfg.entropy.threshold})")
    if args.out:
        _plot(alone, clutter, threshold, cfg.name, args.out)
        print(f"histogram: {args.out}")
    if args.json:
        write_json(args.json, {
            "objects": cfg.name,
            "scenes": args.scenes,
            "seeds": f"{CALIBRATION_SEED_BASE}..{CALIBRATION_SEED_BASE + args.scenes - 1}",
            "entropy_settings": {"bins": cfg.entropy.bins, "max_height_m": cfg.entropy.max_height_m},
            "alone": measured["alone"],
            "clutter": measured["clutter"],
            "threshold": threshold,
            "balanced_accuracy": accuracy,
        })
    return 0


def _plot(alone: np.ndarray, clutter: np.ndarray, threshold: float, name: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=120)
    edges = np.linspace(min(alone.min(), clutter.min()), max(alone.max(), clutter.max()), 25)
    # (matplotlib's stub types bins as a Sequence, not the array it takes: hence the ignores)
    ax.hist(alone, edges, alpha=0.6, label=f"target alone (n={len(alone)})")  # type: ignore[arg-type]
    ax.hist(clutter, edges, alpha=0.6, label=f"target in clutter (n={len(clutter)})")  # type: ignore[arg-type]
    ax.axvline(threshold, color="k", linestyle="--", label=f"proposed threshold {threshold:.3f}")
    ax.set_xlabel("heightmap entropy H (nats)")
    ax.set_ylabel("scenes")
    ax.set_title(f"{name}: entropy alone vs in clutter")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
