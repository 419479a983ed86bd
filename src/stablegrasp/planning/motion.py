"""Collision-free joint-space paths for the arm: OMPL RRT-Connect with MuJoCo as the validity test.

This is the part MoveIt plays in the paper: plan from the current joints to a goal (joints, or a tool
pose through inverse kinematics), shorten the path, re-check it at a fine resolution, and hand it to
:mod:`stablegrasp.planning.timing` for a time law within the UR5e's limits.

Joint values are radians in the order of :data:`~stablegrasp.planning.validity.UR5E_JOINTS`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from stablegrasp.planning.timing import JointLimits, Trajectory, time_parameterize
from stablegrasp.planning.validity import CollisionChecker

ou.setLogLevel(ou.LOG_WARN)
# OMPL's sampling is seeded once, before any planner exists, so that the same query in a fresh
# process samples the same way (a search that runs out of time can still differ on a busy machine).
OMPL_SEED = 20_241
ou.RNG.setSeed(OMPL_SEED)

# Joint-space distances are L2 over six joints in radians.
PLANNER_RANGE = 0.6  # the longest RRT-Connect extension
PLANNER_STEP = 0.02  # collision-check spacing of OMPL's motion validator (L2, radians)
# Final re-check of every returned path (L1, radians): with the checker's 5 mm padding, no point of
# the arm within 1 m of its axes (the UR5e's reach plus the gripper) moves past the padding between
# two checks, so a path that passes is collision-free at any resolution without padding. Measured
# (tests/test_motion.py, STABLEGRASP_MOTION_RUNS=200): with L-infinity steps 2 of 200 plans around
# a pillar failed that promise.
RECHECK_STEP = 0.005
# A start may touch the environment this deep (metres), and the plan may go on touching those same
# geoms no deeper: a part knocked against the arm's base would otherwise make every configuration
# invalid, and a plan from there impossible (MoveIt fixes such a start state before it plans).
START_CONTACT_M = 0.002


@dataclass(frozen=True)
class Path:
    """A collision-free joint path and its time law.

    ``waypoints``: (K, dof) radians, start first, goal last; the arm moves on straight joint-space
    segments between them. ``trajectory``: the same path timed within the joint limits.
    ``planning_time_s``: wall time of planning, shortening and re-checking (not the time law).
    """

    waypoints: np.ndarray
    trajectory: Trajectory
    planning_time_s: float


def plan_joint_path(
    checker: CollisionChecker,
    q_start: np.ndarray,
    q_goal: np.ndarray,
    timeout: float = 1.0,
    limits: JointLimits | None = None,
) -> Path | None:
    """A collision-free path from ``q_start`` to ``q_goal``, or None when none was found in time.

    ``checker`` holds the scene (call its ``sync`` first when objects moved). ``timeout`` bounds the
    search in seconds. A start that touches the environment up to ``START_CONTACT_M`` deep is planned
    from with those contacts tolerated to that depth; a start or goal in collision otherwise returns
    None at once. A straight joint-space move that passes the fine check is returned as it is;
    otherwise RRT-Connect searches.
    """
    t0 = time.perf_counter()
    q_start, q_goal = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
    touching = set() if checker.is_valid(q_start) else checker.touching_environment(q_start, START_CONTACT_M)
    if touching is None:
        return None
    with checker.tolerating(touching, START_CONTACT_M):
        return _plan(checker, q_start, q_goal, t0, timeout, limits)


def _plan(
    checker: CollisionChecker, q_start: np.ndarray, q_goal: np.ndarray, t0: float, timeout: float,
    limits: JointLimits | None,
) -> Path | None:
    """plan_joint_path from a start the checker now passes; ``t0``: perf_counter at the call."""
    if not checker.is_valid(q_goal):
        return None
    if checker.segment_valid(q_start, q_goal, RECHECK_STEP):
        waypoints = np.stack([q_start, q_goal])
    else:
        while True:  # OMPL checks motions at PLANNER_STEP; a path failing the fine re-check is replanned
            found = _rrt_connect(checker, q_start, q_goal, timeout - (time.perf_counter() - t0))
            if found is None:
                return None
            if checker.path_valid(found, RECHECK_STEP):
                break
        waypoints = found
    elapsed = time.perf_counter() - t0
    return Path(waypoints, time_parameterize(waypoints, limits or JointLimits.ur5e()), elapsed)


def plan_to_any(
    checker: CollisionChecker,
    q_start: np.ndarray,
    goals: Iterable[np.ndarray],
    timeout: float = 1.0,
    limits: JointLimits | None = None,
) -> Path | None:
    """A path to the first reachable of several goal configurations (e.g. IK solutions), nearest
    first in joint space; ``timeout`` in seconds covers them all."""
    t0 = time.perf_counter()
    q_start = np.asarray(q_start, dtype=float)
    candidates = sorted((np.asarray(g, dtype=float) for g in goals), key=lambda g: np.linalg.norm(g - q_start))
    for goal in candidates:
        left = timeout - (time.perf_counter() - t0)
        if left <= 0:
            break
        path = plan_joint_path(checker, q_start, goal, left, limits)
        if path is not None:
            return Path(path.waypoints, path.trajectory, time.perf_counter() - t0)
    return None


def plan_pose_path(
    checker: CollisionChecker,
    q_start: np.ndarray,
    world_T_tcp: np.ndarray,
    ik: Callable[[np.ndarray, np.ndarray], np.ndarray | None],
    timeout: float = 1.0,
    limits: JointLimits | None = None,
    ik_seeds: Iterable[np.ndarray] = (),
) -> Path | None:
    """A path that ends with the tool at ``world_T_tcp`` (4x4, world frame).

    ``ik(pose, q_seed) -> q or None`` is the cell's inverse kinematics. It is tried from the start
    joints and from each of ``ik_seeds``; distinct solutions are planned to, nearest first
    (:func:`plan_joint_path` refuses those in collision, with the start's contacts tolerated).
    """
    solutions: list[np.ndarray] = []
    for q_seed in [np.asarray(q_start, dtype=float), *ik_seeds]:
        q = ik(world_T_tcp, q_seed)
        if q is None:
            continue
        if all(np.max(np.abs(q - s)) > 1e-3 for s in solutions):
            solutions.append(np.asarray(q, dtype=float))
    return plan_to_any(checker, q_start, solutions, timeout, limits)


def _rrt_connect(
    checker: CollisionChecker, q_start: np.ndarray, q_goal: np.ndarray, timeout: float
) -> np.ndarray | None:
    """RRT-Connect plus OMPL's shortcutting; None when no exact solution was found."""
    if timeout <= 0:
        return None
    dof = len(q_start)
    space = ob.RealVectorStateSpace(dof)
    bounds = ob.RealVectorBounds(dof)
    for i in range(dof):
        bounds.setLow(i, float(checker.lower[i]))
        bounds.setHigh(i, float(checker.upper[i]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda s: checker.is_valid(np.array([s[i] for i in range(dof)])))
    si.setStateValidityCheckingResolution(PLANNER_STEP / space.getMaximumExtent())
    si.setup()
    setup = og.SimpleSetup(si)
    start, goal = space.allocState(), space.allocState()
    for i in range(dof):
        start[i], goal[i] = float(q_start[i]), float(q_goal[i])
    setup.setStartAndGoalStates(start, goal)
    planner = og.RRTConnect(si)
    planner.setRange(PLANNER_RANGE)
    setup.setPlanner(planner)
    setup.solve(float(timeout))
    if not setup.haveExactSolutionPath():
        return None
    setup.simplifySolution()  # no duration: OMPL's simplifyMax, until no further gain
    path = setup.getSolutionPath()
    waypoints = np.array([[path.getState(k)[i] for i in range(dof)] for k in range(path.getStateCount())])
    waypoints[0], waypoints[-1] = q_start, q_goal
    return waypoints
