import stablegrasp.policy  # noqa: F401  (first: sets OMP_WAIT_POLICY before torch loads)

import dataclasses
import json

import numpy as np
import pytest
import torch

from stablegrasp.cli.main import main
from stablegrasp.config import load_config
from stablegrasp.errors import UserError
from stablegrasp.learning.checkpoint import first_difference
from stablegrasp.learning.replay import ReplayBuffer
from stablegrasp.learning.rollout import TRAIN_SEED_BASE, training_scene_seed
from stablegrasp.learning.settings import TrainSettings, epsilon_at
from stablegrasp.learning.trainer import Trainer
from stablegrasp.method import Method
from test_env import make_env


@pytest.fixture
def cfg():
    return load_config("suspension").replace(
        **{"learning.checkpoint_every": 4, "learning.phase1_steps": 6, "learning.replay_capacity": 64}
    )


def trainer(cfg, tmp_path, steps, method="ours"):
    return Trainer(cfg, TrainSettings(method=Method(method), steps=steps, seed=2), tmp_path, make_env=lambda c, r: make_env(c, r))


def test_training_seeds_never_meet_evaluation_seeds():
    assert training_scene_seed(0, 0) == TRAIN_SEED_BASE
    assert training_scene_seed(3, 7) == TRAIN_SEED_BASE + 3 * 100_000 + 7
    with pytest.raises(ValueError):
        training_scene_seed(0, 100_000)


def test_epsilon_decays_linearly_then_stays(cfg):
    lc = cfg.learning
    assert epsilon_at(0, cfg) == lc.epsilon_start
    assert epsilon_at(lc.epsilon_decay_steps // 2, cfg) == pytest.approx((lc.epsilon_start + lc.epsilon_end) / 2)
    assert epsilon_at(10 * lc.epsilon_decay_steps, cfg) == pytest.approx(lc.epsilon_end)


def test_replay_favours_surprising_samples():
    buffer = ReplayBuffer(100, 4)
    for i in range(100):
        buffer.add(np.zeros((4, 4)), i % 2, 0, 0, 0, label=float(i), surprise=float(i))
    rng = np.random.default_rng(0)
    drawn = [buffer.sample(rng, (0, 1)).index for _ in range(2000)]
    assert np.mean(drawn) > 60  # power law 2 over the rank: mean rank 2/3
    assert all(buffer.sample(rng, (1,)).primitive == 1 for _ in range(50))
    assert buffer.sample(rng, (7,)) is None
    buffer.add(np.ones((4, 4)), 0, 1, 2, 3, 9.0, 0.0)  # full: overwrites the oldest
    assert len(buffer) == 100 and buffer.labels[0] == 9.0


def test_tiny_training_run_writes_its_run_directory(cfg, tmp_path):
    t = trainer(cfg, tmp_path, steps=12)
    t.run(progress=False)
    lines = [json.loads(line) for line in (tmp_path / "actions.jsonl").read_text().splitlines()]
    assert [line["step"] for line in lines] == list(range(1, 13))
    assert {"phase", "primitive", "pixel", "rotation", "entropy", "reward", "target_held", "drift_mm"} <= set(lines[0])
    assert lines[0]["phase"] == 1 and lines[0]["primitive"] == "grasp"
    assert t.progress.phase == 2 and t.progress.phase2_start_step >= 6  # phase 1 of 6 actions
    for name in ("checkpoint.pt", "weights.pt", "learning_curves.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert len(t.replay) == 12


def test_a_fixed_phase1_length_replaces_the_success_rule(cfg, tmp_path):
    # A success rule that any first grasp passes would end phase 1 at the first episode end.
    rule = {"learning.phase1_window": 1, "learning.phase1_success": 0.0, "learning.phase1_steps": None}
    fixed = trainer(cfg.replace(**{**rule, "learning.phase1_steps": 9}), tmp_path / "fixed", steps=16)
    fixed.run(progress=False)
    first_end = next(step for step, _ in fixed.progress.episodes)
    assert fixed.progress.phase2_start_step == next(step for step, _ in fixed.progress.episodes if step >= 9)
    by_rule = trainer(cfg.replace(**rule), tmp_path / "rule", steps=16)
    by_rule.run(progress=False)
    assert by_rule.progress.phase2_start_step == first_end < 9


def test_resume_restores_everything(cfg, tmp_path):
    a = trainer(cfg, tmp_path, steps=5)
    a.run(progress=False)
    b = trainer(cfg, tmp_path, steps=9)
    b.restore()
    assert b.progress == a.progress and b.progress.step == 5  # the run's books, restored whole
    for pa, pb in zip(a.agent.nets.parameters(), b.agent.nets.parameters()):
        assert torch.equal(pa, pb)
    assert np.array_equal(a.replay.heightmaps[:5], b.replay.heightmaps[:5]) and len(b.replay) == 5
    assert a.rng.bit_generator.state == b.rng.bit_generator.state
    assert a.agent.rng.bit_generator.state == b.agent.rng.bit_generator.state
    assert b.optimiser.state_dict()["state"].keys() == a.optimiser.state_dict()["state"].keys()
    b.run(progress=False)
    steps = [json.loads(line)["step"] for line in (tmp_path / "actions.jsonl").read_text().splitlines()]
    assert steps == list(range(1, 10))


def test_corrupt_or_mismatched_checkpoint_is_a_user_error(cfg, tmp_path):
    trainer(cfg, tmp_path, steps=3).run(progress=False)
    with pytest.raises(UserError, match="different settings.*method"):
        trainer(cfg, tmp_path, steps=3, method="vpg").restore()
    data = (tmp_path / "checkpoint.pt").read_bytes()
    (tmp_path / "checkpoint.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(UserError, match="corrupt or unreadable"):
        trainer(cfg, tmp_path, steps=3).restore()


def test_first_difference_names_the_setting():
    assert first_difference({"a": {"b": 1}, "steps": 5}, {"a": {"b": 2}, "steps": 9}, ignore=("steps",)) == "a.b: 1 -> 2"
    assert first_difference({"x": [1, 2]}, {"x": (1, 2)}) is None
    assert first_difference({"a": {"b": 1, "c": 3}}, {"a": {"b": 2, "c": 4}}, ignore=("a.b",)) == "a.c: 3 -> 4"


def test_train_command_refuses_bad_input(tmp_path, capsys):
    assert main(["train", "--objects", "suspension", "--method", "vpg", "--no-action-prior", "--out", str(tmp_path)]) == 2
    assert "ablation" in capsys.readouterr().err
    assert main(["train", "--objects", "suspension", "--method", "ours", "--resume", "--out", str(tmp_path)]) == 2
    assert "no checkpoint" in capsys.readouterr().err


def _log(run_dir):
    return [json.loads(line) for line in (run_dir / "actions.jsonl").read_text().splitlines()]


def test_an_action_that_changed_nothing_has_no_future(cfg, tmp_path):
    """VPG's label rule, for every method: a refused action's label is its reward (0), not γ V(s)."""
    for method in ("ours", "vpg"):
        out = tmp_path / method
        t = Trainer(cfg, TrainSettings(method=Method(method), steps=6, seed=2), out, make_env=lambda c, r: make_env(c, r, refuse=True))
        t.run(progress=False)
        lines = _log(out)
        assert all(line["refused"] for line in lines)
        assert all(line["label"] == line["reward"] == 0.0 for line in lines)


def test_vpg_bootstraps_after_a_held_target_and_ours_does_not(cfg, tmp_path):
    from test_env import FakeGrasp

    def always_holds(c, r):
        env = make_env(c, r)
        env.sim.grasp = lambda x, y, z, yaw: FakeGrasp(True, None, 0, np.zeros(2), 0.0)
        return env

    labels = {}
    for method in ("ours", "vpg"):
        t = Trainer(cfg, TrainSettings(method=Method(method), steps=30, seed=2), tmp_path / method, make_env=always_holds)
        t.run(progress=False)
        held = [line for line in _log(tmp_path / method) if line["target_held"]]
        assert held, f"{method}: no grasp in 30 actions"
        labels[method] = [line["label"] - line["reward"] for line in held]
    assert all(v == 0.0 for v in labels["ours"])
    assert any(v != 0.0 for v in labels["vpg"])  # r + γ V(s') with s' the heightmap left behind


def test_vpg_explores_the_primitive_and_exploits_the_pixel(cfg):
    from stablegrasp.policy.agent import Agent
    from stablegrasp.policy.selection import best_pixel

    agent = Agent(cfg, Method("vpg"), seed=3)
    n = cfg.heightmap.pixels
    hm = np.zeros((n, n), np.float32)
    hm[30:40, 30:40] = 0.03
    push_q, grasp_q = agent.q_maps(hm)
    for _ in range(10):
        a = agent.act(hm, epsilon=1.0)
        assert a.explored
        d = best_pixel(a.decision.primitive, push_q, grasp_q, hm, agent.rule)
        assert (a.decision.rotation, a.decision.row, a.decision.col) == (d.rotation, d.row, d.col)


def test_outcome_summary_of_a_log_splits_greedy_grasps_and_old_lines():
    from stablegrasp.learning.outcomes import summarise_log

    def line(outcome, pixel, explored=False, **kw):
        base = {"phase": 2, "primitive": "grasp", "pixel": pixel, "q": 0.5, "explored": explored,
                "refused": None, "target_held": False, "held_id": None, "grasp_outcome": outcome}
        return {**base, **kw}

    lines = [
        line("held_target", [2, 2]),
        line("closed_on_nothing", [0, 0], explored=True),
        line(None, [2, 2], refused="path would hit the table or bin (tool at [0, 0, 0])"),  # an old line
        {"phase": 2, "primitive": "push", "pixel": [1, 1], "q": 0.1, "explored": False},
        {"phase": 1, "primitive": "grasp", "pixel": [2, 2], "q": 0.9, "explored": False, "grasp_outcome": "held_target"},
    ]
    s = summarise_log(lines, pixels=5, last=10)
    assert s["grasps"] == 3
    assert set(s["outcomes"]) == {"held_target", "closed_on_nothing", "refused"}
    assert "closed_on_nothing" not in s["greedy_outcomes"]
    assert s["outcomes"]["closed_on_nothing"]["median_distance_px"] == pytest.approx(2.8, abs=0.05)
    assert s["refusals"] == {"path would hit the table or bin": 1}
    assert s["push_share"] == pytest.approx(0.25)
    assert s["phase1"] == {"actions": 1, "greedy_grasps": 1, "greedy_held": 1, "explored_grasps": 0, "explored_held": 0}


def _point(target, n=50, grasp=None):
    from stablegrasp.evaluation.metrics import wilson_interval

    grasp = target if grasp is None else grasp
    return {"target_success": target, "target_ci": list(wilson_interval(round(target * n), n)),
            "grasp_success": grasp, "grasp_ci": list(wilson_interval(round(grasp * n), n))}


def test_greedy_curve_converges_when_the_last_three_intervals_meet():
    from stablegrasp.learning.curves import intervals_agree

    assert not intervals_agree([_point(0.9), _point(0.9)])  # too few
    assert intervals_agree([_point(0.1), _point(0.86), _point(0.9), _point(0.94)])
    assert not intervals_agree([_point(0.5), _point(0.7), _point(0.9)])  # still rising
    assert not intervals_agree([_point(0.9), _point(0.9, grasp=0.3), _point(0.9)])  # grasp success moved
    assert not intervals_agree([_point(0.9), {**_point(0.9), "grasp_ci": None}, _point(0.9)])  # no grasp


def test_greedy_curve_points_and_stop_at_convergence(cfg, tmp_path):
    calls = []

    def greedy_eval(agent):
        calls.append(agent.nets.training)
        return _point(0.8)

    settings = TrainSettings(method=Method("ours"), steps=40, seed=2, eval_every=3, until_converged=True)
    t = Trainer(cfg, settings, tmp_path, make_env=lambda c, r: make_env(c, r), greedy_eval=greedy_eval)
    t.run(progress=False)
    # Phase 1 ends at 6 actions; points from before phase 2 do not count, so the agreeing points at
    # 9, 12 and 15 end the run at step 15, not at the cap of 40.
    assert t.progress.phase2_start_step == 6
    assert [p["step"] for p in t.progress.curve] == [3, 6, 9, 12, 15] and t.progress.step == 15
    saved = json.loads((tmp_path / "greedy_curve.json").read_text())
    assert saved["converged"] and [p["step"] for p in saved["points"]] == [3, 6, 9, 12, 15]
    assert (tmp_path / "greedy_curve.png").stat().st_size > 0
    resumed = Trainer(cfg, settings, tmp_path, make_env=lambda c, r: make_env(c, r), greedy_eval=greedy_eval)
    resumed.restore()
    assert resumed.progress.curve == t.progress.curve and resumed.converged()
    with pytest.raises(ValueError, match="greedy_eval"):
        Trainer(cfg, TrainSettings(eval_every=3), tmp_path)


def test_the_convergence_rule_waits_for_its_floor(cfg, tmp_path):
    settings = TrainSettings(method=Method("ours"), steps=40, seed=2, eval_every=3, until_converged=True, min_steps=20)
    t = Trainer(cfg, settings, tmp_path, make_env=lambda c, r: make_env(c, r), greedy_eval=lambda agent: _point(0.8))
    t.run(progress=False)
    # The points agree from step 15 on, as above; the run goes on to its floor and ends there, with
    # the final policy's point.
    assert [p["step"] for p in t.progress.curve][-3:] == [15, 18, 20] and t.progress.step == 20
    with pytest.raises(ValueError, match="min_steps"):
        Trainer(cfg, TrainSettings(eval_every=3, min_steps=20), tmp_path, greedy_eval=lambda agent: _point(0.8))


def test_the_best_greedy_point_after_phase_1_keeps_its_policy(cfg, tmp_path):
    # Points at 3 and 6 are phase 1's (it ends at 6) and do not count, however high.
    scores = iter([0.9, 0.5, 0.8, 0.95, 0.6, 0.7, 0.7])
    seen = []

    def greedy_eval(agent):
        seen.append({k: v.clone() for k, v in agent.nets.state_dict().items()})
        return _point(next(scores))

    settings = TrainSettings(method=Method("ours"), steps=21, seed=2, eval_every=3)
    t = Trainer(cfg, settings, tmp_path, make_env=lambda c, r: make_env(c, r), greedy_eval=greedy_eval)
    t.run(progress=False)
    assert json.loads((tmp_path / "greedy_curve.json").read_text())["best_step"] == 12 == t.best_step()

    def weights(name):
        return torch.load(tmp_path / name, weights_only=True)["state_dict"]

    best = weights("best_weights.pt")
    assert all(torch.equal(best[k], seen[3][k]) for k in best)  # the fourth point, at step 12
    assert not all(torch.equal(best[k], weights("weights.pt")[k]) for k in best)  # training went on
    (tmp_path / "best_weights.pt").write_bytes(b"a later point's, lost with the kill")
    resumed = Trainer(cfg, settings, tmp_path, make_env=lambda c, r: make_env(c, r), greedy_eval=greedy_eval)
    resumed.restore()
    assert all(torch.equal(weights("best_weights.pt")[k], best[k]) for k in best)
    early = tmp_path / "early"  # killed before its first best point: a best file it left is no run's
    Trainer(cfg, TrainSettings(method=Method("ours"), steps=4, seed=2, eval_every=3), early,
            make_env=lambda c, r: make_env(c, r), greedy_eval=lambda agent: _point(0.5)).run(progress=False)
    (early / "best_weights.pt").write_bytes(b"a later point's")
    Trainer(cfg, settings, early, make_env=lambda c, r: make_env(c, r), greedy_eval=greedy_eval).restore()
    assert not (early / "best_weights.pt").exists()


def test_the_selection_chooses_among_the_best_points_on_fresh_scenes(cfg, tmp_path):
    # Phase 2 points at 9..21 score 0.5, 0.8, 0.95, 0.6, 0.7: the three best are 15, 12 and 21. On
    # the selection's scenes the policy of step 21 does best, and is selected over the curve's best.
    scores = iter([0.9, 0.5, 0.5, 0.8, 0.95, 0.6, 0.7])
    seen: dict[int, dict] = {}

    def greedy_eval(agent):
        seen[3 * (len(seen) + 1)] = {k: v.clone() for k, v in agent.nets.state_dict().items()}
        return _point(next(scores))

    asked: list[int] = []

    def select_eval(agent):
        state = agent.nets.state_dict()
        step = next(s for s, nets in seen.items() if all(torch.equal(state[k], nets[k]) for k in nets))
        asked.append(step)
        if len(asked) == 2 and not (tmp_path / "killed").exists():
            (tmp_path / "killed").touch()
            raise KeyboardInterrupt  # a kill during the selection: the first candidate's figures are saved
        return {**_point({12: 0.7, 15: 0.6, 21: 0.9}[step]), "episodes": 4}

    settings = TrainSettings(method=Method("ours"), steps=21, seed=2, eval_every=3, select_episodes=4)

    def trainer():
        return Trainer(cfg, settings, tmp_path, make_env=lambda c, r: make_env(c, r), greedy_eval=greedy_eval,
                       select_eval=select_eval)

    with pytest.raises(KeyboardInterrupt):
        trainer().run(progress=False)
    assert asked == [12, 15] and not (tmp_path / "selection.json").exists()
    resumed = trainer()
    resumed.restore()
    assert resumed.selection_pending() and resumed.progress.step == 21
    resumed.run(progress=False)
    assert asked == [12, 15, 15, 21]  # step 12's figures came back with the checkpoint
    assert not resumed.selection_pending()
    chosen = json.loads((tmp_path / "selection.json").read_text())
    assert (chosen["selected_step"], chosen["best_step"]) == (21, 15)
    assert [p["step"] for p in chosen["candidates"]] == [12, 15, 21]
    selected = torch.load(tmp_path / "selected_weights.pt", weights_only=True)["state_dict"]
    assert all(torch.equal(selected[k], seen[21][k]) for k in selected)

    def killed(agent):
        raise KeyboardInterrupt

    longer = dataclasses.replace(settings, steps=24)  # the run goes on, to a new best point at 24

    def going_on(select):
        t = Trainer(cfg, longer, tmp_path, make_env=lambda c, r: make_env(c, r), greedy_eval=lambda agent: _point(0.99),
                    select_eval=select)
        t.restore()
        return t

    with pytest.raises(KeyboardInterrupt):
        going_on(killed).run(progress=False)  # killed during its new selection
    assert (tmp_path / "selection.json").exists()
    again = going_on(select_eval)
    assert again.selection_pending() and not (tmp_path / "selection.json").exists()
    assert not (tmp_path / "selected_weights.pt").exists()  # the earlier choice no longer describes the run
    with pytest.raises(ValueError, match="select_eval"):
        Trainer(cfg, TrainSettings(eval_every=3, select_episodes=4), tmp_path, greedy_eval=greedy_eval)


def test_greedy_curve_without_convergence_ends_with_the_final_policy(cfg, tmp_path):
    settings = TrainSettings(method=Method("vpg"), steps=7, seed=2, eval_every=3)
    t = Trainer(cfg, settings, tmp_path, make_env=lambda c, r: make_env(c, r), greedy_eval=lambda agent: _point(0.5))
    t.run(progress=False)
    assert [p["step"] for p in t.progress.curve] == [3, 6, 7]


def test_train_command_refuses_a_greedy_curve_that_makes_no_sense(tmp_path, capsys):
    base = ["train", "--objects", "suspension", "--method", "ours", "--out", str(tmp_path)]
    assert main(base + ["--until-converged"]) == 2
    assert "--eval-every" in capsys.readouterr().err
    assert main(base + ["--eval-every", "-5"]) == 2
    assert main(base + ["--eval-every", "10", "--eval-episodes", "0"]) == 2
    assert "--eval-episodes" in capsys.readouterr().err
    assert main(base + ["--eval-every", "10", "--min-steps", "500"]) == 2
    assert "--min-steps is the floor of --until-converged" in capsys.readouterr().err
    assert main(base + ["--eval-every", "10", "--until-converged", "--min-steps", "4000", "--steps", "3000"]) == 2
    assert "--min-steps must be 0..3000, not 4000" in capsys.readouterr().err
    assert main(base + ["--select-episodes", "200"]) == 2
    assert "--select-episodes chooses among a greedy curve's points" in capsys.readouterr().err
    assert main(base + ["--eval-every", "10", "--select-top", "2"]) == 2
    assert "--select-top is how many points --select-episodes chooses among" in capsys.readouterr().err
    assert main(base + ["--eval-every", "10", "--select-episodes", "200", "--select-top", "0"]) == 2
    assert "--select-top must be 1..20, not 0" in capsys.readouterr().err
    assert main(base + ["--eval-every", "10", "--select-episodes", "20000"]) == 2
    assert "--select-episodes must be 0..10000" in capsys.readouterr().err


def test_a_killed_run_leaves_nothing_that_resume_cannot_mend(cfg, tmp_path):
    t = trainer(cfg, tmp_path, steps=5)
    t.run(progress=False)
    log = tmp_path / "actions.jsonl"
    log.write_text(log.read_text() + '{"step": 6, "phase": ')  # a kill while a line was written
    (tmp_path / ".checkpoint.pt.abc.tmp").write_bytes(b"half a checkpoint")  # a kill mid-write
    (tmp_path / "weights.pt").write_bytes(b"")  # a kill between checkpoint and weights
    b = trainer(cfg, tmp_path, steps=7)
    b.restore()
    assert [json.loads(line)["step"] for line in log.read_text().splitlines()] == [1, 2, 3, 4, 5]
    assert (tmp_path / "weights.pt").stat().st_size > 0
    b.run(progress=False)
    assert not list(tmp_path.glob(".*.tmp"))
    assert [json.loads(line)["step"] for line in log.read_text().splitlines()] == list(range(1, 8))
    log.write_text('{"step": 1}\nnot json\n{"step": 2}\n')
    with pytest.raises(UserError, match="line 2 is not an action record"):
        trainer(cfg, tmp_path, steps=7).restore()


def test_ctrl_c_saves_a_checkpoint_that_resumes(cfg, tmp_path, monkeypatch):
    t = trainer(cfg, tmp_path, steps=20)
    consume = t._consume

    def interrupted(transition, log):
        consume(transition, log)
        if t.progress.step == 3:
            raise KeyboardInterrupt

    monkeypatch.setattr(t, "_consume", interrupted)
    with pytest.raises(KeyboardInterrupt):
        t.run(progress=False)
    b = trainer(cfg, tmp_path, steps=20)
    b.restore()
    assert b.progress.step == 3 and len(b.replay) == 3


def test_a_rerun_without_resume_never_appends_to_an_earlier_runs_log(cfg, tmp_path, capsys):
    t = trainer(cfg, tmp_path, steps=3)
    t.run(progress=False)
    assert (tmp_path / "checkpoint.pt").is_file()
    (tmp_path / "checkpoint.pt").unlink()  # as if killed before any checkpoint: the log alone is left
    assert main(["train", "--objects", "suspension", "--method", "ours", "--steps", "3", "--out", str(tmp_path)]) == 2
    assert "already holds a run" in capsys.readouterr().err


def test_vpg_two_phase_starts_with_grasps_on_the_target_alone(cfg, tmp_path):
    settings = TrainSettings(method=Method("vpg", two_phase=True), steps=8, seed=2)
    t = Trainer(cfg, settings, tmp_path, make_env=lambda c, r: make_env(c, r))
    assert t.progress.phase == 1 and Method("vpg").phase1 is False and TrainSettings().method.phase1 is True
    t.run(progress=False)
    lines = _log(tmp_path)
    assert lines[0]["phase"] == 1 and all(x["primitive"] == "grasp" for x in lines if x["phase"] == 1)
    assert t.progress.phase == 2  # phase 1 of 6 actions, as for ours
    assert "(two phases)" in t._title()


def test_two_phase_is_for_vpg(tmp_path, capsys):
    assert main(["train", "--objects", "suspension", "--method", "ours", "--two-phase", "--out", str(tmp_path)]) == 2
    assert "applies to --method vpg" in capsys.readouterr().err


def _blocking_env(cfg, blocked):
    """A fake-cell env whose mask leaves no action where ``blocked(resets, steps)`` says so (counted
    within the episode), as a tooth in a bin corner leaves none."""
    env = make_env(cfg)
    counts = {"resets": 0, "steps": 0}
    reset, step, mask = env.reset, env.step, env.action_mask

    def counted_reset(**kw):
        counts["resets"], counts["steps"] = counts["resets"] + 1, 0
        return reset(**kw)

    def counted_step(action):
        counts["steps"] += 1
        return step(action)

    def blocking_mask():
        if blocked(counts["resets"], counts["steps"]):
            return np.zeros((2, cfg.learning.rotations, cfg.heightmap.pixels, cfg.heightmap.pixels), bool)
        return mask()

    env.reset, env.step, env.action_mask = counted_reset, counted_step, blocking_mask
    return env


def test_training_passes_over_a_scene_out_of_reach_and_truncates_where_an_action_leaves_it_so():
    from stablegrasp.learning.rollout import Rollout

    cfg = load_config("suspension")
    # the first scene starts out of reach; the second is after its first action
    rollout = Rollout(cfg, TrainSettings(steps=3, seed=2),
                      make_env=lambda c, r: _blocking_env(c, lambda resets, steps: resets == 1 or (resets == 2 and steps >= 1)))
    first = rollout.step(0.0, 2)
    assert first.episode == 1  # episode 0 was passed over without an action
    assert first.truncated and first.info["out_of_reach"]
    assert first.label == pytest.approx(first.reward)  # nothing to bootstrap from
    assert rollout.step(0.0, 2).episode == 2


def test_an_evaluation_episode_out_of_reach_ends_as_a_failure(capsys):
    from stablegrasp.cli.evaluate import print_summary
    from stablegrasp.evaluation.evaluate import run_episode
    from stablegrasp.evaluation.metrics import summarise
    from stablegrasp.policy.agent import Agent

    cfg = load_config("suspension")
    env = _blocking_env(cfg, lambda resets, steps: steps >= 1)  # the first action leaves the target out of reach
    record = run_episode(env, Agent(cfg, Method("ours"), seed=0), seed=5)
    assert record.out_of_reach and not record.success and record.actions == 1
    assert summarise([record])["episodes_out_of_reach"] == 1
    print_summary({**summarise([record]), "object_set": "suspension", "method": "ours"})
    assert "1 of the episodes ended with the target out of the cell's reach" in capsys.readouterr().out


def test_training_scenes_that_all_start_out_of_reach_are_the_users_error():
    from stablegrasp.errors import NothingFeasible
    from stablegrasp.learning.rollout import MAX_SCENES_OUT_OF_REACH, Rollout

    cfg = load_config("suspension")
    rollout = Rollout(cfg, TrainSettings(steps=3, seed=2), make_env=lambda c, r: _blocking_env(c, lambda resets, steps: True))
    with pytest.raises(NothingFeasible, match=f"{MAX_SCENES_OUT_OF_REACH} training scenes in a row"):
        rollout.step(0.0, 2)
    assert rollout.next_episode == MAX_SCENES_OUT_OF_REACH

