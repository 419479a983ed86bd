"""Perception's class count around each grasp that held something: does the pursued class lose one?

    MUJOCO_GL=egl .venv/bin/python scripts/class_census.py --objects teeth [--view side|wrist]
        [--seeds 1000-1029] --json FILE

Runs the demo's task planner (perception, the shipped policy) on each clutter scene with a class
target, the set's classes in turn by seed (seed S asks for class S mod the number of classes, as
``scripts/demo_seeds.sh SET FIRST LAST VIEW by-class`` does). For every grasp that held an object it
records the classes perception counted at the look before the grasp and at the look after, the
class of the object held (simulator truth) and the class pursued. The summary crosses "the held
object is of the target class" with two readings of the counts: the target class's count fell, and
it fell by more than any other class's (:func:`~stablegrasp.task.planner.took_one_of`, the evidence
the planner's success check takes, ``task/planner.py`` step 4).
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="teeth")
    parser.add_argument("--view", choices=("side", "wrist"), default="side")
    parser.add_argument("--seeds", default="1000-1029", help="FIRST-LAST, inclusive")
    parser.add_argument("--json", type=Path, required=True)
    args = parser.parse_args()

    import torch

    from stablegrasp.config import load_config
    from stablegrasp.policy.agent import Agent, resolve_policy
    from stablegrasp.storage import write_json
    from stablegrasp.task.planner import TaskPlanner, took_one_of
    from stablegrasp.task.sim_workcell import SimWorkcell
    from stablegrasp.world.scenes import class_names, make_scene
    from stablegrasp.world.sim import SimCell

    torch.set_num_threads(1)
    first, last = (int(s) for s in args.seeds.split("-"))
    cfg = load_config(args.objects)
    classes = class_names(cfg)
    agent = Agent.load(resolve_policy("pretrained", cfg.name, "ours"), cfg)
    grasps = []
    for seed in range(first, last + 1):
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
        target = classes[seed % len(classes)]
        planner.run(target=target)
        for (_, before, _), (taken, after, held) in zip(looks, looks[1:]):
            if taken:
                count = [Counter(d.class_name for d in ds) for ds in (before, after)]
                grasps.append({"seed": seed, "target": target, "held": truth[cell.held_truth[held - 1]],
                               "before": dict(count[0]), "after": dict(count[1]),
                               "fell": count[1][target] < count[0][target],
                               "took_one_of": took_one_of(before, after, target)})
    summary = {}
    for reading in ("fell", "took_one_of"):
        for same in (True, False):
            of = [g for g in grasps if (g["held"] == g["target"]) is same]
            summary[f"{reading}: held {'the target' if same else 'another'} class"] = {
                "grasps": len(of), "counted_as_the_target_class": sum(g[reading] for g in of)}
    write_json(args.json, {"objects": cfg.name, "view": args.view, "seeds": [first, last], "summary": summary,
                           "grasps": grasps})
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
