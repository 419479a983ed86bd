"""Oracle check of the simulated primitives: do well-aimed grasps hold, and do pushes move parts?

For each object class of a set, the target is placed alone as training phase 1 places it
(``scenes.make_scene(cfg, seed, "alone")``, seeds drawn until every class has its trials), and the
best sensible top-down action is computed from ground truth:

- grasp: at the heightmap cell holding the object's centre of mass (x, y of that cell's centre, as
  the env maps pixels to the world), at the yaw of ``cfg.learning.rotations`` across which the
  object is narrowest, and at ``z = surface_z + max(s - grasp_depth_m, 0)`` with ``s`` the captured
  heightmap at that cell, exactly as ``world.env`` computes it;
- push: at a yaw drawn from the rotations, starting beside the object (its extent along the stroke
  plus ``PUSH_CLEARANCE_M``) and stroking through its centre, at ``z = surface_z + s + push_height_m``
  with ``s`` the heightmap at the start cell, as the env does.

``SimCell.grasp`` / ``SimCell.push`` run them; the report gives per class the hold rate, the held
part's drift (mm) and rotation (degrees) in the gripper frame, how far pushes moved the part (cm) and
how many primitives were refused.

``--clutter N`` asks the same of the target in N clutter scenes (seeds from ``CLUTTER_SEED_BASE``, a
range nothing else uses): the oracle grasp on the scene as it is, and on the same scene with every
neighbour taken out first. The difference is what the neighbours cost a well-aimed grasp, i.e. how
far grasp success in clutter can rise without pushes that clear the target.

    python -m stablegrasp.world.grasp_check --objects suspension [--trials 8] [--clutter 20] [--json FILE]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import statistics
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stablegrasp.config import OBJECT_SETS, ObjectSetConfig, load_config
from stablegrasp.errors import UserError
from stablegrasp.storage import write_json
from stablegrasp.geometry.heightmap import HeightmapGrid, height_at, yaw_of_rotation

PUSH_CLEARANCE_M = 0.02  # the push starts this far before the object's near side (closed fingers included)
MAX_SEEDS = 2000  # scene seeds tried while looking for enough targets of every class
CLUTTER_SEED_BASE = 700_000  # --clutter scenes: below training (1,000,000+) and calibration (900,000+)


@dataclass
class ClassReport:
    """What the oracle's actions did to one object class; units in the field names."""

    object_class: str
    grasps: int = 0
    grasps_refused: int = 0
    held: int = 0
    drift_mm: list[float] = field(default_factory=list)  # per held grasp
    rotation_deg: list[float] = field(default_factory=list)
    grasp_wall_s: list[float] = field(default_factory=list)
    grasp_cpu_s: list[float] = field(default_factory=list)  # this process's CPU time: robust to shared cores
    pushes: int = 0
    pushes_refused: int = 0
    push_moved_cm: list[float] = field(default_factory=list)  # per executed push
    push_wall_s: list[float] = field(default_factory=list)
    refusals: list[str] = field(default_factory=list)

    @property
    def hold_rate(self) -> float:
        return self.held / self.grasps if self.grasps else 0.0

    def summary(self) -> dict:
        def med(values: list[float]) -> float | None:
            return statistics.median(values) if values else None

        def top(values: list[float]) -> float | None:
            return max(values) if values else None

        return {
            "class": self.object_class,
            "grasps": self.grasps,
            "hold_rate": self.hold_rate,
            "grasps_refused": self.grasps_refused,
            "drift_mm_median": med(self.drift_mm),
            "drift_mm_max": top(self.drift_mm),
            "rotation_deg_median": med(self.rotation_deg),
            "rotation_deg_max": top(self.rotation_deg),
            "grasp_wall_s_median": med(self.grasp_wall_s),
            "grasp_wall_s_max": top(self.grasp_wall_s),
            "grasp_cpu_s_median": med(self.grasp_cpu_s),
            "grasp_cpu_s_max": top(self.grasp_cpu_s),
            "pushes": self.pushes,
            "pushes_refused": self.pushes_refused,
            "push_moved_cm_median": med(self.push_moved_cm),
            "push_moved_cm_min": min(self.push_moved_cm) if self.push_moved_cm else None,
            "push_wall_s_median": med(self.push_wall_s),
            "refusals": sorted(set(self.refusals)),
        }


def world_vertices(cell, object_id: int, model) -> np.ndarray:
    """The model's collision vertices (M, 3) at the object's current pose, world metres."""
    pose = next(o.pose for o in cell.objects() if o.id == object_id)
    points = np.concatenate([p.vertices for p in model.collision])
    return points @ pose[:3, :3].T + pose[:3, 3]


def narrowest_yaw(xy: np.ndarray, rotations: int) -> float:
    """The grasp yaw of the rotation set across which the points' extent is smallest."""
    yaws = yaw_of_rotation(np.arange(rotations // 2), rotations)
    widths = [np.ptp(xy @ np.array([np.cos(a), np.sin(a)])) for a in yaws]
    return float(yaws[int(np.argmin(widths))])


def _aim(cell, cfg: ObjectSetConfig, x: float, y: float) -> tuple[float, float, float]:
    """Capture around (x, y) as the env does; the cell's centre and its heightmap value s there."""
    heightmap, _, _ = cell.capture_heightmap((x, y))
    grid = HeightmapGrid(cfg.heightmap, (x, y))
    row, col = (int(v) for v in grid.world_to_pixel(x, y))
    cx, cy = grid.pixel_to_world(row, col)
    return float(cx), float(cy), height_at(heightmap, row, col)


def oracle_grasp_pose(cell, cfg: ObjectSetConfig, target: int, model) -> tuple[float, float, float, float]:
    """(x, y, z, yaw) of the oracle grasp on ``target`` in the scene as it stands: at the heightmap cell
    of its centre of mass, across its narrowest yaw, at the height the env computes."""
    com_x, com_y = cell.object_xy(target)
    x, y, s = _aim(cell, cfg, com_x, com_y)
    yaw = narrowest_yaw(world_vertices(cell, target, model)[:, :2], cfg.learning.rotations)
    return x, y, cell.surface_z + max(s - cfg.primitive.grasp_depth_m, 0.0), yaw


def check_grasp(cell, cfg: ObjectSetConfig, scene, report: ClassReport) -> None:
    """Load ``scene`` and run the oracle grasp on its target; add the outcome to ``report``."""
    cell.load_scene(scene)
    target = scene.target_id
    pose = oracle_grasp_pose(cell, cfg, target, scene.objects[target].model)
    start, cpu = time.perf_counter(), time.process_time()
    outcome = cell.grasp(*pose)
    report.grasp_wall_s.append(time.perf_counter() - start)
    report.grasp_cpu_s.append(time.process_time() - cpu)
    report.grasps += 1
    if not outcome.executed:
        report.grasps_refused += 1
        report.refusals.append(f"grasp: {outcome.refused}")
    elif outcome.held_id == target:
        report.held += 1
        report.drift_mm.append(1e3 * float(np.linalg.norm(outcome.drift_xy_m)))
        report.rotation_deg.append(float(np.degrees(outcome.rotation_rad)))


def check_push(cell, cfg: ObjectSetConfig, scene, yaw: float, report: ClassReport) -> None:
    """Load ``scene`` and push its target through its centre along ``yaw`` from beside it."""
    cell.load_scene(scene)
    target = scene.target_id
    model = scene.objects[target].model
    com = np.array(cell.object_xy(target))
    direction = np.array([np.cos(yaw), np.sin(yaw)])
    behind = float(np.max((com - world_vertices(cell, target, model)[:, :2]) @ direction))
    sx, sy = com - (behind + PUSH_CLEARANCE_M) * direction
    # The env captures around the target and pushes from a cell of that heightmap.
    heightmap, _, _ = cell.capture_heightmap((float(com[0]), float(com[1])))
    grid = HeightmapGrid(cfg.heightmap, (float(com[0]), float(com[1])))
    row, col = (int(v) for v in grid.world_to_pixel(sx, sy))
    px, py = (float(v) for v in grid.pixel_to_world(row, col))
    z = cell.surface_z + height_at(heightmap, row, col) + cfg.primitive.push_height_m
    start = time.perf_counter()
    outcome = cell.push(px, py, z, yaw)
    report.push_wall_s.append(time.perf_counter() - start)
    report.pushes += 1
    if not outcome.executed:
        report.pushes_refused += 1
        report.refusals.append(f"push: {outcome.refused}")
        return
    moved = np.array(cell.object_xy(target)) - com if any(o.id == target for o in cell.objects()) else np.zeros(2)
    report.push_moved_cm.append(100.0 * float(np.linalg.norm(moved)))


def target_scenes(cfg: ObjectSetConfig, trials: int, classes: list[str] | None = None, seed: int = 0) -> dict[str, list]:
    """Phase-1 scenes (target alone), ``trials`` per target class, from consecutive seeds."""
    from stablegrasp.world.scenes import class_names, make_scene

    with contextlib.redirect_stderr(io.StringIO()):
        known = class_names(cfg)
    if classes is not None and (unknown := sorted(set(classes) - set(known))):
        raise UserError(f"--classes: {', '.join(unknown)} not in the {cfg.name} set ({', '.join(known)})")
    wanted = known if classes is None else sorted(set(classes))
    found: dict[str, list] = {name: [] for name in wanted}
    for s in range(seed, seed + MAX_SEEDS):
        with contextlib.redirect_stderr(io.StringIO()):  # the ycb set reports its mesh cache per scene
            scene = make_scene(cfg, s, "alone")
        name = scene.objects[scene.target_id].model.class_name
        if name in found and len(found[name]) < trials:
            found[name].append(scene)
        if all(len(v) >= trials for v in found.values()):
            return found
    raise UserError(f"fewer than {trials} alone scenes of some class in {MAX_SEEDS} seeds of the {cfg.name} set")


def run_check(cfg: ObjectSetConfig, trials: int, classes: list[str] | None = None, seed: int = 0, pushes: bool = True) -> list[ClassReport]:
    """Oracle grasps (and pushes) on ``trials`` alone scenes per class; one report per class."""
    from stablegrasp.world.sim import SimCell

    cell = SimCell(cfg)
    reports = []
    rng = np.random.default_rng(seed)
    for name, scenes in sorted(target_scenes(cfg, trials, classes, seed).items()):
        report = ClassReport(name)
        for scene in scenes:
            check_grasp(cell, cfg, scene, report)
            if pushes:
                k = int(rng.integers(cfg.learning.rotations))
                check_push(cell, cfg, scene, float(yaw_of_rotation(k, cfg.learning.rotations)), report)
        reports.append(report)
    return reports


def run_clutter_check(cfg: ObjectSetConfig, scenes: int) -> dict[str, dict[str, int]]:
    """Oracle grasps on the target of ``scenes`` clutter scenes, as laid out and with the neighbours
    taken out: {"clutter": outcome counts, "neighbours removed": outcome counts}."""
    from stablegrasp.world.env import grasp_outcome
    from stablegrasp.world.scenes import make_scene
    from stablegrasp.world.sim import SimCell

    cell = SimCell(cfg)
    counts: dict[str, dict[str, int]] = {"clutter": {}, "neighbours removed": {}}
    for seed in range(CLUTTER_SEED_BASE, CLUTTER_SEED_BASE + scenes):
        with contextlib.redirect_stderr(io.StringIO()):
            scene = make_scene(cfg, seed, "clutter")
        for case, tally in counts.items():
            cell.load_scene(scene)
            target = scene.target_id
            if case == "neighbours removed":
                for o in cell.objects():
                    if o.id != target:
                        cell.remove_object(o.id)
            outcome = cell.grasp(*oracle_grasp_pose(cell, cfg, target, scene.objects[target].model))
            kind = grasp_outcome(outcome.executed, outcome.held_id, target, outcome.object_detected)
            tally[kind] = tally.get(kind, 0) + 1
    return counts


def format_clutter(set_name: str, counts: dict[str, dict[str, int]]) -> str:
    lines = ["| set | scene | grasps | held the target | outcomes |", "| --- | --- | --- | --- | --- |"]
    for case, tally in counts.items():
        n = sum(tally.values())
        outcomes = ", ".join(f"{k} {v}" for k, v in sorted(tally.items(), key=lambda kv: -kv[1]))
        lines.append(f"| {set_name} | {case} | {n} | {100 * tally.get('held_target', 0) / max(n, 1):.0f}% | {outcomes} |")
    return "\n".join(lines)


def format_table(set_name: str, reports: list[ClassReport]) -> str:
    """A Markdown table of the reports."""

    def f(value, digits=1) -> str:
        return "-" if value is None else f"{value:.{digits}f}"

    lines = [
        "| set | class | n | held | refused | drift mm (med/max) | rot deg (med/max) | grasp CPU s (med/max) | push moved cm (med/min) | push refused |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in reports:
        s = r.summary()
        lines.append(
            f"| {set_name} | {r.object_class} | {r.grasps} | {100 * r.hold_rate:.0f}% | {r.grasps_refused} "
            f"| {f(s['drift_mm_median'], 2)}/{f(s['drift_mm_max'], 2)} "
            f"| {f(s['rotation_deg_median'])}/{f(s['rotation_deg_max'])} "
            f"| {f(s['grasp_cpu_s_median'], 3)}/{f(s['grasp_cpu_s_max'], 3)} "
            f"| {f(s['push_moved_cm_median'])}/{f(s['push_moved_cm_min'])} | {r.pushes_refused}/{r.pushes} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stablegrasp.world.grasp_check", description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=["suspension"], help=f"object sets ({', '.join(OBJECT_SETS)}) or YAML files")
    parser.add_argument("--trials", type=int, default=8, help="alone scenes per class")
    parser.add_argument("--classes", nargs="+", help="only these classes (e.g. a few ycb objects)")
    parser.add_argument("--seed", type=int, default=0, help="first scene seed")
    parser.add_argument("--no-push", action="store_true", help="grasps only")
    parser.add_argument("--clutter", type=int, default=0, metavar="N",
                        help="also grasp the target of N clutter scenes, as laid out and with its neighbours taken out")
    parser.add_argument("--json", help="write the per-class summaries here")
    args = parser.parse_args(argv)
    try:
        if args.trials < 1 or args.clutter < 0:
            raise UserError("--trials must be >= 1 and --clutter >= 0")
        results: dict[str, Any] = {}
        for objects in args.objects:
            cfg = load_config(objects)
            reports = run_check(cfg, args.trials, args.classes, args.seed, pushes=not args.no_push)
            print(format_table(cfg.name, reports), flush=True)
            for r in reports:
                for reason in r.refusals:
                    print(f"  {cfg.name}/{r.object_class} refused: {reason}")
            results[cfg.name] = [r.summary() for r in reports]
            if args.clutter:
                counts = run_clutter_check(cfg, args.clutter)
                print(format_clutter(cfg.name, counts), flush=True)
                results[f"{cfg.name}/clutter"] = counts
        if args.json:
            write_json(args.json, results)
    except UserError as exc:
        print(f"grasp_check: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.exit(main())
