"""The task planner's tracker, replayed offline on the looks of demo runs: does the target keep its id?

    .venv/bin/python scripts/track_replay.py record --objects teeth --seeds 0-19 [--view wrist] --out DIR
    .venv/bin/python scripts/track_replay.py replay DIR --json FILE

``record`` runs the demo's task planner (perception from the demo's ``--view``, the shipped policy,
the demo's first target) on each scene seed and writes, for every look, what perception found before
tracking (class, centre, areas, shape distance; the classifier's crops in ``crops_SEED.npz``), where
every simulated object was, the action executed since the last look (primitive, pose: x, y, z metres, yaw radians), and
whether a grasp had just taken an object away. Recording costs the demo's time (about a
minute a teeth scene); a replay costs seconds, so a change to :class:`~stablegrasp.perception.tracking.Tracker`
is measured on the same looks in seconds, not by rerunning the demo.

``replay`` takes each pair of consecutive looks at which the target was seen at the first (a
detection within ``SEEN_MM`` of the simulated target), gives the target's id to that detection, and
asks a fresh tracker (the planner's gates, told of the push recorded between the two looks, as the
planner tells its own) to carry the ids to the second look. Outcomes:
``kept`` (the id is on the detection of the target), ``moved_to_neighbour`` (on another detection),
``dropped`` (on none; the planner then looks at the target's last place) where the target is seen at
the second look; where it is not (taken, or hidden), ``ended`` (on none) or ``false_continuation``
(on a neighbour: the planner would pursue the neighbour as the target, and a grasp of it is a false
claim). The replay's decisions are the tracker's only: the looks are the recorded run's.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from stablegrasp.cli.record import seeds_type
from stablegrasp.interfaces import CAMERA_VIEWS

SEEN_MM = 10.0  # a detection this near the simulated target is the target
FAR_MM = 30.0  # a target carried this far is carried past its neighbours (teeth lie 10-40 mm apart)


class Pursuit(NamedTuple):
    """The demo's planner on one scene, before it pursues: the simulator, the planner, the target
    perception chose first (the demo's default order), and the id of the simulated object nearest
    the target's centre."""

    sim: Any
    planner: Any
    target: Any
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
    return Pursuit(sim, planner, target, true_id)


def record(objects: str, seed: int, policy: str, out: Path, view: str = "side") -> None:
    from stablegrasp.perception.detect import Detection
    from stablegrasp.perception.tracking import Stroke
    from stablegrasp.task.planner import TaskPlanner

    looks: list[dict] = []
    crops: list[np.ndarray] = []
    acted: list[dict | None] = [None]  # the action since the last look

    class Recorder(TaskPlanner):
        def _act(self, *args, **kwargs):  # the step it took, for the next look
            step, decision = super()._act(*args, **kwargs)
            acted[0] = {"primitive": step.primitive, "pose": list(step.pose), "executed": step.executed}
            return step, decision

        def look(self, taken: bool = False, pushed: Stroke | None = None) -> list[Detection]:
            seen = self.cell.look()
            looks.append({"taken": taken, "action": acted[0],
                          "detections": [{"class": d.class_name, "xy": list(d.center_xy), "pixels": d.pixel_mask_area,
                                          "area_m2": d.area_m2, "shape_distance": d.shape_distance} for d in seen],
                          "truth": [{"id": o.id, "class": o.class_name, "xy": [float(o.pose[0, 3]), float(o.pose[1, 3])]}
                                    for o in self.cell.sim.objects()]})
            crops.extend(d.crop for d in seen if d.crop is not None)
            acted[0] = None
            return self.tracker.update(seen, taken, pushed)

    sim, planner, target, true_id = demo_pursuit(objects, seed, policy, Recorder, view)
    report = planner.pursue(target)
    (out / f"looks_{seed}.json").write_text(json.dumps({
        "objects": objects, "seed": seed, "view": view, "target_id": true_id, "claimed": report.success,
        "placed": true_id not in {o.id for o in sim.objects()}, "looks": looks}))
    np.savez_compressed(out / f"crops_{seed}.npz", crops=np.array(crops).reshape(-1, *(crops[0].shape if crops else (0,))))


def replay(folder: Path, make_tracker=None, seeds=None) -> dict:
    """The replay's outcomes over the recordings in ``folder`` (those of ``seeds`` only, when given);
    ``make_tracker(stroke_m)``: a fresh tracker to measure (by default the planner's,
    ``Tracker.for_push``). The detections carry their recorded crops."""
    from stablegrasp.config import load_config
    from stablegrasp.perception.detect import Detection
    from stablegrasp.perception.tracking import Tracker
    from stablegrasp.task.planner import push_stroke

    make_tracker = make_tracker or Tracker.for_push

    outcomes: dict[str, int] = {k: 0 for k in ("kept", "moved_to_neighbour", "dropped", "ended", "false_continuation")}
    per_seed: dict[int, list[dict]] = {}
    by_action: dict[str, dict[str, int]] = {}
    objects, confirmed = None, 0
    for path in sorted(folder.glob("looks_*.json"), key=lambda p: int(p.stem.split("_")[1])):
        run = json.loads(path.read_text())
        if seeds is not None and run["seed"] not in seeds:
            continue
        objects = run["objects"]
        stroke = load_config(objects).primitive.push_length_m
        looks = run["looks"]
        crops = looks_crops(path, looks)

        def detections(n: int) -> list[Detection]:
            """Look n's detections, before tracking."""
            mine = crops[n]
            return [Detection(-1, d["class"], tuple(d["xy"]), d["pixels"], d["area_m2"], d["shape_distance"],
                              crop=None if mine is None else mine[i]) for i, d in enumerate(looks[n]["detections"])]

        def target_at(look: dict, found: list[Detection]) -> int | None:
            where = next((t["xy"] for t in look["truth"] if t["id"] == run["target_id"]), None)
            if where is None or not found:
                return None
            mm = [1e3 * np.hypot(d.center_xy[0] - where[0], d.center_xy[1] - where[1]) for d in found]
            return int(np.argmin(mm)) if min(mm) < SEEN_MM else None

        seed_outcomes = []
        for n, (before, after) in enumerate(zip(looks[:-1], looks[1:])):
            first = detections(n)
            k = target_at(before, first)
            if k is None:
                continue
            tracker = make_tracker(stroke)
            tracked = tracker.update(first)
            track = tracked[k].id
            act = after.get("action")  # the push the planner tells its tracker of, as recorded
            pushed = push_stroke(act["primitive"], act["pose"], act["executed"], stroke) if act else None
            second = tracker.update(detections(n + 1), after["taken"], pushed)
            j = target_at(after, second)
            on = next((i for i, d in enumerate(second) if d.id == track), None)
            if j is not None:
                outcome = "kept" if on == j else "dropped" if on is None else "moved_to_neighbour"
            else:
                outcome = "ended" if on is None else "false_continuation"
            outcomes[outcome] += 1
            was = next(t["xy"] for t in before["truth"] if t["id"] == run["target_id"])
            now = next((t["xy"] for t in after["truth"] if t["id"] == run["target_id"]), None)
            moved = None if now is None else round(1e3 * float(np.hypot(now[0] - was[0], now[1] - was[1])), 1)
            action = after["action"]["primitive"] if after.get("action") else None
            seed_outcomes.append({"outcome": outcome, "action": action, "target_moved_mm": moved})
            kind = (f"{action or 'no action'}: " + ("the target taken" if moved is None else
                    f"the target moved {'>=' if moved >= FAR_MM else '<'} {FAR_MM:.0f} mm"))
            by_action.setdefault(kind, {}).setdefault(outcome, 0)
            by_action[kind][outcome] += 1
        per_seed[run["seed"]] = seed_outcomes
        confirmed += run["claimed"] and run["placed"]
    return {"objects": objects, "seen_mm": SEEN_MM, "recorded_runs": len(per_seed),
            "recorded_confirmed_successes": confirmed, "transitions": sum(outcomes.values()), "outcomes": outcomes,
            "by_action": by_action, "per_seed": per_seed}


def looks_crops(path: Path, looks: list[dict]) -> list[np.ndarray | None]:
    """Per look of the recording ``looks_SEED.json``, its detections' crops (from ``crops_SEED.npz``),
    or None for every look where the recording has no crop for each detection."""
    file = path.with_name(path.name.replace("looks_", "crops_").replace(".json", ".npz"))
    crops = np.load(file)["crops"] if file.is_file() else np.zeros((0,))
    counts = [len(look["detections"]) for look in looks]
    if len(crops) != sum(counts):
        return [None] * len(looks)
    edges = np.cumsum([0, *counts])
    return [crops[a:b] for a, b in zip(edges[:-1], edges[1:])]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("record")
    r.add_argument("--objects", default="teeth")
    r.add_argument("--seeds", type=seeds_type, default="0-19", help="e.g. 0-19 or 0,4,7-9")
    r.add_argument("--policy", default="pretrained")
    r.add_argument("--view", choices=CAMERA_VIEWS, default="side")
    r.add_argument("--out", type=Path, required=True)
    p = sub.add_parser("replay")
    p.add_argument("folder", type=Path)
    p.add_argument("--json", type=Path)
    args = parser.parse_args()
    if args.command == "record":
        args.out.mkdir(parents=True, exist_ok=True)
        for seed in args.seeds:
            record(args.objects, seed, args.policy, args.out, args.view)
            print(f"seed {seed} recorded", flush=True)
        return
    result = replay(args.folder)
    print(json.dumps({k: v for k, v in result.items() if k != "per_seed"}, indent=1))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
