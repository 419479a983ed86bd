"""Motion planning on the simulated cell: MuJoCo validity, RRT-Connect around an obstacle, Ruckig timing."""

import os

import numpy as np
import pytest
import trimesh

from stablegrasp.config import load_config
from stablegrasp.planning.motion import RECHECK_STEP, START_CONTACT_M, plan_joint_path, plan_pose_path
from stablegrasp.planning.timing import JointLimits, time_parameterize
from stablegrasp.planning.validity import CollisionChecker
from stablegrasp.world.objects.convex import to_mesh
from stablegrasp.world.objects.model import ObjectModel, Placement, Scene
from stablegrasp.world.primitives import top_down_pose
from stablegrasp.world.sim import SimCell

PILLAR_HEIGHT = 0.35


@pytest.fixture(scope="module")
def cell():
    box = trimesh.creation.box((0.08, 0.08, PILLAR_HEIGHT))
    pillar = ObjectModel("pillar", (to_mesh(box),), to_mesh(box), mass_kg=5.0)
    scene = Scene("suspension", (Placement(0, pillar, np.array([0.05, 0.0, PILLAR_HEIGHT / 2]), np.array([1.0, 0, 0, 0])),),
                  target_id=0, settle=False)
    sim = SimCell(load_config("suspension"))
    sim.load_scene(scene)
    return sim


def _ik(cell, x, y, z):
    q = cell.arm.kin.ik(top_down_pose(x, y, z, 0.0), cell.arm.joints())
    assert q is not None
    return q


def test_checker_sees_table_and_obstacle_not_resting_contacts(cell):
    checker = CollisionChecker(cell.model, cell.data, padding=0.005)
    assert checker.is_valid(cell.arm.joints())
    assert not checker.is_valid(_ik(cell, 0.05, 0.0, 0.2))  # tool inside the pillar
    below_table = _ik(cell, -0.1, -0.3, -0.05)
    pairs = checker.colliding_pairs(below_table)
    assert any("table" in a or "table" in b for a, b, _ in pairs)
    assert not checker.is_valid(np.full(6, 7.0))  # outside the joint limits


# OMPL is seeded once per process, so each run of a loop samples afresh: STABLEGRASP_MOTION_RUNS=200
# shows the guarantee over 200 different plans in a row (README, "Reliability").
@pytest.mark.parametrize("run", range(int(os.environ.get("STABLEGRASP_MOTION_RUNS", "1"))))
def test_plans_around_the_pillar_and_rechecks_finely(cell, run):
    checker = CollisionChecker(cell.model, cell.data, padding=0.005)
    start, goal = _ik(cell, 0.0, -0.25, 0.12), _ik(cell, 0.0, 0.25, 0.12)
    assert not checker.segment_valid(start, goal, RECHECK_STEP)  # the direct move hits the pillar
    path = plan_joint_path(checker, start, goal, timeout=5.0)
    assert path is not None and len(path.waypoints) > 2
    np.testing.assert_allclose(path.waypoints[0], start)
    np.testing.assert_allclose(path.waypoints[-1], goal)
    # The guarantee: checked with 5 mm padding at RECHECK_STEP (a link 0.8 m out moves 4 mm between
    # checks), the path is collision-free at any finer resolution without padding. (At half the step
    # *with* padding it may graze the margin: that is not a collision.)
    bare = CollisionChecker(cell.model, cell.data, padding=0.0)
    assert bare.path_valid(path.waypoints, RECHECK_STEP / 4)
    traj = path.trajectory
    np.testing.assert_allclose(traj.positions[-1], goal, atol=1e-9)
    limits = JointLimits.ur5e()
    assert np.all(np.abs(traj.velocities) <= limits.velocity + 1e-6)
    assert np.all(np.abs(traj.accelerations) <= limits.acceleration + 1e-6)
    # The timed motion stays on the checked segments, so it is collision-free without padding too
    # (with padding it may graze the margin, as above).
    assert bare.path_valid(traj.positions, RECHECK_STEP / 4)


def test_a_start_touching_a_part_is_left_no_deeper_and_a_start_inside_it_is_refused(cell):
    # The fingers' spring links come down onto the pillar's top (0.35 m) with the tool at 0.2885 m.
    checker = CollisionChecker(cell.model, cell.data)
    goal = _ik(cell, 0.0, 0.25, 0.12)
    touching, inside = _ik(cell, 0.05, 0.0, 0.2875), _ik(cell, 0.05, 0.0, 0.283)
    depths = [-dist for _, _, dist in checker.colliding_pairs(touching)]
    assert depths and max(depths) < START_CONTACT_M  # about 0.9 mm deep
    assert max(-dist for _, _, dist in checker.colliding_pairs(inside)) > START_CONTACT_M
    path = plan_joint_path(checker, touching, goal, timeout=5.0)
    assert path is not None
    np.testing.assert_allclose(path.waypoints[0], touching)
    for a, b in zip(path.waypoints[:-1], path.waypoints[1:]):
        for t in np.linspace(0.0, 1.0, 50):
            assert checker.touching_environment(a + (b - a) * t, START_CONTACT_M) is not None
    assert checker.is_valid(path.waypoints[-1])  # the tolerance ends with the plan
    assert not checker.is_valid(touching)
    assert plan_joint_path(checker, inside, goal, timeout=1.0) is None
    # A tool pose touching the part as the start does (turned about the tool's axis) is reached too.
    turned = top_down_pose(0.05, 0.0, 0.2875, 0.05)  # 1.4 mm deep
    assert not checker.is_valid(cell.arm.kin.ik(turned, touching))
    assert plan_pose_path(checker, touching, turned, cell.arm.kin.ik, timeout=5.0) is not None


def test_pose_goal_reaches_the_pose(cell):
    checker = CollisionChecker(cell.model, cell.data, padding=0.005)
    pose = top_down_pose(0.1, 0.2, 0.15, 0.7)
    path = plan_pose_path(checker, cell.arm.joints(), pose, cell.arm.kin.ik, timeout=2.0)
    assert path is not None
    np.testing.assert_allclose(cell.arm.kin.fk(path.waypoints[-1]), pose, atol=1e-4)
    assert plan_pose_path(checker, cell.arm.joints(), top_down_pose(0.05, 0.0, 0.2, 0.0), cell.arm.kin.ik) is None


def test_attached_object_moves_with_the_tool(cell):
    checker = CollisionChecker(cell.model, cell.data, padding=0.002)
    home = cell.arm.joints()
    assert checker.is_valid(home)
    # Held, the pillar standing on the table becomes part of the arm: it touches the table ...
    checker.attach(cell.index.object_bodies[0], cell.data)
    assert not checker.is_valid(home)
    # ... until the tool lifts it off.
    raised = cell.arm.kin.fk(home)
    raised[2, 3] += 0.05
    up = cell.arm.kin.ik(raised, home)
    assert checker.is_valid(up)
    checker.detach_all()
    assert checker.is_valid(home)


def test_time_law_stays_on_segments_within_limits():
    waypoints = np.array([[0, 0, 0, 0, 0, 0], [1.0, -0.5, 0.3, 0, 0, 2.0], [1.0, 0.5, 0.3, 0.2, 0, 2.0]])
    limits = JointLimits.ur5e(scale=0.5)
    traj = time_parameterize(waypoints, limits, dt=0.005)
    assert np.all(np.diff(traj.times) > 0)
    assert np.all(np.abs(traj.velocities) <= limits.velocity + 1e-9)
    # Each sample lies on the straight segment it belongs to (phase synchronisation).
    for p in traj.positions:
        distances = []
        for a, b in zip(waypoints[:-1], waypoints[1:]):
            s = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
            distances.append(np.linalg.norm(a + s * (b - a) - p))
        assert min(distances) < 1e-6
    # The longest single joint move (2 rad at half speed, pi/2 rad/s) bounds the duration from below.
    assert traj.duration > 2.0 / (np.pi / 2)
    np.testing.assert_allclose(traj.positions[-1], waypoints[-1])
