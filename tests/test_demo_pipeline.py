"""The demo's pipeline in the simulated cell: perception -> task plan -> OMPL moves -> decisions -> GIF."""

import numpy as np

from stablegrasp.config import load_config
from stablegrasp.evaluation.media import EpisodeRecorder, decision_maps, decision_panel
from stablegrasp.method import Method
from stablegrasp.policy.agent import Agent
from stablegrasp.task.planner import TaskPlanner
from stablegrasp.task.sim_workcell import SimWorkcell
from stablegrasp.world.scenes import make_scene
from stablegrasp.world.sim import SimCell


def test_two_decisions_on_the_default_scene(tmp_path):
    cfg = load_config("suspension").replace(action_budget=2)
    agent = Agent(cfg, Method("ours"))
    sim = SimCell(cfg, render_side=True)
    recorder = EpisodeRecorder(sim.render_side)
    cell = SimWorkcell(sim, make_scene(cfg, 0, "clutter"), frame=recorder.frame)
    panels = []

    def on_decision(step, heightmap, grid, action, pose):
        panels.append(decision_panel(heightmap, decision_maps(agent, heightmap, action), action,
                                     agent.rule.threshold, agent.rotations))
        recorder.decision(panels[-1])
        assert abs(pose[0] - grid.center[0]) < cfg.heightmap.size_m / 2  # the pose lies in the box

    lines = []
    (report,) = TaskPlanner(cell, agent, cfg, on_decision=on_decision, log=lines.append).run()
    assert lines[0].startswith("perception: 7 objects")  # the packed scene's seven parts, all seen
    assert 1 <= report.actions <= 2 and len(panels) == report.actions
    assert panels[0].shape == (240, 480, 3) and panels[0].std() > 0
    assert cell.planning_times_s, "the camera moved along planned paths"
    recorder.save(tmp_path / "episode.gif")
    assert (tmp_path / "episode.gif").stat().st_size > 10_000
    assert len(recorder.frames) > 5 and np.ptp(np.stack(recorder.frames[:2]).astype(int)) > 0


def test_the_demo_confirms_a_success_only_for_the_object_perception_chose():
    from stablegrasp.cli.demo import _check_targets
    from stablegrasp.interfaces import ObjectState
    from stablegrasp.task.planner import StepRecord, TargetReport

    def at(x, y):
        pose = np.eye(4)
        pose[:2, 3] = x, y
        return pose

    def held(step):
        return StepRecord(step, "grasp", 0, (0, 0), (0.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, True, None, holding=True)

    start = [ObjectState(0, "cap", at(0.0, 0.0)), ObjectState(1, "cap", at(0.05, 0.0)),
             ObjectState(2, "spring", at(0.0, 0.05))]
    claimed = TargetReport(0, "cap", (0.002, 0.001), success=True, steps=[held(0)])
    (right,) = _check_targets([claimed], start, remaining={1, 2}, held=[0])
    (wrong,) = _check_targets([claimed], start, remaining={0, 2}, held=[1])  # the other cap was placed
    assert right["true_object"] == 0 and right["confirmed"] and right["distance_mm"] < 3
    assert right["class_right"] and right["claimed_object"] == 0
    assert not wrong["confirmed"] and not wrong["placed"] and wrong["claimed_object"] == 1
    renamed = TargetReport(0, "spring", (0.0, 0.0), success=True, steps=[held(0)])
    (renamed,) = _check_targets([renamed], start, remaining={1, 2}, held=[0])
    assert renamed["confirmed"] and not renamed["class_right"]  # the right object, named wrongly
    # Asked for any cap: the other cap is a target too, a spring is not; the claim is the last grasp's.
    spring_then_cap = TargetReport(0, "cap", (0.0, 0.0), success=True, steps=[held(0), held(1)])
    (cap,) = _check_targets([spring_then_cap], start, remaining={0}, held=[2, 1], target_class="cap")
    assert cap["confirmed"] and cap["claimed_class"] == "cap" and not cap["placed"]
    (spring,) = _check_targets([claimed], start, remaining={0, 1}, held=[2], target_class="cap")
    assert not spring["confirmed"] and spring["claimed_class"] == "spring"
    unclaimed = TargetReport(0, "cap", (0.0, 0.0), success=False, steps=[held(0)])
    assert _check_targets([unclaimed], start, remaining={0, 2}, held=[1], target_class="cap")[0]["claimed_object"] is None
