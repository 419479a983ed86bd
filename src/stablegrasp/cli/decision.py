"""One greedy decision on a heightmap, as every command that decides without training takes it.

`real run --replay` and `record --policy` go through :func:`decide`: the feasible actions of the work
surface's fixtures (:func:`~stablegrasp.geometry.feasibility.action_mask`, as the simulated env's),
the greedy action of :meth:`~stablegrasp.policy.agent.Agent.act`, its world pose. The live `real run`
decides in the task planner (:mod:`stablegrasp.task.planner`), which takes the same three steps and
only excludes actions already refused or without effect in the same state, so a recorded frame
replayed gives the decision the cell would have taken first there.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stablegrasp.evaluation.media import decision_maps, decision_panel, save_png
from stablegrasp.geometry.action import action_pose
from stablegrasp.geometry.feasibility import action_mask
from stablegrasp.geometry.heightmap import HeightmapGrid, SurfaceBounds
from stablegrasp.policy.agent import Action, Agent
from stablegrasp.primitive import Primitive
from stablegrasp.recording import RecordedDecision

Pose = tuple[float, float, float, float]  # world x, y, z (metres), yaw (radians)


def decide(agent: Agent, heightmap: np.ndarray, grid: HeightmapGrid, surface_z_m: float,
           bounds: SurfaceBounds | None) -> tuple[Action, Pose]:
    """The greedy feasible action on a heightmap (N, N) metres of ``grid``, and its world pose."""
    p = agent.cfg.primitive
    action = agent.act(heightmap, feasible=action_mask(heightmap, grid, bounds, agent.rotations, p.push_length_m))
    d = action.decision
    pose = action_pose(d.primitive, d.rotation, d.row, d.col, heightmap, grid, agent.rotations, surface_z_m, p)
    return action, pose


def recorded(action: Action, pose: Pose) -> RecordedDecision:
    """A decision as a recording and the replay report write it."""
    d, (x, y, z, yaw) = action.decision, pose
    return RecordedDecision(Primitive(d.primitive).name.lower(), int(d.rotation), int(d.row), int(d.col),
                            float(d.q_value), float(action.entropy), (float(x), float(y), float(z), float(yaw)))


def describe(decision: RecordedDecision, threshold: float) -> str:
    """One line: entropy against the gate's threshold, primitive, pose and Q."""
    x, y, z, yaw = decision.pose
    return (f"entropy {decision.entropy:.3f} (threshold {threshold:.3f}) -> {decision.primitive} at "
            f"({x:.3f}, {y:.3f}, {z:.3f}) m, yaw {np.degrees(yaw):.0f} deg, Q {decision.q:.3f}")


def save_decision_image(path: Path, agent: Agent, heightmap: np.ndarray, action: Action) -> None:
    """The demo's decision image: heightmap | Q map, chosen pixel and gripper axis, entropy vs threshold."""
    save_png(path, decision_panel(heightmap, decision_maps(agent, heightmap, action), action,
                                  agent.rule.threshold, agent.rotations))
