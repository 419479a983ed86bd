"""Where a policy's greedy grasp goes, trained and freshly initialised (docs/diagnosis.md, 0.4.0).

    MUJOCO_GL=egl .venv/bin/python scripts/greedy_pixels.py --objects teeth --policy RUN_DIR [--scenes 6]

For ``--scenes`` development scenes (seeds 800,000 + i, in clutter) it prints the heightmap pixel of
the greedy grasp -- the argmax of the grasp Q maps over every rotation, as VPG's rule takes it -- of
the policy in ``--policy`` and of the same method's networks as its trainer initialises them (torch
and Python seeded with the run's seed), with their distance from the heightmap's centre (the target),
the range of the grasp Q values and the largest push Q (VPG's rule grasps only when the grasp maximum
is the larger). A VPG run explores by executing a random primitive at its greedy
pixel, so where the untrained networks put that pixel decides where its first grasps go.
"""

from __future__ import annotations

import argparse
import json
import os
import random
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="teeth")
    parser.add_argument("--policy", required=True, type=Path, help="run directory")
    parser.add_argument("--scenes", type=int, default=6)
    args = parser.parse_args()
    os.environ["STABLEGRASP_SCENE_CACHE"] = "off"

    import numpy as np
    import torch

    from stablegrasp.config import load_config
    from stablegrasp.evaluation.evaluate import make_eval_env
    from stablegrasp.policy.agent import Agent

    torch.set_num_threads(1)
    cfg = load_config(args.objects)
    trained = Agent.load(args.policy / "weights.pt", cfg)
    seed = json.loads((args.policy / "settings.json").read_text())["seed"]
    torch.manual_seed(seed)
    random.seed(seed)
    fresh = Agent(cfg, trained.method, seed=seed + 1)  # as the trainer builds it
    env = make_eval_env(cfg, trained)
    n = cfg.heightmap.pixels
    for i in range(args.scenes):
        obs, _ = env.reset(seed=800_000 + i)
        cells = []
        for name, agent in (("initial", fresh), ("trained", trained)):
            push_q, grasp_q = agent.q_maps(obs["heightmap"])
            _, row, col = np.unravel_index(int(np.argmax(grasp_q)), grasp_q.shape)
            centre_q = float(grasp_q[:, n // 2 - 1:n // 2 + 1, n // 2 - 1:n // 2 + 1].max())
            cells.append(f"{name} ({row:2d}, {col:2d}) {np.hypot(row + 0.5 - n / 2, col + 0.5 - n / 2):4.1f} px off, "
                         f"Q {grasp_q.min():+.3f}..{grasp_q.max():+.3f}, at the centre {centre_q:+.3f}, "
                         f"push Q max {push_q.max():+.3f}")
        print(f"seed {800_000 + i}: " + " | ".join(cells), flush=True)


if __name__ == "__main__":
    main()
