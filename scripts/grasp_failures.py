"""Why greedy grasps fail in evaluation: two causes the action log cannot show (docs/diagnosis.md).

    MUJOCO_GL=egl .venv/bin/python scripts/grasp_failures.py --objects teeth --policy RUN_DIR
        [--episodes 50] [--json FILE]

Runs greedy evaluation episodes (seeds 0..episodes-1, as ``stablegrasp evaluate``) and classifies every
grasp by the state it was chosen in:
- ``nothing_graspable``: the feasibility mask left no grasp on an occupied cell (a bin wall next to
  the target), so the chosen grasp lies on empty surface and cannot hold anything (since 0.5.0 the
  gate pushes in such a state, ``policy.selection.nothing_to_grasp``);
- ``target_sunk``: the target's centre lies below the work surface (the physics pushed it into the
  floor), so the heightmap no longer shows it;
- ``other``: neither.
For each class it counts the grasp outcomes, and it counts the episodes in which each occurred.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

SUNK_M = 0.002  # the target's centre this far below the surface counts as sunk


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="teeth")
    parser.add_argument("--policy", required=True, type=Path, help="run directory")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()

    import torch

    from stablegrasp.config import load_config
    from stablegrasp.evaluation.evaluate import load_agent, make_eval_env, run_episode
    from stablegrasp.policy.selection import nothing_to_grasp
    from stablegrasp.primitive import Primitive

    class GraspClasses:
        """Each greedy grasp's class, from the state it was chosen in, with the outcome it came to."""

        def __init__(self) -> None:
            self.outcomes: dict[str, Counter] = {"nothing_graspable": Counter(), "target_sunk": Counter(), "other": Counter()}
            self.kind: str | None = None
            self.seen: set[str] = set()

        def before(self, env, heightmap, feasible, action) -> None:
            self.kind = None
            if action.decision.primitive == Primitive.GRASP:
                target_z = next(o.pose[2, 3] for o in env.sim.objects() if o.id == env.target_id)
                self.kind = ("nothing_graspable" if nothing_to_grasp(heightmap, feasible)
                             else "target_sunk" if target_z < env.sim.surface_z - SUNK_M else "other")

        def after(self, info) -> None:
            if self.kind:
                self.outcomes[self.kind][info["grasp_outcome"]] += 1
                self.seen.add(self.kind)

    torch.set_num_threads(1)
    cfg = load_config(args.objects)
    agent = load_agent(args.policy / "weights.pt", cfg)
    env = make_eval_env(cfg, agent)
    classes = GraspClasses()
    episodes: Counter = Counter()
    for seed in range(args.episodes):
        classes.seen = set()
        run_episode(env, agent, seed=seed, observer=classes)
        episodes.update(classes.seen)
    outcomes = classes.outcomes
    result = {"objects": cfg.name, "policy": str(args.policy), "episodes": args.episodes,
              "grasps": {k: dict(v) for k, v in outcomes.items()}, "episodes_with": dict(episodes)}
    print(json.dumps(result, indent=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
