"""Training at scale: batched replay updates, the learner's device, Ray rollout actors (on the real cell)."""

import stablegrasp.policy  # noqa: F401  (first: sets OMP_WAIT_POLICY before torch loads)

import json

import numpy as np
import pytest
import torch

from stablegrasp.config import load_config
from stablegrasp.learning.settings import TrainSettings
from stablegrasp.learning.trainer import Trainer
from stablegrasp.policy.network import QNetworks
from test_env import make_env


@pytest.fixture
def cfg():
    return load_config("suspension").replace(
        **{"learning.checkpoint_every": 4, "learning.phase1_steps": 6, "learning.replay_capacity": 64}
    )


def test_a_batch_of_heightmaps_gives_each_its_own_q_map():
    nets = QNetworks(40, 8, 0.1)
    rng = np.random.default_rng(0)
    heightmaps = torch.as_tensor(rng.uniform(0, 0.05, (3, 40, 40)), dtype=torch.float32)
    ks = torch.tensor([0, 3, 5])
    batched = nets.grasp(heightmaps, ks)
    for i in range(3):
        alone = nets.grasp(heightmaps[i], ks[i:i + 1])[0]
        assert torch.allclose(batched[i], alone, atol=1e-5)


def test_a_batched_update_is_the_sum_of_its_samples(cfg, tmp_path):
    """One optimiser step on two samples moves the weights as the summed loss says (not two steps)."""
    t = Trainer(cfg, TrainSettings(steps=1), tmp_path, make_env=lambda c, r: make_env(c, r))
    rng = np.random.default_rng(1)
    n = cfg.heightmap.pixels
    samples = [(rng.uniform(0, 0.03, (n, n)).astype(np.float32), p, k, 10, 20, 1.0) for p, k in ((0, 3), (1, 5))]
    before = [p.detach().clone() for p in t.agent.nets.parameters()]
    predicted = t._learn(samples)
    assert predicted.shape == (2,)
    moved = sum(float((p.detach() - b).abs().sum()) for p, b in zip(t.agent.nets.parameters(), before))
    assert moved > 0
    # The grasp sample's Q before the step is the network's Q at its executed rotation and pixel.
    t2 = Trainer(cfg, TrainSettings(steps=1), tmp_path / "b", make_env=lambda c, r: make_env(c, r))
    t2.agent.nets.load_state_dict({k: v for k, v in zip(t2.agent.nets.state_dict(), before)})
    _, grasp_q = t2.agent.q_maps(samples[0][0])
    assert predicted[0] == pytest.approx(grasp_q[3, 10, 20], abs=1e-5)


def test_replay_ratio_sets_the_updates_per_action(cfg, tmp_path):
    counts = {}
    for ratio in (0, 3):
        c = cfg.replace(**{"learning.replay_ratio": ratio, "learning.replay_batch": 2})
        t = Trainer(c, TrainSettings(steps=6), tmp_path / str(ratio), make_env=lambda c, r: make_env(c, r))
        calls = []
        learn = t._learn
        t._learn = lambda samples: calls.append(len(samples)) or learn(samples)
        t.run(progress=False)
        counts[ratio] = calls
    assert counts[0] == [1] * 6  # the executed action only
    assert len(counts[3]) == 6 + 3 * 6 and max(counts[3]) == 2  # after each action, 3 batches of 2 (drawn with replacement)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_the_learner_trains_on_cuda(cfg, tmp_path):
    t = Trainer(cfg, TrainSettings(steps=6), tmp_path, make_env=lambda c, r: make_env(c, r), device="cuda")
    t.run(progress=False)
    assert next(t.agent.nets.parameters()).is_cuda and t.progress.step == 6
    weights = torch.load(tmp_path / "weights.pt", weights_only=True)
    assert all(not v.is_cuda for v in weights["state_dict"].values())


def test_a_resumed_run_knows_each_rollouts_next_episode(cfg, tmp_path):
    a = Trainer(cfg, TrainSettings(steps=9, seed=4), tmp_path, make_env=lambda c, r: make_env(c, r))
    a.run(progress=False)
    lines = [json.loads(line) for line in (tmp_path / "actions.jsonl").read_text().splitlines()]
    b = Trainer(cfg, TrainSettings(steps=12, seed=4), tmp_path, make_env=lambda c, r: make_env(c, r))
    b.restore()
    assert b.progress.next_episodes == [lines[-1]["episode"] + 1]
    b.run(progress=False)
    lines = [json.loads(line) for line in (tmp_path / "actions.jsonl").read_text().splitlines()]
    assert [line["step"] for line in lines] == list(range(1, 13))
    episodes = [line["episode"] for line in lines]
    assert episodes == sorted(episodes)  # no episode played twice


# -- Ray: real cells, so a few seconds each ---------------------------------------------------------------


@pytest.fixture(scope="module")
def local_ray():
    pytest.importorskip("ray")
    from stablegrasp import cluster

    cluster.start(num_cpus=2)
    yield
    cluster.stop()


def test_a_dead_actor_is_replaced_and_replays_its_episode(cfg, local_ray, capsys):
    import ray

    from stablegrasp.learning.actors import ActorPool
    from stablegrasp.policy.agent import Agent

    c = cfg.replace(**{"learning.actor_sync_every": 2})
    settings = TrainSettings(steps=10, seed=5, workers=1)
    pool = ActorPool(c, settings, [0], Agent(c).nets)
    try:
        first = pool.collect(0.5, 2)
        assert [t.episode for t in first] == [0, 0] or first[0].ended
        ray.kill(pool._actors[0])
        assert pool.collect(0.5, 2) == []  # the batch in flight died with its actor
        assert "rollout actor 0 died" in capsys.readouterr().err
        again = pool.collect(0.5, 2)
        expected = 0 if not first[-1].ended else 1
        assert again[0].episode == expected and pool.restarts == 1
    finally:
        pool.close()
