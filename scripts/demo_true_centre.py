"""The demo's task planner with the simulator's true target centre in place of perception's, per seed.

    .venv/bin/python scripts/demo_true_centre.py --objects suspension --seeds 0-19 [--policy P] --json FILE

For each scene seed, two runs of the planner's pursuit of the target perception chose first (the
demo's default order): ``perception``, exactly as `stablegrasp demo` runs it, and ``truth``, where the
target's centre, at the start and every time the planner looks again, is the simulated object's
(the object nearest to perception's first centre). Everything else (the wrist heightmaps, the policy,
the primitives, the success check) is the demo's. Where ``truth`` succeeds and ``perception`` does
not, what perception's centre or tracking does to the policy is what failed. The JSON lists each
seed's two outcomes (claimed by the planner, the true target placed, actions) and, for the
perception run, the distance from perception's centre to the true one at each look (mm; null where
the side camera no longer saw the target).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np


def pursue(objects: str, seed: int, policy: str, truth: bool) -> dict:
    from stablegrasp.config import load_config
    from stablegrasp.policy.agent import Agent, resolve_policy
    from stablegrasp.task.planner import TaskPlanner
    from stablegrasp.task.sim_workcell import SimWorkcell
    from stablegrasp.world.scenes import make_scene
    from stablegrasp.world.sim import SimCell

    class Planner(TaskPlanner):
        """The planner, looking up the target where ``locate`` says (after perception's look)."""

        def _find(self, target_id: int) -> tuple[float, float] | None:
            return locate(super()._find(target_id))

    cfg = load_config(objects)
    agent = Agent.load(resolve_policy(policy, cfg.name, "ours"), cfg)
    sim = SimCell(cfg, render_side=True)
    cell = SimWorkcell(sim, make_scene(cfg, seed, "clutter"))
    planner = Planner(cell, agent, cfg, log=lambda _: None)
    at_start = sim.objects()
    target = planner.order(planner.look(), None)[0]
    true_id = at_start[int(np.argmin([np.hypot(*(o.pose[:2, 3] - target.center_xy)) for o in at_start]))].id

    def true_xy() -> tuple[float, float] | None:
        now = {o.id: o for o in sim.objects()}.get(true_id)
        return None if now is None else (float(now.pose[0, 3]), float(now.pose[1, 3]))

    errors_mm: list[float | None] = []

    def locate(seen: tuple[float, float] | None) -> tuple[float, float] | None:
        now = true_xy()
        if truth:
            return now
        errors_mm.append(None if seen is None or now is None else
                         round(1e3 * float(np.hypot(seen[0] - now[0], seen[1] - now[1])), 1))
        return seen

    if truth:
        target = dataclasses.replace(target, center_xy=true_xy() or target.center_xy)
    report = planner.pursue(target)
    return {"claimed": report.success, "placed": true_id not in {o.id for o in sim.objects()},
            "actions": report.actions, "ended": report.ended,
            **({} if truth else {"centre_error_mm": errors_mm})}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="suspension")
    parser.add_argument("--seeds", default="0-19", help="FIRST-LAST")
    parser.add_argument("--policy", default="pretrained")
    parser.add_argument("--json", type=Path, required=True)
    args = parser.parse_args()
    first, last = (int(v) for v in args.seeds.split("-"))
    seeds = {}
    for seed in range(first, last + 1):
        seeds[seed] = {mode: pursue(args.objects, seed, args.policy, mode == "truth") for mode in ("perception", "truth")}
        print(seed, {mode: (r["claimed"], r["placed"]) for mode, r in seeds[seed].items()}, flush=True)
    tally = {mode: sum(s[mode]["claimed"] and s[mode]["placed"] for s in seeds.values()) for mode in ("perception", "truth")}
    args.json.write_text(json.dumps({"objects": args.objects, "policy": args.policy, "seeds": [first, last],
                                     "confirmed_successes": tally, "per_seed": seeds}, indent=1))
    print(f"{args.objects}: confirmed successes with perception's centre {tally['perception']}, "
          f"with the true centre {tally['truth']} of {len(seeds)}")


if __name__ == "__main__":
    main()
