"""The registered Gymnasium envs: ids, Gymnasium's own checker on a real cell, the observation
wrapper over the fake cell of test_env, and the kwargs gymnasium.make passes on."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import stablegrasp
from stablegrasp.config import load_config
from stablegrasp.gym import TargetGrasp
from stablegrasp.learning.rewards import make_reward
from stablegrasp.method import Method
from stablegrasp.primitive import Outcome, Primitive
from stablegrasp.world.env import GraspEnv
from test_env import HEIGHT_M, FakeCell, fake_scene

IDS = [f"stablegrasp/TargetGrasp-{name}-v0" for name in ("Suspension", "Teeth", "Ycb", "Blocks")]


def test_importing_the_package_registers_every_set_without_mujoco_or_torch():
    code = ("import sys, gymnasium, stablegrasp\n"
            f"missing = [i for i in {IDS!r} if i not in gymnasium.registry]\n"
            "heavy = [m for m in ('mujoco', 'torch', 'cv2') if m in sys.modules]\n"
            "print(missing, heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[] []"
    assert sorted(stablegrasp.ENV_IDS.values()) == sorted(IDS)


def test_the_registered_env_passes_gymnasiums_checker():
    env = gymnasium.make("stablegrasp/TargetGrasp-Teeth-v0")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # The registered env is the wrapper: GraspEnv's own observation holds NaN, which no Box contains.
        check_env(env)
    others = [str(w.message) for w in caught if "different from the unwrapped version" not in str(w.message)]
    assert others == []  # e.g. an unbounded Box, or steps only "similar" for the same seed and action


class ShadowCell(FakeCell):
    """The fake cell with a shadow: its first heightmap row is unknown."""

    def capture_heightmap(self, center_xy):
        heightmap, depth, pose = super().capture_heightmap(center_xy)
        heightmap[0] = np.nan
        return heightmap, depth, pose


@pytest.fixture
def env():
    cfg = load_config("suspension")
    return TargetGrasp(GraspEnv(cfg, reward=make_reward(Method("ours"), cfg.reward), sim=ShadowCell(cfg), scenes=fake_scene))


def test_unknown_cells_read_zero_with_the_mask_set(env):
    raw, _ = env.unwrapped.reset(seed=1)
    assert raw not in env.unwrapped.observation_space  # NaN
    obs, _ = env.reset(seed=1)
    n = obs["heightmap"].shape[0]
    assert obs in env.observation_space
    assert obs["unknown"].dtype == np.int8 and obs["unknown"][0].all() and not obs["unknown"][1:].any()
    assert not obs["heightmap"][0].any()
    assert obs["heightmap"][n // 2, n // 2] == pytest.approx(HEIGHT_M)  # the target, as measured


def test_step_keeps_info_but_wall_time(env):
    env.reset(seed=1)
    n = env.observation_space["heightmap"].shape[0]
    obs, _, _, _, info = env.step((Primitive.PUSH, 0, n // 2, n // 2))
    assert obs in env.observation_space
    assert "seconds" not in info and info["primitive"] == "push" and info["executed"]


def test_unseeded_resets_draw_new_scenes_that_a_seeded_reset_fixes(env):
    env.reset(seed=5)
    seeds = [env.reset()[1]["seed"] for _ in range(3)]
    env.reset(seed=5)
    assert [env.reset()[1]["seed"] for _ in range(3)] == seeds
    assert len(set(seeds)) == 3 and None not in seeds


def test_make_passes_method_depth_noise_and_phase_on():
    env = gymnasium.make("stablegrasp/TargetGrasp-Suspension-v0", method="vpg", depth_noise="l515", phase="alone")
    inner = env.unwrapped
    assert inner.phase == "alone" and inner.depth_noise is not None
    flat = np.zeros((4, 4), np.float32)
    # A push that lowered the entropy but changed no cell: ours rewards the entropy drop, VPG nothing.
    assert inner.reward_fn(Outcome("push", True, False, None, None, flat, flat, 0.5, 0.2)) == 0.0
    obs, _ = env.reset(seed=0)
    assert obs in env.observation_space


@pytest.mark.parametrize("kwargs, error, match", [
    ({"method": "dqn"}, ValueError, "ours or vpg"),
    ({"depth_noise": "kinect"}, ValueError, "l515, d435"),
    ({"phase": "pile"}, ValueError, "phase must be one of"),
    ({"colour": "red"}, TypeError, "colour"),
])
def test_make_refuses_bad_kwargs_in_one_line(kwargs, error, match):
    with pytest.raises(error, match=match):
        gymnasium.make("stablegrasp/TargetGrasp-Teeth-v0", **kwargs)
