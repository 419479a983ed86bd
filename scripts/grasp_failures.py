"""Why greedy grasps fail in evaluation: what the action log cannot show (docs/diagnosis.md).

    MUJOCO_GL=egl .venv/bin/python scripts/grasp_failures.py --objects teeth --policy pretrained|RUN_DIR|FILE
        [--episodes 50] [--seed 0] [--oracle-sweep-gate K | --sweep-gate F] [--json FILE]

Runs greedy evaluation episodes (seeds ``--seed`` on, as ``stablegrasp evaluate``; pass 800000 or
more for development scenes, which no benchmark figure uses) and sorts every grasp three ways by the
state it was chosen in, counting the outcomes of each class; it also gives target success and the
mean actions an episode.

By the state's kind:
- ``nothing_graspable``: the feasibility mask left no grasp on an occupied cell (a bin wall next to
  the target), so the chosen grasp lies on empty surface and cannot hold anything (since 0.5.0 the
  gate pushes in such a state, ``policy.selection.nothing_to_grasp``);
- ``target_sunk``: the target's centre lies below the work surface (the physics pushed it into the
  floor), so the heightmap no longer shows it;
- ``other``: neither.
It also counts the episodes in which each kind occurred.

By the neighbours in the fingers' sweep (ground truth): how many objects other than the target have
a collision vertex in the box the open pads close through, at the grasp's pose: across the closing
line no farther than a pad's half width plus 2 mm, along it no farther than the open pads' inner
faces plus 4 mm, and below the open fingertips. A neighbour there is pressed against the target as
the pads close.

By the sweep's occupancy in the heightmap (what the policy could see): the share of occupied cells
(above ``policy.selection.OCCUPIED_M``) in the same box seen from above, leaving out the core within
``--sweep-core`` of the grasp point along the closing line, where the target itself lies.

Two gates ask what pushing instead of such grasps would do with the same networks: any greedy grasp
with K or more neighbours in its sweep (``--oracle-sweep-gate K``), or with a sweep occupancy above
F (``--sweep-gate F``), is replaced by the push network's greedy push, up to ``--gate-pushes`` such
pushes an episode.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import cv2
import numpy as np

SUNK_M = 0.002  # the target's centre this far below the surface counts as sunk
SWEEP_HALF_LENGTH_M = 0.0425 + 0.004  # the open 2F-85's pads stand 42.5 mm either side of the closing centre
SWEEP_HALF_WIDTH_M = 0.011 + 0.002  # a pad's half width across the closing line
OPEN_TIP_RISE_M = 0.013  # the open fingertips stand this far above the closed ones (world/primitives.py)
MOST_COUNTED = 3  # neighbour classes: 0, 1, 2 and "3 or more"
OCCUPANCY_BINS = (0.0, 0.01, 0.04, 0.07, 0.10, 1.0)  # occupancy classes (lower edge included)


def neighbours_in_sweep(env, pose: tuple[float, float, float, float]) -> int:
    """How many neighbours of the target reach into the box the open pads close through (see above)."""
    from stablegrasp.world.grasp_check import world_vertices

    x, y, z, yaw = pose
    along = np.array([np.cos(yaw), np.sin(yaw)])
    across = np.array([-along[1], along[0]])
    count = 0
    for o in env.sim.objects():
        if o.id == env.target_id:
            continue
        points = world_vertices(env.sim, o.id, env.scene.objects[o.id].model)
        offset = points[:, :2] - (x, y)
        inside = ((np.abs(offset @ along) < SWEEP_HALF_LENGTH_M) & (np.abs(offset @ across) < SWEEP_HALF_WIDTH_M)
                  & (points[:, 2] < z + OPEN_TIP_RISE_M))
        count += bool(inside.any())
    return count


def sweep_occupancy(heightmap: np.ndarray, resolution_m: float, rotations: int, core_m: float) -> np.ndarray:
    """(R, N, N): for a grasp at each rotation and pixel, the share of occupied cells in the box its
    open pads close through, beyond ``core_m`` from the grasp point along the closing line. Rotation
    k closes along yaw_of_rotation(k) from world +x; a heightmap's columns run along +x, its rows along
    +y (``geometry.heightmap.HeightmapGrid``). Cells beyond the heightmap count as free."""
    from stablegrasp.geometry.heightmap import yaw_of_rotation
    from stablegrasp.policy.selection import occupied_cells

    occupied = occupied_cells(heightmap).astype(np.float32)
    reach = int(round(SWEEP_HALF_LENGTH_M / resolution_m))
    offsets = np.arange(-reach, reach + 1) * resolution_m
    dy, dx = np.meshgrid(offsets, offsets, indexing="ij")
    shares = np.empty((rotations, *occupied.shape), np.float32)
    for k, yaw in enumerate(yaw_of_rotation(np.arange(rotations), rotations)):
        along = np.abs(dx * np.cos(yaw) + dy * np.sin(yaw))
        across = np.abs(-dx * np.sin(yaw) + dy * np.cos(yaw))
        box = ((along > core_m) & (along <= SWEEP_HALF_LENGTH_M) & (across <= SWEEP_HALF_WIDTH_M)).astype(np.float32)
        # The box is symmetric under a half turn, so correlating with it is convolving with it.
        shares[k] = cv2.filter2D(occupied, -1, box / box.sum(), borderType=cv2.BORDER_CONSTANT)
    return np.clip(shares, 0.0, 1.0)  # the filter's rounding leaves -1e-9 on free cells


def occupancy_class(share: float) -> str:
    lower = max(b for b in OCCUPANCY_BINS[:-1] if share >= b)
    upper = OCCUPANCY_BINS[OCCUPANCY_BINS.index(lower) + 1]
    return f"{lower:.2f}-{upper:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="teeth")
    parser.add_argument("--policy", required=True, help="pretrained, a run directory or a weights file")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0, help="first scene seed")
    parser.add_argument("--sweep-core", type=float, default=0.012, metavar="M",
                        help="metres along the closing line left out of the occupancy (default 0.012)")
    gates = parser.add_mutually_exclusive_group()
    gates.add_argument("--oracle-sweep-gate", type=int, metavar="K", help="push instead of a grasp with K or more neighbours in its sweep")
    gates.add_argument("--sweep-gate", type=float, metavar="F", help="push instead of a grasp whose sweep occupancy exceeds F")
    parser.add_argument("--gate-pushes", type=int, default=6, help="at most this many such pushes an episode")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()

    import torch

    from stablegrasp.config import load_config
    from stablegrasp.evaluation.evaluate import load_agent, make_eval_env, run_episode
    from stablegrasp.policy.agent import resolve_policy
    from stablegrasp.policy.selection import nothing_to_grasp
    from stablegrasp.primitive import Primitive

    torch.set_num_threads(1)
    cfg = load_config(args.objects)
    weights = resolve_policy(args.policy, args.objects, "ours")
    agent = load_agent(weights, cfg)
    env = make_eval_env(cfg, agent)

    last: list = [None, None, None]  # heightmap, grasp, figures: the gate and the observer ask about the same grasp

    def sweep_of(heightmap, d) -> tuple[int, float]:
        """(neighbours in the sweep, the sweep's occupancy) of the grasp ``d`` on this heightmap."""
        if last[0] is not heightmap or last[1] != d:
            shares = sweep_occupancy(heightmap, cfg.heightmap.resolution_m, agent.rotations, args.sweep_core)
            pose = env.pose_of(d.primitive, d.rotation, d.row, d.col)
            last[:] = heightmap, d, (neighbours_in_sweep(env, pose), float(shares[d.rotation, d.row, d.col]))
        return last[2]

    class GraspClasses:
        """Each greedy grasp's classes, from the state it was chosen in, with the outcome it came to."""

        def __init__(self) -> None:
            self.outcomes: dict[str, Counter] = {"nothing_graspable": Counter(), "target_sunk": Counter(), "other": Counter()}
            self.by_neighbours: dict[str, Counter] = {}
            self.by_occupancy: dict[str, Counter] = {}
            self.classes: tuple[str, str, str] | None = None
            self.seen: set[str] = set()

        def before(self, env, heightmap, feasible, action) -> None:
            self.classes = None
            d = action.decision
            if d.primitive == Primitive.GRASP:
                target_z = next(o.pose[2, 3] for o in env.sim.objects() if o.id == env.target_id)
                kind = ("nothing_graspable" if nothing_to_grasp(heightmap, feasible)
                        else "target_sunk" if target_z < env.sim.surface_z - SUNK_M else "other")
                neighbours, share = sweep_of(heightmap, d)
                self.classes = kind, str(neighbours) if neighbours < MOST_COUNTED else f"{MOST_COUNTED}+", occupancy_class(share)

        def after(self, info) -> None:
            if self.classes:
                kind, neighbours, occupancy = self.classes
                outcome = info["grasp_outcome"]
                self.outcomes[kind][outcome] += 1
                self.by_neighbours.setdefault(neighbours, Counter())[outcome] += 1
                self.by_occupancy.setdefault(occupancy, Counter())[outcome] += 1
                self.seen.add(kind)

    gated = {"pushes": 0}
    if args.oracle_sweep_gate is not None or args.sweep_gate is not None:
        act = agent.act

        def sweep_gated_act(heightmap, **kwargs):
            action = act(heightmap, **kwargs)
            d = action.decision
            if d.primitive == Primitive.GRASP and kwargs.get("primitive") is None and gated["pushes"] < args.gate_pushes:
                neighbours, share = sweep_of(heightmap, d)
                if (neighbours >= args.oracle_sweep_gate if args.oracle_sweep_gate is not None else share > args.sweep_gate):
                    gated["pushes"] += 1
                    action = act(heightmap, **{**kwargs, "primitive": Primitive.PUSH})
            return action

        agent.act = sweep_gated_act  # type: ignore[method-assign]
    classes = GraspClasses()
    episodes: Counter = Counter()
    successes = actions = 0
    for seed in range(args.seed, args.seed + args.episodes):
        classes.seen, gated["pushes"] = set(), 0
        record = run_episode(env, agent, seed=seed, observer=classes)
        episodes.update(classes.seen)
        successes += record.success
        actions += record.actions
    grasps = sum(classes.outcomes.values(), Counter())
    result = {"objects": cfg.name, "policy": args.policy, "seeds": [args.seed, args.seed + args.episodes - 1],
              "oracle_sweep_gate": args.oracle_sweep_gate, "sweep_gate": args.sweep_gate, "gate_pushes": args.gate_pushes,
              "sweep_core_m": args.sweep_core, "target_success": successes / args.episodes,
              "grasp_success": grasps["held_target"] / max(1, sum(grasps.values())), "grasp_count": sum(grasps.values()),
              "mean_actions": actions / args.episodes,
              "grasps": {k: dict(v) for k, v in classes.outcomes.items()}, "episodes_with": dict(episodes),
              "grasps_by_neighbours_in_sweep": {k: dict(v) for k, v in sorted(classes.by_neighbours.items())},
              "grasps_by_sweep_occupancy": {k: dict(v) for k, v in sorted(classes.by_occupancy.items())}}
    print(json.dumps(result, indent=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
