"""GraspEnv over a small fake of SimCell: pose conversion, episode rules, rewards plumbing.

FakeCell (also used by the learning tests) models objects as upright cylinders: a capture rasterises
them into the heightmap box, a grasp holds the tallest object whose disc contains (x, y) when the
fingertips reach below its top, and a push slides every object within reach along the push direction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from stablegrasp.config import load_config
from stablegrasp.errors import UserError
from stablegrasp.geometry.heightmap import HeightmapGrid, SurfaceBounds, yaw_of_rotation
from stablegrasp.interfaces import ObjectState
from stablegrasp.learning.rewards import make_reward
from stablegrasp.method import Method
from stablegrasp.primitive import Primitive
from stablegrasp.world.env import GraspEnv
from stablegrasp.world.objects.model import Mesh, ObjectModel, Placement, Scene

RADIUS_M = 0.02
HEIGHT_M = 0.03


@dataclass
class FakeGrasp:
    executed: bool
    refused: str | None
    held_id: int | None
    drift_xy_m: np.ndarray
    rotation_rad: float


@dataclass
class FakePush:
    executed: bool
    refused: str | None


class FakeCell:
    surface_z = 0.0
    surface_bounds = None  # a table
    reach_m = 0.4  # the wrist camera reaches above points this close to the centre

    def __init__(self, cfg, *, refuse: bool = False) -> None:
        self.cfg = cfg
        self.refuse = refuse
        self.hidden = False  # capture_object_cells sees none of the object, as of a target covered whole
        self.xy: dict[int, np.ndarray] = {}
        self.calls: list[tuple] = []

    def load_scene(self, scene: Scene) -> None:
        self.xy = {p.id: np.array(p.position[:2], dtype=float) for p in scene.objects}

    def objects(self) -> list[ObjectState]:
        return [ObjectState(i, "disc", np.eye(4)) for i in self.xy]

    def object_xy(self, object_id: int) -> tuple[float, float]:
        return tuple(self.xy[object_id])

    def capture_heightmap(self, center_xy):
        if np.hypot(*center_xy) > self.reach_m:
            raise UserError(f"no arm pose puts the wrist camera above {tuple(center_xy)}")
        grid = HeightmapGrid(self.cfg.heightmap, tuple(center_xy))
        n = grid.pixels
        rows, cols = np.mgrid[0:n, 0:n]
        x, y = grid.pixel_to_world(rows, cols)
        hm = np.zeros((n, n), np.float32)
        for p in self.xy.values():
            hm[np.hypot(x - p[0], y - p[1]) <= RADIUS_M] = HEIGHT_M
        return hm, np.zeros((4, 4)), np.eye(4)

    def capture_object_cells(self, center_xy, object_id):
        """The capture, and the disc of ``object_id`` in it (None for no object; none where hidden)."""
        hm, depth, pose = self.capture_heightmap(center_xy)
        if object_id is None:
            return hm, depth, pose, None
        x, y = HeightmapGrid(self.cfg.heightmap, tuple(center_xy)).pixel_to_world(*np.indices(hm.shape))
        p = self.xy[object_id]
        return hm, depth, pose, (np.hypot(x - p[0], y - p[1]) <= RADIUS_M) & (not self.hidden)

    def grasp(self, x, y, z, yaw):
        self.calls.append(("grasp", x, y, z, yaw))
        if self.refuse:
            return FakeGrasp(False, "no IK solution", None, np.zeros(2), 0.0)
        for i, p in self.xy.items():
            if np.hypot(x - p[0], y - p[1]) <= RADIUS_M and z < self.surface_z + HEIGHT_M:
                return FakeGrasp(True, None, i, np.array([0.0005, 0.0]), 0.01)
        return FakeGrasp(True, None, None, np.zeros(2), 0.0)

    def check(self, primitive, x, y, z, yaw):
        return ("no IK solution" if primitive == Primitive.GRASP else "leaves the workspace") if self.refuse else None

    def push(self, x, y, z, yaw):
        self.calls.append(("push", x, y, z, yaw))
        if self.refuse:
            return FakePush(False, "leaves the workspace")
        direction = np.array([np.cos(yaw), np.sin(yaw)])
        for p in self.xy.values():
            if np.hypot(x - p[0], y - p[1]) <= RADIUS_M + 0.005:
                p += direction * self.cfg.primitive.push_length_m
        return FakePush(True, None)

    def remove_object(self, object_id: int) -> None:
        del self.xy[object_id]


def fake_scene(cfg, seed: int, phase: str) -> Scene:
    """Target at the origin; in clutter, neighbours on a ring around it (seeded)."""
    rng = np.random.default_rng(seed)
    model = ObjectModel("disc", (Mesh(np.zeros((4, 3)), np.zeros((1, 3), int)),), Mesh(np.zeros((4, 3)), np.zeros((1, 3), int)))
    positions = [np.array([0.0, 0.0, HEIGHT_M / 2])]
    if phase == "clutter":
        for angle in rng.uniform(0, 2 * np.pi, 3):
            positions.append(np.array([0.045 * np.cos(angle), 0.045 * np.sin(angle), HEIGHT_M / 2]))
    placements = tuple(Placement(i, model, p, np.array([1.0, 0, 0, 0])) for i, p in enumerate(positions))
    return Scene(cfg.name, placements, target_id=0, seed=seed)


def make_env(cfg, reward=None, *, refuse: bool = False, phase: str = "clutter") -> GraspEnv:
    reward = reward or make_reward(Method("ours"), cfg.reward)
    return GraspEnv(cfg, reward=reward, phase=phase, sim=FakeCell(cfg, refuse=refuse), scenes=fake_scene)


@pytest.fixture
def cfg():
    return load_config("suspension")


def test_reset_centres_the_heightmap_on_the_target(cfg):
    env = make_env(cfg, phase="alone")
    obs, info = env.reset(seed=3)
    n = cfg.heightmap.pixels
    assert obs["heightmap"].shape == (n, n) and obs["heightmap"].dtype == np.float32
    assert obs["heightmap"][n // 2, n // 2] == pytest.approx(HEIGHT_M)
    assert info["target_id"] == 0 and info["entropy"] > 0


def test_a_centre_error_keeps_the_box_off_the_target_by_one_offset_an_episode(cfg):
    env = GraspEnv(cfg, reward=make_reward(Method("ours"), cfg.reward), phase="clutter", sim=FakeCell(cfg),
                   scenes=fake_scene, centre_error_m=0.003)
    offsets = []
    for seed in (1, 2, 1):
        env.reset(seed=seed)
        first = np.array(env.grid.center) - env.sim.xy[0]
        assert 0 < np.linalg.norm(first) <= 3 * 0.003 * np.sqrt(2)
        # A push that moves the target: the box follows it, off it by the same offset.
        row, col = env.grid.world_to_pixel(*(env.sim.xy[0] - [0.012, 0.0]))
        before = env.sim.xy[0].copy()
        env.step((Primitive.PUSH, 0, int(row), int(col)))
        assert np.linalg.norm(env.sim.xy[0] - before) > 0.01
        np.testing.assert_allclose(np.array(env.grid.center) - env.sim.xy[0], first, atol=1e-12)
        offsets.append(first)
    assert not np.allclose(offsets[0], offsets[1]) and np.allclose(offsets[0], offsets[2])  # seeded
    env = make_env(cfg)
    env.reset(seed=1)
    assert np.allclose(env.grid.center, env.sim.xy[0])  # evaluation's default: on the target


@pytest.mark.parametrize("primitive, k, row, col", [(Primitive.GRASP, 3, 41, 37), (Primitive.PUSH, 11, 10, 70), (Primitive.GRASP, 0, 0, 79)])
def test_action_to_pose_round_trips_through_the_heightmap_mapping(cfg, primitive, k, row, col):
    env = make_env(cfg)
    obs, _ = env.reset(seed=1)
    grid = env.grid
    h = float(obs["heightmap"][row, col])
    env.step((primitive, k, row, col))
    name, x, y, z, yaw = env.sim.calls[-1]
    assert name == ("grasp" if primitive == Primitive.GRASP else "push")
    assert tuple(int(v) for v in grid.world_to_pixel(x, y)) == (row, col)
    assert yaw == pytest.approx(yaw_of_rotation(k, cfg.learning.rotations))
    p = cfg.primitive
    expected_z = max(h - p.grasp_depth_m, 0.0) if primitive == Primitive.GRASP else h + p.push_height_m
    assert z == pytest.approx(expected_z)


def test_held_target_ends_the_episode_with_the_stability_reward(cfg):
    env = make_env(cfg, phase="alone")
    env.reset(seed=0)
    n = cfg.heightmap.pixels
    _, reward, terminated, truncated, info = env.step((Primitive.GRASP, 0, n // 2, n // 2))
    assert terminated and not truncated and info["target_held"] and info["success"]
    assert info["drift_mm"] == pytest.approx(0.5) and info["rotation_deg"] == pytest.approx(np.degrees(0.01))
    assert reward == pytest.approx(0.5 / 1.05 + 0.5 / 1.01)
    assert 0 not in env.sim.xy  # put aside


def test_held_neighbour_earns_nothing_and_is_removed(cfg):
    env = make_env(cfg)
    env.reset(seed=0)
    neighbour = 1
    row, col = env.grid.world_to_pixel(*env.sim.xy[neighbour])
    _, reward, terminated, _, info = env.step((Primitive.GRASP, 0, int(row), int(col)))
    assert info["held_id"] == neighbour and not info["target_held"]
    assert reward == 0.0 and not terminated
    assert neighbour not in env.sim.xy


def test_refused_primitives_cost_an_action_and_the_budget_truncates(cfg):
    env = make_env(cfg, refuse=True)
    env.reset(seed=0)
    for i in range(cfg.action_budget):
        _, reward, terminated, truncated, info = env.step((Primitive.PUSH, 0, 5, 5))
        assert info["refused"] == "leaves the workspace" and info["actions"] == i + 1
        assert not terminated and truncated == (i == cfg.action_budget - 1)
        assert reward == 0.0


def test_push_reward_is_the_entropy_drop_on_the_recentred_box(cfg):
    env = make_env(cfg)
    env.reset(seed=2)
    target = np.array(env.sim.xy[0])
    # Push from the far side of a neighbour, away from the target: clutter falls, H drops.
    neighbour = np.array(env.sim.xy[1])
    away = (neighbour - target) / np.linalg.norm(neighbour - target)
    row, col = env.grid.world_to_pixel(*(neighbour - 0.01 * away))
    k = round(np.arctan2(away[1], away[0]) / (2 * np.pi) * cfg.learning.rotations) % cfg.learning.rotations
    _, reward, _, _, info = env.step((Primitive.PUSH, k, int(row), int(col)))
    assert reward == pytest.approx(info["entropy_before"] - info["entropy_after"])
    assert reward > 0


def test_out_of_range_action_is_rejected(cfg):
    env = make_env(cfg)
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step((Primitive.GRASP, cfg.learning.rotations, 0, 0))


def test_a_target_knocked_out_of_the_cameras_reach_fails_the_episode(cfg):
    env = make_env(cfg)
    env.reset(seed=0)
    env.sim.xy[0][:] = (0.5, 0.5)  # as if the last action had flung it away
    _, reward, terminated, truncated, info = env.step((Primitive.PUSH, 0, 5, 5))
    assert terminated and not truncated and not info["success"]
    assert "wrist camera" in info["lost"] and reward == 0.0


def test_a_target_pushed_out_of_the_bin_fails_the_episode(cfg):
    env = make_env(cfg)
    env.sim.surface_bounds = SurfaceBounds((-0.127, 0.127), (-0.127, 0.127))
    env.reset(seed=0)
    env.sim.xy[0][:] = (0.03, 0.19)  # over the +y wall, still in the camera's reach
    _, reward, terminated, truncated, info = env.step((Primitive.PUSH, 0, 5, 5))
    assert terminated and not truncated and not info["success"]
    assert "left the work surface" in info["lost"]
    env.reset(seed=0)
    env.sim.xy[0][:] = (0.03, 0.12)  # against the wall's inner face: on the floor, the episode goes on
    _, _, terminated, _, info = env.step((Primitive.PUSH, 0, 5, 5))
    assert not terminated and info["lost"] is None


@pytest.mark.parametrize("executed, held, detected, expected", [
    (False, None, None, "refused"), (True, 0, True, "held_target"), (True, 3, True, "held_neighbour"),
    (True, None, False, "closed_on_nothing"), (True, None, True, "dropped"), (True, None, None, "closed_on_nothing"),
])
def test_grasp_outcomes_name_every_way_a_grasp_ends(executed, held, detected, expected):
    from stablegrasp.world.env import grasp_outcome

    assert grasp_outcome(executed, held, 0, detected) == expected


def test_a_table_leaves_every_action_feasible_and_a_grasp_reports_its_outcome(cfg):
    env = make_env(cfg)
    env.reset(seed=0)
    assert env.action_mask() is None
    n = cfg.heightmap.pixels
    _, _, _, _, info = env.step((Primitive.GRASP, 0, n // 2, n // 2))
    assert info["grasp_outcome"] == "held_target"


def test_grasps_on_target_keep_only_the_grasps_that_close_on_the_target(cfg):
    cfg = load_config("suspension", ["primitive.grasp_on_target=true"])
    env = make_env(cfg)
    env.reset(seed=0)
    mask = env.action_mask()
    x, y = env.grid.pixel_to_world(*np.indices(mask.shape[2:]))
    on_target = np.hypot(x, y) <= RADIUS_M  # the fake scene's target lies at the origin
    assert (mask[Primitive.GRASP] == on_target).all() and mask[Primitive.PUSH].all()
    env.sim.hidden = True  # nothing of the target seen: every grasp stays in, a cover's too
    env.step((Primitive.PUSH, 0, 0, 0))
    assert env.action_mask().all()
    _, _, terminated, _, info = env.step((Primitive.GRASP, 0, *np.argwhere(on_target)[0]))
    assert terminated and info["target_held"]
    assert env.action_mask() is None  # the target is held: no cells to keep grasps to


class ChooseyCell(FakeCell):
    """Refuses the first action it is asked about after each primitive (and after a reset)."""

    def __init__(self, cfg) -> None:
        super().__init__(cfg)
        self.asked: list[tuple] = []
        self._refused_since = len(self.calls) - 1

    def check(self, primitive, x, y, z, yaw):
        self.asked.append((int(primitive), x, y, z, yaw))
        if self._refused_since == len(self.calls):
            return None
        self._refused_since = len(self.calls)
        return "no IK solution at tool position (0.1, 0.2, 0.3)"


def test_the_greedy_loop_passes_over_what_the_cell_would_refuse_without_spending_an_action():
    from stablegrasp.evaluation.evaluate import run_episode
    from stablegrasp.policy.agent import Agent

    # Without the gate's finger check, which could turn a grasp the cell was asked about into a push
    # (test_policy.py) on the untrained network's near-tied Q values: then the cell is asked one more
    # time than this test counts, and whether it is depends on the last bits of those values.
    cfg = load_config("suspension", ["entropy.finger_check=false"])
    cell = ChooseyCell(cfg)
    env = GraspEnv(cfg, reward=make_reward(Method("ours"), cfg.reward), phase="clutter", sim=cell, scenes=fake_scene)
    record = run_episode(env, Agent(cfg, Method("ours"), seed=1), seed=5)
    assert record.refusals == {}  # nothing executed was refused
    assert sum(record.refused_ahead.values()) == record.actions == len(cell.calls) >= 1
    assert all(kind.endswith(": no IK solution at tool position") for kind in record.refused_ahead)
    executed = [(1 if c[0] == "push" else 0, *c[1:]) for c in cell.calls]
    assert executed == cell.asked[1::2] and not set(executed) & set(cell.asked[::2])
