"""The demo's task planner with the simulator's true target centre in place of perception's, per seed.

    .venv/bin/python scripts/demo_true_centre.py --objects suspension --seeds 0-19 [--policy P] --json FILE

For each scene seed, two runs of the planner's pursuit of the target perception chose first (the
demo's default order): ``perception``, exactly as `stablegrasp demo` runs it, and ``truth``, where the
target's centre, at the start and every time the planner looks again, is the simulated object's
(the object nearest to perception's first centre). Everything else (the wrist heightmaps, the policy,
the primitives, the success check) is the demo's. Where ``truth`` succeeds and ``perception`` does
not, what perception's centre or tracking does to the policy is what failed. The JSON lists each
seed's two outcomes (claimed by the planner, the true target placed, actions) and, for the
perception run, at each look: the distance from the tracked centre to the true one
(``centre_error_mm``; null where no detection had the target's id), from the detection nearest to
the true target (``nearest_detection_mm``: small where the side camera still saw the target under
another id) and from the next nearest (``second_nearest_mm``: how far apart the objects around the
target lie), how far the target moved since the previous look (``target_moved_mm``), how many
objects moved more than 1 cm (``objects_moved``), and the class the target's track carried
(``track_class``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from typing import Any, NamedTuple

import numpy as np

from stablegrasp.cli.record import seeds_type


class Pursuit(NamedTuple):
    """The demo's planner on one scene, before it pursues: the simulator, the planner, the target
    perception chose first (the demo's default order), the simulated objects before that first look,
    and the id of the one nearest the target's centre."""

    sim: Any
    planner: Any
    target: Any
    at_start: list
    true_id: int


def demo_pursuit(objects: str, seed: int, policy: str, planner_class: type, view: str = "side") -> Pursuit:
    """A :class:`Pursuit` with the demo's task planner of class ``planner_class`` (a TaskPlanner),
    perceiving as the demo's ``--view`` does."""
    from stablegrasp.config import load_config
    from stablegrasp.policy.agent import Agent, resolve_policy
    from stablegrasp.task.sim_workcell import SimWorkcell
    from stablegrasp.world.scenes import make_scene
    from stablegrasp.world.sim import SimCell

    cfg = load_config(objects)
    agent = Agent.load(resolve_policy(policy, cfg.name, "ours"), cfg)
    sim = SimCell(cfg, render_side=True)
    cell = SimWorkcell(sim, make_scene(cfg, seed, "clutter"), view=view)
    planner = planner_class(cell, agent, cfg, log=lambda _: None)
    at_start = sim.objects()
    target = planner.order(planner.look())[0]
    true_id = at_start[int(np.argmin([np.hypot(*(o.pose[:2, 3] - target.center_xy)) for o in at_start]))].id
    return Pursuit(sim, planner, target, at_start, true_id)


def pursue(objects: str, seed: int, policy: str, truth: bool) -> dict:
    from stablegrasp.perception.detect import Detection
    from stablegrasp.task.planner import TaskPlanner

    class Planner(TaskPlanner):
        """The planner, looking up the target where ``locate`` says (after perception's look)."""

        seen: list[Detection] = []  # the detections of the last look

        def look(self, taken: bool = False) -> list[Detection]:
            self.seen = super().look(taken)
            return self.seen

        def _find(self, target_id: int, taken: bool = False) -> tuple[float, float] | None:
            return locate(super()._find(target_id, taken), target_id)

    sim, planner, target, at_start, true_id = demo_pursuit(objects, seed, policy, Planner)

    def true_xy() -> tuple[float, float] | None:
        now = {o.id: o for o in sim.objects()}.get(true_id)
        return None if now is None else (float(now.pose[0, 3]), float(now.pose[1, 3]))

    looks: dict[str, list] = {"centre_error_mm": [], "nearest_detection_mm": [], "second_nearest_mm": [],
                              "target_moved_mm": [], "objects_moved": [], "track_class": []}
    before = {o.id: o.pose[:2, 3] for o in at_start}

    def mm(a, b) -> float | None:
        return None if a is None or b is None else round(1e3 * float(np.hypot(a[0] - b[0], a[1] - b[1])), 1)

    def locate(seen: tuple[float, float] | None, target_id: int) -> tuple[float, float] | None:
        nonlocal before
        now = true_xy()
        if truth:
            return now
        objects = {o.id: o.pose[:2, 3] for o in sim.objects()}
        by_distance = (sorted(planner.seen, key=lambda d: np.hypot(*(np.asarray(d.center_xy) - now)))
                       if now is not None else [])
        looks["centre_error_mm"].append(mm(seen, now))
        looks["nearest_detection_mm"].append(mm(by_distance[0].center_xy, now) if by_distance else None)
        # how far the next detection lies: a target that moves farther than this between looks cannot
        # be followed by position alone
        looks["second_nearest_mm"].append(mm(by_distance[1].center_xy, now) if len(by_distance) > 1 else None)
        looks["track_class"].append(next((d.class_name for d in planner.seen if d.id == target_id), None))
        looks["target_moved_mm"].append(mm(now, before.get(true_id)))
        looks["objects_moved"].append(int(sum(np.hypot(*(xy - before[i])) > 0.01 for i, xy in objects.items() if i in before)))
        before = objects
        return seen

    if truth:
        target = dataclasses.replace(target, center_xy=true_xy() or target.center_xy)
    report = planner.pursue(target)
    return {"claimed": report.success, "placed": true_id not in {o.id for o in sim.objects()},
            "actions": report.actions, "ended": report.ended,
            **({} if truth else looks)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="suspension")
    parser.add_argument("--seeds", type=seeds_type, default="0-19", help="e.g. 0-19 or 0,4,7-9")
    parser.add_argument("--policy", default="pretrained")
    parser.add_argument("--json", type=Path, required=True)
    args = parser.parse_args()
    seeds = {}
    for seed in args.seeds:
        seeds[seed] = {mode: pursue(args.objects, seed, args.policy, mode == "truth") for mode in ("perception", "truth")}
        print(seed, {mode: (r["claimed"], r["placed"]) for mode, r in seeds[seed].items()}, flush=True)
    tally = {mode: sum(s[mode]["claimed"] and s[mode]["placed"] for s in seeds.values()) for mode in ("perception", "truth")}
    lost = [s for s, r in seeds.items() if not (r["perception"]["claimed"] and r["perception"]["placed"])]
    jumped = {s: first_jump(seeds[s]["perception"]) for s in lost}
    track_jumped = {s: j for s, j in jumped.items() if j is not None}
    args.json.write_text(json.dumps({"objects": args.objects, "policy": args.policy, "seeds": list(seeds),
                                     "confirmed_successes": tally,
                                     "lost_seeds": lost, "track_jumped_in_lost_seeds": track_jumped,
                                     "per_seed": seeds}, indent=1))
    print(f"{args.objects}: confirmed successes with perception's centre {tally['perception']}, "
          f"with the true centre {tally['truth']} of {len(seeds)}; in {len(track_jumped)} of the "
          f"{len(lost)} scenes lost the track jumped more than {JUMP_MM:.0f} mm, with the target in sight "
          f"in {sum(j['nearest_detection_mm'] is not None and j['nearest_detection_mm'] < SEEN_MM for j in track_jumped.values())}")


JUMP_MM = 25.0  # a tracked centre this far from the true target follows another object
SEEN_MM = 10.0  # a detection this near the true target is the target, seen under another id


def first_jump(run: dict) -> dict | None:
    """The first look at which the tracked centre lay JUMP_MM or more from the true target: that look's
    figures, or None where the track never jumped."""
    for k, error in enumerate(run["centre_error_mm"]):
        if error is not None and error >= JUMP_MM:
            return {"look": k, **{key: run[key][k] for key in
                                  ("centre_error_mm", "nearest_detection_mm", "second_nearest_mm",
                                   "target_moved_mm", "objects_moved", "track_class")},
                    "track_class_before": run["track_class"][k - 1] if k else None}
    return None


if __name__ == "__main__":
    main()
