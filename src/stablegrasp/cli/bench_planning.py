"""`stablegrasp bench planning`: motion planning success and time in cluttered scenes.

For each seeded scene of the set (loaded and settled in the simulated cell) the arm starts at home and
plans a chain of ``PAIRS_PER_SCENE`` moves, each to the pose of the next goal from the last: the tool
pointing down at a random yaw, ``HOVER_M`` (a random height in that range) above the top of a random
object, and every third goal above the drop zone. A goal pose is turned into joints by the cell's
inverse kinematics; goals without a collision-free IK solution are counted apart (infeasible), not as
planning failures. Planning uses the checker's clearance ``PADDING_M`` and a timeout of ``TIMEOUT_S``
seconds; the reported time covers planning, shortening and the fine re-check, not the time law.
"""

from __future__ import annotations

import argparse
import statistics
from typing import Any

import numpy as np

PAIRS_PER_SCENE = 6
HOVER_M = (0.01, 0.12)
PADDING_M = 0.005
TIMEOUT_S = 1.0


def bench_planning(args: argparse.Namespace) -> dict[str, Any]:
    from stablegrasp.config import config_to_dict, load_config
    from stablegrasp.planning.motion import plan_joint_path
    from stablegrasp.planning.validity import CollisionChecker
    from stablegrasp.world.scenes import make_scene
    from stablegrasp.world.sim import SimCell

    cfg = load_config(args.objects, args.set)
    cell = SimCell(cfg)
    times_ms: list[float] = []
    waypoints: list[int] = []
    durations: list[float] = []
    attempts = solved = infeasible = direct = 0
    for seed in range(args.seed, args.seed + args.scenes):
        rng = np.random.default_rng(seed)
        cell.load_scene(make_scene(cfg, seed))
        checker = CollisionChecker(cell.model, cell.data, padding=PADDING_M)
        tops = [(o.pose[0, 3], o.pose[1, 3], _top(cell, o.id)) for o in cell.objects()]
        q = cell.arm.joints()
        for k in range(PAIRS_PER_SCENE):
            goal = cell.arm.kin.ik(_goal_pose(k, tops, rng), q)
            if goal is None or not checker.is_valid(goal):
                infeasible += 1
                continue
            attempts += 1
            path = plan_joint_path(checker, q, goal, timeout=TIMEOUT_S)
            if path is None:
                continue
            solved += 1
            times_ms.append(1e3 * path.planning_time_s)
            waypoints.append(len(path.waypoints))
            durations.append(path.trajectory.duration)
            direct += len(path.waypoints) == 2
            q = goal
    return {
        "objects": cfg.name,
        "scenes": args.scenes,
        "seeds": [args.seed, args.seed + args.scenes - 1],
        "attempts": attempts,
        "infeasible_goals": infeasible,
        "success_rate": solved / attempts if attempts else None,
        "planning_ms_median": statistics.median(times_ms) if times_ms else None,
        "planning_ms_p95": float(np.percentile(times_ms, 95)) if times_ms else None,
        "direct_fraction": direct / solved if solved else None,
        "waypoints_mean": float(np.mean(waypoints)) if waypoints else None,
        "trajectory_s_median": statistics.median(durations) if durations else None,
        "timeout_s": TIMEOUT_S,
        "padding_m": PADDING_M,
        "goals": {"planning_ms_median": 100.0},
        "settings": config_to_dict(cfg),
    }


def _goal_pose(k: int, tops: list[tuple[float, float, float]], rng: np.random.Generator) -> np.ndarray:
    """The k-th goal of a scene: every third above the drop zone, the others above a random object's top,
    hovering HOVER_M above it at a random yaw (world_T_tcp)."""
    from stablegrasp.world import cell as cell_layout
    from stablegrasp.world.primitives import top_down_pose

    if k % 3 == 2:
        x, y, top = *cell_layout.DROP_ZONE_XY, cell_layout.DROP_ZONE_WALL_M
    else:
        x, y, top = tops[rng.integers(len(tops))]
    return top_down_pose(x, y, top + rng.uniform(*HOVER_M), rng.uniform(-np.pi, np.pi))


def _top(cell, object_id: int) -> float:
    """World height of the top of an object's collision geoms' bounding boxes."""
    model, data = cell.model, cell.data
    body = cell.index.object_bodies[object_id]
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    top = -np.inf
    for g in np.flatnonzero(model.geom_bodyid == body):
        corners = model.geom_aabb[g, :3] + signs * model.geom_aabb[g, 3:]
        top = max(top, float((data.geom_xpos[g] + corners @ data.geom_xmat[g].reshape(3, 3).T)[:, 2].max()))
    return top
