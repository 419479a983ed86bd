import numpy as np
import pytest

from stablegrasp.config import RewardConfig
from stablegrasp.geometry.heightmap import heightmap_changed
from stablegrasp.learning.rewards import make_reward, stability_reward
from stablegrasp.method import Method
from stablegrasp.primitive import Outcome

CFG = RewardConfig()


def outcome(primitive="grasp", held=True, drift=(0.0, 0.0), rot=0.0, before=None, after=None, h0=1.0, h1=1.0, executed=True):
    before = np.zeros((20, 20), np.float32) if before is None else before
    after = before if after is None else after
    return Outcome(primitive, executed, held, np.array(drift) if held else None, rot if held else None, before, after, h0, h1)


def test_still_grasp_earns_alpha_plus_beta():
    assert stability_reward(np.zeros(2), 0.0, CFG) == pytest.approx(1.0)


def test_firm_grasp_earns_about_0_9():
    r = stability_reward(np.array([0.0007, 0.0007]), np.radians(2.0), CFG)  # under 1 mm, 2 degrees
    assert 0.88 < r < 0.96


def test_slipping_grasp_earns_about_0_5():
    r = stability_reward(np.array([0.015, 0.0]), np.radians(30.0), CFG)
    assert r == pytest.approx(0.5 / 2.5 + 0.5 / (1 + np.pi / 6))
    assert 0.45 < r < 0.56


def test_units_decide_the_slope():
    in_metres = RewardConfig(drift_unit_m=1.0)
    assert stability_reward(np.array([0.015, 0.0]), 0.0, in_metres) > 0.99


def test_ours_grasp_reward_only_for_a_held_target():
    reward = make_reward(Method("ours"), CFG)
    assert reward(outcome(held=False)) == 0.0
    assert reward(outcome(drift=(0.01, 0.0), rot=0.5)) == pytest.approx(0.5 / 2 + 0.5 / 1.5)
    assert make_reward(Method("ours", stability_reward=False), CFG)(outcome(drift=(0.01, 0.0), rot=0.5)) == 1.0


def test_ours_push_reward_is_the_entropy_drop():
    reward = make_reward(Method("ours"), CFG)
    assert reward(outcome("push", held=False, h0=1.7, h1=1.2)) == pytest.approx(0.5)
    assert reward(outcome("push", held=False, h0=1.2, h1=1.5)) == pytest.approx(-0.3)


def test_vpg_rewards():
    reward = make_reward(Method("vpg"), CFG)
    before = np.zeros((20, 20), np.float32)
    moved = before.copy()
    moved[:5, :5] = 0.03  # 25 cells > change_min_pixels (20)
    slight = before.copy()
    slight[:3, :3] = 0.03  # 9 cells
    assert reward(outcome("push", held=False, before=before, after=moved)) == 0.5
    assert reward(outcome("push", held=False, before=before, after=slight)) == 0.0
    assert reward(outcome("push", held=False, before=before, after=moved, executed=False)) == 0.0
    assert reward(outcome(drift=(0.02, 0.0), rot=1.0)) == 1.0
    assert reward(outcome(held=False)) == 0.0


def test_change_detector_ignores_sub_threshold_noise():
    before = np.zeros((20, 20))
    assert not heightmap_changed(before, before + 0.005, CFG)
    assert heightmap_changed(before, before + 0.02, CFG)
