"""`stablegrasp bench {sim,...} [--json FILE]`: speed measurements, one function per thing benched.

``bench train [--workers 0,1,2] [--steps N]``: training throughput per worker count
(:mod:`stablegrasp.learning.bench`).

``bench heightmap``: the heightmap of a 1280x720 depth frame, whole and cropped to the box's column.

``bench sim``: in cluttered scenes of an object set, the median wall time of a grasp and of a push
primitive, of one wrist capture + heightmap, and the physics steps per second of the loaded cell.
Grasps and pushes are aimed at the target as a policy would aim them (height from the heightmap),
with the yaw cycling through the rotations; each runs on a freshly loaded scene (loading not timed).
Each time is given as wall time and as this process's CPU time (``*_cpu``): on a machine shared with
other jobs the wall time grows, the CPU time much less.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Callable

import numpy as np

from stablegrasp import __version__
from stablegrasp.interfaces import CAMERA_VIEWS

GOALS = {"primitive_s": 0.3, "capture_heightmap_ms": 15.0}
MAX_REPEATS = 10_000  # timed runs of one measure
MAX_SCENES = 100_000  # perception and planning scenes: hours of work at the top


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("bench", help="speed measurements (sim: the simulated cell)")
    parser.add_argument("what", choices=sorted(BENCHES), help="what to measure")
    parser.add_argument("--objects", default="suspension", help="object set or YAML settings file")
    parser.add_argument("--repeats", type=int, default=9, help="timed runs per measure")
    parser.add_argument("--seed", type=int, default=0, help="first scene seed")
    parser.add_argument("--scenes", type=int, default=200, help="scenes (perception, planning)")
    parser.add_argument("--workers", default="0", metavar="N[,N...]",
                        help="train: Ray rollout actors, one entry per count (default 0)")
    parser.add_argument("--steps", type=int, default=60, help="train: actions per worker count (default 60)")
    parser.add_argument("--classes-by", choices=("learned", "shape"), default="learned",
                        help="perception: name classes with the set's shipped classifier where it has one "
                             "(default), or by colour and silhouette alone")
    parser.add_argument("--view", choices=CAMERA_VIEWS, default="side",
                        help="perception: the side camera (default), or the wrist camera's overview with the "
                             "empty cell and the class colours taught as on a real cell (`real teach`)")
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from stablegrasp.cli.checks import MAX_STEPS, check_range, check_seed
    from stablegrasp.storage import check_output

    check_seed(args.seed)
    check_range("--repeats", args.repeats, 1, MAX_REPEATS)
    check_range("--scenes", args.scenes, 1, MAX_SCENES)
    check_range("--steps", args.steps, 2, MAX_STEPS)
    check_output(args.json, "--json")
    args.workers = _counts(args.workers)
    figures = BENCHES[args.what](args)
    figures.update(bench=args.what, version=__version__)
    for key, value in figures.items():
        if isinstance(value, float):
            print(f"{key:28s} {value:10.4g}")
    if args.json:
        from stablegrasp.storage import write_json

        write_json(args.json, figures)
    return 0


def bench_sim(args: argparse.Namespace) -> dict[str, Any]:
    from stablegrasp.config import config_to_dict, load_config
    from stablegrasp.geometry.action import action_pose
    from stablegrasp.geometry.heightmap import HeightmapGrid
    from stablegrasp.primitive import Primitive
    from stablegrasp.world.scenes import make_scene
    from stablegrasp.world.sim import SimCell

    cfg = load_config(args.objects, args.set)
    cell = SimCell(cfg)
    rotations = cfg.learning.rotations
    times: dict[str, list[tuple[float, float]]] = {"grasp_s": [], "push_s": [], "capture_heightmap_s": []}
    drift_mm, held = [], 0

    def aimed(seed: int, primitive: Primitive) -> tuple[float, float, float, float]:
        """Load scene `seed`; the pose of `primitive` at the target's centre pixel, yaw cycling."""
        scene = make_scene(cfg, seed)
        cell.load_scene(scene)
        centre = cell.object_xy(scene.target_id)
        heightmap, _, _ = cell.capture_heightmap(centre)
        grid = HeightmapGrid(cfg.heightmap, centre)
        row, col = grid.world_to_pixel(*centre)
        return action_pose(primitive, seed % rotations, int(row), int(col), heightmap, grid, rotations,
                           cell.surface_z, cfg.primitive)

    for i in range(args.repeats):
        seed = args.seed + i
        x, y, z, yaw = aimed(seed, Primitive.GRASP)
        for _ in range(3):
            times["capture_heightmap_s"].append(_timed(lambda: cell.capture_heightmap((x, y)))[0])
        seconds, outcome = _timed(lambda: cell.grasp(x, y, z, yaw))
        times["grasp_s"].append(seconds)
        if outcome.held_id is not None:
            held += 1
            drift_mm.append(1e3 * float(np.linalg.norm(outcome.drift_xy_m)))
        x, y, _, yaw = aimed(seed, Primitive.PUSH)
        back = cfg.primitive.push_length_m / 2
        start = (x - back * np.cos(yaw), y - back * np.sin(yaw))
        z = cell.surface_z + cfg.primitive.push_height_m
        times["push_s"].append(_timed(lambda: cell.push(start[0], start[1], z, yaw))[0])

    steps = 2000
    (wall, cpu), _ = _timed(lambda: cell.arm.wait(steps * cell.model.opt.timestep))
    figures: dict[str, Any] = {"objects": cfg.name, "repeats": args.repeats}
    for name, pairs in times.items():
        wall_s, cpu_s = statistics.median(p[0] for p in pairs), statistics.median(p[1] for p in pairs)
        if name == "capture_heightmap_s":
            figures["capture_heightmap_ms"], figures["capture_heightmap_cpu_ms"] = 1e3 * wall_s, 1e3 * cpu_s
        else:
            figures[name], figures[name.replace("_s", "_cpu_s")] = wall_s, cpu_s
    return {
        **figures,
        "sim_steps_per_s": steps / wall,
        "sim_steps_per_cpu_s": steps / cpu,
        "grasps_held": held,
        "held_drift_mm_median": statistics.median(drift_mm) if drift_mm else None,
        "goals": GOALS,
        "settings": config_to_dict(cfg),
    }


def _counts(text: str) -> list[int]:
    """``0,1,2`` -> [0, 1, 2]; anything else is a UserError."""
    from stablegrasp.cluster import MAX_WORKERS
    from stablegrasp.errors import UserError

    try:
        counts = [int(part) for part in text.split(",")]
    except ValueError:
        raise UserError(f"--workers: expected worker counts such as 0,1,2, not {text[:40]!r}") from None
    if any(not 0 <= n <= MAX_WORKERS for n in counts):
        raise UserError(f"--workers: worker counts must lie in 0..{MAX_WORKERS}, not {text[:40]!r}")
    return counts


def _timed(fn: Callable[[], Any]) -> tuple[tuple[float, float], Any]:
    """((wall seconds, CPU seconds), result) of one call."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = fn()
    return (time.perf_counter() - wall, time.process_time() - cpu), result


@contextlib.contextmanager
def one_thread() -> Iterator[None]:
    """Every thread pool the timed code may use held to one thread for the block: OpenCV's, numpy's
    BLAS (through threadpoolctl) and torch's where it is loaded. A goal "per image on one core" means
    that; a pool left free also counts its idle threads' spinning as this process's CPU time."""
    import cv2
    from threadpoolctl import threadpool_limits

    torch = sys.modules.get("torch")
    cv2_threads, torch_threads = cv2.getNumThreads(), torch.get_num_threads() if torch else 0
    cv2.setNumThreads(1)
    if torch:
        torch.set_num_threads(1)
    try:
        with threadpool_limits(1):
            yield
    finally:
        cv2.setNumThreads(cv2_threads)
        if torch:
            torch.set_num_threads(torch_threads)


REAL_FRAME = (1280, 720)  # a RealSense depth frame


def bench_heightmap(args: argparse.Namespace) -> dict[str, Any]:
    """The heightmap of a real-size depth frame: a table 0.45 m below a camera looking straight down
    (1.3 mm noise, the real frame's) with a 6 cm box on it, through the whole frame, through the whole
    frame with one return at the camera's minimum range (the widest depth range a frame can have, so
    the most pixels the depth-range cull keeps), and through the pixels that can see the box's column
    (``max_height_m``: capture height less the camera's minimum range, as ``real run`` does). Median
    wall and CPU milliseconds over ``--repeats``."""
    from stablegrasp.config import load_config
    from stablegrasp.geometry.heightmap import HeightmapGrid, Intrinsics, heightmap_from_depth

    cfg = load_config(args.objects, args.set)
    c = cfg.camera
    intrinsics = Intrinsics.from_fov(*REAL_FRAME, c.hfov_deg, c.vfov_deg)
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking straight down
    pose[2, 3] = c.capture_height_m
    depth = (c.capture_height_m + np.random.default_rng(args.seed).normal(0, 0.0013, REAL_FRAME[::-1])).astype(np.float32)
    depth[300:420, 560:720] -= 0.06
    near = depth.copy()
    near[0, 0] = c.min_range_m
    grid = HeightmapGrid(cfg.heightmap, (0.0, 0.0))
    figures: dict[str, Any] = {"objects": cfg.name, "frame": list(REAL_FRAME), "repeats": args.repeats,
                               "goal_ms": 20.0}
    for name, frame, top in (("whole_frame", depth, None), ("whole_frame_near_return", near, None),
                             ("column", depth, c.capture_height_m - c.min_range_m)):
        with one_thread():
            timed = [_timed(lambda: heightmap_from_depth(frame, intrinsics, pose, grid, 0.0, None, top))[0]
                     for _ in range(args.repeats)]
        figures[f"{name}_ms"] = 1e3 * statistics.median(t[0] for t in timed)
        figures[f"{name}_cpu_ms"] = 1e3 * statistics.median(t[1] for t in timed)
    return figures


def bench_policy(args: argparse.Namespace) -> dict[str, Any]:
    from stablegrasp.policy.bench import bench_policy as bench

    return bench(args)


def bench_train(args: argparse.Namespace) -> dict[str, Any]:
    from stablegrasp.learning.bench import bench_train as bench

    return bench(args)


def bench_perception(args: argparse.Namespace) -> dict[str, Any]:
    from stablegrasp.cli.bench_perception import bench_perception as bench

    return bench(args)


def bench_planning(args: argparse.Namespace) -> dict[str, Any]:
    from stablegrasp.cli.bench_planning import bench_planning as bench

    return bench(args)


BENCHES: dict[str, Callable[[argparse.Namespace], dict[str, Any]]] = {
    "sim": bench_sim,
    "perception": bench_perception,
    "planning": bench_planning,
    "policy": bench_policy,
    "train": bench_train,
    "heightmap": bench_heightmap,
}
