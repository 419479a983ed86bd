"""Perception's class count around each grasp that held something: does the pursued class lose one?

    MUJOCO_GL=egl .venv/bin/python scripts/class_census.py --objects teeth [--view side|wrist]
        [--seeds 1000-1029] --json FILE

Runs the demo's task planner (perception, the shipped policy) on each clutter scene with a class
target, the set's classes in turn by seed (:func:`asked_class`, as ``scripts/demo_seeds.sh SET FIRST
LAST VIEW by-class`` asks). For every grasp that held an object it
records the classes perception counted at the look before the grasp and at the look after, the
class of the object held (simulator truth) and the class pursued. The summary crosses "the held
object is of the target class" with three readings of the counts: the target class's count fell; it
fell by more than any other class's; it fell as far as another's, a tie
(:func:`~stablegrasp.task.planner.took_one_of` True and None, the evidence the planner's success
check takes first, ``task/planner.py`` step 4).
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING

from stablegrasp.cli.record import seeds_type
from stablegrasp.interfaces import CAMERA_VIEWS

if TYPE_CHECKING:
    from stablegrasp.config import ObjectSetConfig


def asked_class(cfg: ObjectSetConfig, seed: int) -> str:
    """The class a by-class run asks for at scene ``seed``: the set's class ``seed`` mod the number of
    classes, or where the scene holds none of it (simulator truth: what a user knows lies in the
    cell), the next class in the set's order that it holds."""
    from stablegrasp.world.scenes import class_names, make_scene

    classes = class_names(cfg)
    held = {o.model.class_name for o in make_scene(cfg, seed, "clutter").objects}
    return next(c for k in range(len(classes)) if (c := classes[(seed + k) % len(classes)]) in held)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="teeth")
    parser.add_argument("--view", choices=CAMERA_VIEWS, default="side")
    parser.add_argument("--seeds", type=seeds_type, default="1000-1029", help="e.g. 1000-1029 or 1000,1004,1007-1009")
    parser.add_argument("--json", type=Path, required=True)
    args = parser.parse_args()

    import torch

    from stablegrasp.config import load_config
    from stablegrasp.policy.agent import Agent, resolve_policy
    from stablegrasp.storage import write_json
    from stablegrasp.task.planner import TaskPlanner, took_one_of
    from stablegrasp.task.sim_workcell import SimWorkcell
    from stablegrasp.world.scenes import make_scene
    from stablegrasp.world.sim import SimCell

    torch.set_num_threads(1)
    cfg = load_config(args.objects)
    agent = Agent.load(resolve_policy("pretrained", cfg.name, "ours"), cfg)
    grasps = []
    for seed in args.seeds:
        scene = make_scene(cfg, seed, "clutter")
        truth = {o.id: o.model.class_name for o in scene.objects}
        cell = SimWorkcell(SimCell(cfg), scene, view=args.view)
        planner = TaskPlanner(cell, agent, cfg, log=lambda _: None)
        looks: list[tuple[bool, list, int]] = []  # per look: after a grasp that held?, detections, objects held so far
        look = planner.look

        def recorded(taken: bool = False, look=look, looks=looks, cell=cell):
            detections = look(taken)
            looks.append((taken, detections, len(cell.held_truth)))
            return detections

        planner.look = recorded
        target = asked_class(cfg, seed)
        planner.run(target)
        for (_, before, _), (taken, after, held) in zip(looks, looks[1:]):
            if taken:
                count = [Counter(d.class_name for d in ds) for ds in (before, after)]
                grasps.append({"seed": seed, "target": target, "held": truth[cell.held_truth[held - 1]],
                               "before": dict(count[0]), "after": dict(count[1]),
                               "fell": count[1][target] < count[0][target],
                               "took_one_of": took_one_of(before, after, target)})
    for g in grasps:
        g["fell_most"], g["tie"] = g["took_one_of"] is True, g["took_one_of"] is None
    summary = {}
    for reading in ("fell", "fell_most", "tie"):
        for same in (True, False):
            of = [g for g in grasps if (g["held"] == g["target"]) is same]
            summary[f"{reading}: held {'the target' if same else 'another'} class"] = {
                "grasps": len(of), "counted_as_the_target_class": sum(g[reading] for g in of)}
    write_json(args.json, {"objects": cfg.name, "view": args.view, "seeds": args.seeds, "summary": summary,
                           "grasps": grasps})
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
