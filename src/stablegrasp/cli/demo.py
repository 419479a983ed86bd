"""`stablegrasp demo`: the whole pipeline on a default scene with the shipped weights.

    stablegrasp demo [--objects suspension] [--seed 0] [--target CLASS | --target-id N] [--targets N]
                     [--policy pretrained] [--method ours] [--out DIR] [--json FILE] [--no-gif] [--view side|wrist]

perception (side camera, or with ``--view wrist`` the wrist camera's overview taught as on a real
cell) -> task plan -> motion plan (OMPL) -> wrist heightmap -> push/grasp decision
-> primitive -> check -> ... -> target grasped and placed. Writes into DIR: ``episode.gif`` (side view
beside the latest decision), ``decision_NN.png`` per decision, and ``summary.json`` (or --json FILE):
the metrics of :mod:`stablegrasp.evaluation.metrics` over the targets pursued, each target's report, and, from the simulator's ground
truth, whether what the planner believed it held was the target.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stablegrasp.cli.checks import check_range, check_seed
from stablegrasp.errors import UserError
from stablegrasp.interfaces import CAMERA_VIEWS

if TYPE_CHECKING:  # the settings module loads only when the command runs
    from stablegrasp.config import ObjectSetConfig

MAX_TARGETS = 100  # more objects than any scene holds


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the whole pipeline on a default scene with the shipped weights")
    p.add_argument("--objects", default="suspension", help="object set (default suspension)")
    p.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    target = p.add_mutually_exclusive_group()
    target.add_argument("--target", metavar="CLASS", help="any object of this class (e.g. spring); default: planner's order")
    target.add_argument("--target-id", type=int, metavar="N", help="perception's object N (the ids the demo prints)")
    p.add_argument("--targets", type=int, default=1, help="how many targets to pursue one after another (default 1)")
    p.add_argument("--policy", default="pretrained", help="pretrained, a run directory or a weights file")
    p.add_argument("--method", choices=("ours", "vpg"), default="ours")
    p.add_argument("--out", type=Path, default=Path("runs/demo"), help="output folder (default runs/demo)")
    p.add_argument("--json", type=Path, help="summary JSON (default OUT/summary.json)")
    p.add_argument("--no-gif", action="store_true", help="skip the episode GIF (faster)")
    p.add_argument("--view", choices=CAMERA_VIEWS, default="side",
                   help="perception from the side camera (default), or from the wrist camera's overview, taught as "
                        "a real cell is (`real teach`)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from stablegrasp.config import load_config
    from stablegrasp.evaluation.media import EpisodeRecorder, decision_maps, decision_panel, save_png
    from stablegrasp.policy.agent import Agent, resolve_policy
    from stablegrasp.storage import check_output, write_json
    from stablegrasp.task.planner import TaskPlanner
    from stablegrasp.task.sim_workcell import SimWorkcell
    from stablegrasp.world.scenes import make_scene
    from stablegrasp.world.sim import SimCell

    check_range("--targets", args.targets, 1, MAX_TARGETS)
    if args.target_id is not None:  # the first look numbers the scene's objects from 0
        check_range("--target-id", args.target_id, 0, MAX_TARGETS - 1)
    check_seed(args.seed)
    check_output(args.out, "--out", folder=True)
    check_output(args.json, "--json")
    started = time.perf_counter()
    torch.set_num_threads(2)
    cfg = load_config(args.objects, args.set)
    _check_target(args.target, cfg)
    weights = resolve_policy(args.policy, cfg.name, args.method)
    agent = Agent.load(weights, cfg)
    args.out.mkdir(parents=True, exist_ok=True)
    scene = make_scene(cfg, args.seed, "clutter")
    sim = SimCell(cfg, render_side=True)
    recorder = EpisodeRecorder(sim.render_side) if not args.no_gif else None
    cell = SimWorkcell(sim, scene, frame=recorder.frame if recorder else None, view=args.view)
    print(f"demo: {cfg.name} scene seed {args.seed}, {len(scene.objects)} objects, weights {weights}")

    def on_decision(step, heightmap, grid, action, pose):
        panel = decision_panel(heightmap, decision_maps(agent, heightmap, action), action,
                               agent.rule.threshold, agent.rotations)
        save_png(args.out / f"decision_{step:02d}.png", panel)
        if recorder:
            recorder.decision(panel)

    planner = TaskPlanner(cell, agent, cfg, on_decision=on_decision)
    at_start = sim.objects()  # ground truth, kept aside to check the planner's claims afterwards
    if recorder:
        recorder.frame()
    reports = planner.run(args.target, args.targets, target_id=args.target_id)
    if not reports and (args.target is not None or args.target_id is not None):
        named = f"--target {args.target}" if args.target is not None else f"--target-id {args.target_id}"
        raise UserError(f"{named}: perception found no such object in the scene")
    checks = _check_targets(reports, at_start, {o.id for o in sim.objects()}, cell.held_truth, args.target)
    if recorder:
        recorder.save(args.out / "episode.gif")
    summary = _summary(args, cfg, agent, scene, cell, reports, checks, weights, time.perf_counter() - started)
    out_json = args.json or args.out / "summary.json"
    write_json(out_json, summary)
    done = sum(r.success for r in reports)
    print(f"demo: {done}/{len(reports)} targets grasped and placed ({summary['ground_truth']['confirmed_successes']} "
          f"confirmed by the simulator) in {summary['wall_time_s']:.0f} s; "
          f"wrote {args.out}/decision_*.png" + (f", {args.out}/episode.gif" if recorder else "") + f", {out_json}")
    return 0


def _summary(args: argparse.Namespace, cfg, agent, scene, cell, reports, checks: list[dict], weights,
             wall_time_s: float) -> dict:
    """The demo's JSON: the metrics of its targets, and the simulator's ground truth beside the planner's belief."""
    from stablegrasp import __version__
    from stablegrasp.config import config_to_dict
    from stablegrasp.evaluation.metrics import EpisodeRecord, summarise

    truth = {o.id: o.model.class_name for o in scene.objects}
    records = [
        EpisodeRecord(seed=args.seed, success=r.success, actions=r.actions, pushes=r.pushes, grasps=r.grasps,
                      grasps_held_target=int(r.success))
        for r in reports
    ]
    return {
        **summarise(records),
        "object_set": cfg.name,
        "method": agent.method.name,
        "scene_seed": args.seed,
        "targets": [asdict(r) for r in reports],
        "ground_truth": {
            "held_objects": [{"id": i, "class_name": truth[i]} for i in cell.held_truth],
            "targets": checks,
            "confirmed_successes": sum(c["confirmed"] for c in checks),
            "note": "simulator only, to check the planner's belief: the objects the grasps held; per target, the "
                    "object nearest to where perception first put it, whether that object was placed, and the object "
                    "the claimed grasp held; a success is confirmed when that nearest object was placed or, for a "
                    "class target (--target CLASS), when the claimed grasp held an object of the class",
        },
        "planning_time_s": cell.planning_times_s,
        "wall_time_s": wall_time_s,
        "settings": {"policy": str(weights), "target": args.target, "target_id": args.target_id, "view": args.view,
                     "config": config_to_dict(cfg)},
        "version": __version__,
    }


def _check_target(target: str | None, cfg: ObjectSetConfig) -> None:
    """``--target``: one of the set's classes, checked before the work."""
    from stablegrasp.world.scenes import class_names

    if target is None:
        return
    classes = class_names(cfg)
    if target not in classes:
        raise UserError(f"--target {target}: {cfg.name} has no class {target!r} (its classes: {', '.join(classes)})")


def _check_targets(reports, at_start, remaining: set[int], held: list[int], target_class: str | None = None) -> list[dict]:
    """Per target report: the true object nearest to where perception put it, whether the planner's
    success is that object's (placed objects leave the scene, so it must be gone) and whether
    perception named its class right; and the object the claimed grasp held (``held``: the objects
    the grasps held, in order). For a class target (``--target CLASS``) any object of the class is
    the target: the success is confirmed when the claimed grasp held one."""
    classes = {o.id: o.class_name for o in at_start}
    checks, holds = [], iter(held)
    for r in reports:
        distance = [float(np.hypot(*(o.pose[:2, 3] - np.asarray(r.center_xy)))) for o in at_start]
        nearest = at_start[int(np.argmin(distance))]
        placed = nearest.id not in remaining
        grasped = [next(holds) for step in r.steps if step.holding]
        claimed = grasped[-1] if r.success and grasped else None
        confirmed = placed if target_class is None else claimed is not None and classes[claimed] == target_class
        checks.append({"true_object": nearest.id, "class_name": nearest.class_name,
                       "distance_mm": 1e3 * min(distance), "placed": placed,
                       "class_right": nearest.class_name == r.class_name,
                       "claimed_object": claimed, "claimed_class": None if claimed is None else classes[claimed],
                       "confirmed": bool(r.success and confirmed)})
    return checks
