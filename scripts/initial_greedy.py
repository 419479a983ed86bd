"""Where untrained grasp networks put their greedy grasp, by convolution padding (docs/diagnosis.md).

    MUJOCO_GL=egl .venv/bin/python scripts/initial_greedy.py --objects ycb [--inits 30] [--scenes 3]
        [--paddings zeros replicate] [--json FILE]

VPG explores by executing a random primitive at its greedy pixel, so an untrained network's argmax
decides where its first grasps go. For ``--inits`` torch seeds and ``--scenes`` development scenes
(seeds 800,000 + i, in clutter) this builds the grasp network as the trainer does, once per padding
(``zeros``: 0.4.0; ``replicate``: since 0.5.0), and counts where the argmax over every rotation lies:
within 3 px of a heightmap corner, on an occupied cell (height above 1 cm), on an object (the action
prior's occupied cells, ``policy.selection.occupied_cells``: any height above a few millimetres, so
teeth lying flat count), within 4 px of the centre (the target). Torch seed s builds the networks
that ``stablegrasp train --seed s`` starts from, so ``per_init`` (scenes whose greedy grasp lies on an
object, per seed) says which training seeds start on objects.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="ycb")
    parser.add_argument("--inits", type=int, default=30)
    parser.add_argument("--scenes", type=int, default=3)
    parser.add_argument("--paddings", nargs="+", default=["zeros", "replicate"], choices=["zeros", "replicate"])
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    os.environ["STABLEGRASP_SCENE_CACHE"] = "off"

    import numpy as np
    import torch

    from stablegrasp.config import load_config
    from stablegrasp.learning.rewards import make_reward
    from stablegrasp.method import Method
    from stablegrasp.policy.agent import NETWORK_WIDTH
    from stablegrasp.policy.network import QNetworks
    from stablegrasp.policy.selection import occupied_cells
    from stablegrasp.world.env import GraspEnv

    torch.set_num_threads(1)
    cfg = load_config(args.objects)
    env = GraspEnv(cfg, reward=make_reward(Method("vpg"), cfg.reward), phase="clutter")
    heightmaps = [env.reset(seed=800_000 + i)[0]["heightmap"] for i in range(args.scenes)]
    n = cfg.heightmap.pixels
    result = {"objects": cfg.name, "inits": args.inits, "scenes": args.scenes, "padding": {}}
    for padding in args.paddings:
        counts = {"corner": 0, "occupied": 0, "object": 0, "centre": 0}
        per_init = []
        for seed in range(args.inits):
            on_object = 0
            torch.manual_seed(seed)
            nets = QNetworks(n, cfg.learning.rotations, cfg.entropy.max_height_m, NETWORK_WIDTH, padding=padding)
            for hm in heightmaps:
                _, grasp_q = nets.q_maps(torch.as_tensor(hm), push=False)
                _, row, col = np.unravel_index(int(torch.argmax(grasp_q)), grasp_q.shape)
                counts["corner"] += int(min(row, n - 1 - row) <= 3 and min(col, n - 1 - col) <= 3)
                counts["occupied"] += int(np.nan_to_num(hm[row, col]) > 0.01)
                on_object += int(occupied_cells(hm)[row, col])
                counts["centre"] += int(np.hypot(row + 0.5 - n / 2, col + 0.5 - n / 2) <= 4)
            counts["object"] += on_object
            per_init.append(on_object)
        total = args.inits * args.scenes
        result["padding"][padding] = {**counts, "of": total, "per_init": per_init}
        print(f"{cfg.name} padding {padding}: greedy grasp in a corner {counts['corner']}/{total}, "
              f"on an occupied cell {counts['occupied']}/{total}, on an object {counts['object']}/{total}, "
              f"at the centre {counts['centre']}/{total}; inits with none on an object "
              f"{sum(x == 0 for x in per_init)}/{args.inits}; scenes on an object per init {per_init}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
