"""evaluate and benchmark on Ray workers, over the fake cell of test_env: the serial run's records in
job order; a dead worker's job redone once; a worker's UserError as one line; benchmark runs as tasks.

One local Ray with 2 CPUs serves the whole module (it takes 5-10 s to start).
"""

import stablegrasp.policy  # noqa: F401  (first: sets OMP_WAIT_POLICY before torch loads)

import json
import os
from functools import partial
from pathlib import Path

import pytest

from stablegrasp.config import load_config
from stablegrasp.errors import UserError
from stablegrasp.evaluation.benchmark import run_benchmark
from stablegrasp.evaluation.evaluate import EvalSetup, evaluate, evaluate_parallel, seeded_jobs
from stablegrasp.method import Method
from stablegrasp.cluster import ray_session
from stablegrasp.fanout import fan_out
from stablegrasp.policy.agent import Agent
from test_env import make_env

JOBS = list(seeded_jobs([0, 1, 2]))


@pytest.fixture(scope="module")
def ray_cluster():
    with pytest.MonkeyPatch.context() as mp:
        # Workers import the fake cell's env factory by its module's name (test_env), as Ray pickled it.
        here = str(Path(__file__).parent)
        mp.setenv("PYTHONPATH", os.pathsep.join(p for p in (here, os.environ.get("PYTHONPATH")) if p))
        with ray_session(None, num_cpus=2):
            yield


@pytest.fixture(scope="module")
def cfg():
    return load_config("suspension").replace(action_budget=3, **{"learning.phase1_steps": 2})


@pytest.fixture(scope="module")
def setup(cfg, tmp_path_factory):
    weights = tmp_path_factory.mktemp("policy") / "weights.pt"
    Agent(cfg, Method("ours"), seed=4).save(weights)  # untrained: any policy does for equality
    return EvalSetup(cfg, weights, make_env=make_env)


def test_workers_return_the_serial_records_in_seed_order(ray_cluster, setup):
    env, agent = setup.build()
    serial = evaluate(env, agent, JOBS, total=len(JOBS), progress=False)
    parallel = evaluate_parallel(setup, JOBS, workers=2, progress=False)
    assert [vars(r) for r in parallel] == [vars(r) for r in serial]
    assert [r.seed for r in parallel] == [0, 1, 2]


def test_a_dead_workers_job_is_redone_once_and_a_user_error_comes_back_as_it_is(ray_cluster, tmp_path, capsys):
    import ray

    marker = tmp_path / "died"

    class Worker:  # defined here, so that Ray pickles it by value: its workers need not import torch
        def run(self, job):
            if (job == 1 and not marker.exists()) or job == 7:
                marker.touch()
                os._exit(1)
            if job == 9:
                raise UserError("job 9 is a bad job")
            return 10 * job

    actor = ray.remote(num_cpus=1)(Worker)
    run = partial(fan_out, submit=lambda job, worker: worker.run.remote(job), new_slot=actor.remote,
                  label=lambda job: f"job {job}")
    assert dict(run([0, 1, 2], slots=2)) == {0: 0, 1: 10, 2: 20}
    assert "job 1: its Ray worker died" in capsys.readouterr().err
    with pytest.raises(UserError, match="^job 9 is a bad job$"):
        list(run([9], slots=1))
    with pytest.raises(RuntimeError, match="job 7: its Ray worker died twice"):
        list(run([7], slots=1))


def test_benchmark_runs_as_ray_tasks_and_resumes_without_redoing(ray_cluster, cfg, tmp_path):
    variants = [Method.from_variant("ours"), Method.from_variant("vpg")]
    bench = partial(run_benchmark, [cfg], variants, tmp_path, steps=3, episodes=2, progress=False, make_env=make_env)
    results = bench(workers=2)
    rows = results["sets"]["suspension"]["variants"]
    assert list(rows) == ["ours", "vpg"] and all(r["training_actions"] == 3 for r in rows.values())
    assert "| suspension | vpg | 3 |" in (tmp_path / "results.md").read_text()
    assert (tmp_path / "suspension" / "learning_curves.png").is_file()
    evaluations = {v.variant: tmp_path / "suspension" / v.variant / "evaluation.json" for v in variants}
    written = {name: path.stat().st_mtime_ns for name, path in evaluations.items()}
    assert all(json.loads(p.read_text())["episodes"] == 2 for p in evaluations.values())
    again = bench(workers=0)  # finished runs and evaluations are reused, not redone
    assert {name: path.stat().st_mtime_ns for name, path in evaluations.items()} == written
    assert again["sets"] == results["sets"]


def test_a_dead_local_ray_is_one_line_that_says_the_command_resumes(monkeypatch):
    import ray
    from ray.exceptions import LocalRayletDiedError

    def dead(ref):
        raise LocalRayletDiedError()

    monkeypatch.setattr(ray, "wait", lambda refs, num_returns: ([refs[0]], refs[1:]))
    monkeypatch.setattr(ray, "get", dead)
    with pytest.raises(UserError, match="^job 0: this machine's Ray stopped .* run the same command again to resume$"):
        list(fan_out([0, 1], lambda job, slot: f"ref {job}", slots=2, label=lambda job: f"job {job}"))
