"""Benchmark rows come from each run's files; phase 1's lone-target episodes never count as clutter."""

import json

from stablegrasp.evaluation.benchmark import collect, summarise_run
from stablegrasp.evaluation.metrics import EpisodeRecord, summarise


def write_run(run_dir, episodes):
    """episodes: (phase, actions, held) each; one log line per action as the trainer writes them, the
    last action of an episode a grasp."""
    run_dir.mkdir(parents=True)
    step, lines = 0, []
    for number, (phase, actions, held) in enumerate(episodes):
        for a in range(actions):
            step += 1
            lines.append({"step": step, "phase": phase, "episode": number, "target_held": held and a == actions - 1,
                          "primitive": "grasp" if a == actions - 1 else "push",
                          "seconds": {"sim": 0.1, "forward": 0.02, "backward": 0.01, "replay": 0.01}})
    (run_dir / "actions.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    evaluation = summarise([EpisodeRecord(seed=0, success=True, actions=2, grasps=1, grasps_held_target=1)])
    (run_dir / "evaluation.json").write_text(json.dumps(evaluation))


def test_sample_efficiency_counts_clutter_episodes_against_all_actions(tmp_path):
    run = tmp_path / "suspension" / "ours"
    write_run(run, [(1, 1, True)] * 300 + [(2, 2, True)] * 200)
    row = summarise_run(run)
    assert row["phase2_start_step"] == 301
    assert row["training_actions"] == 700 and row["training_episodes"] == 500
    assert row["sample_efficiency_actions"] == 700  # the 200th clutter episode ends at action 700
    assert row["training_clutter_success_last200"] == 1.0
    assert abs(row["training_seconds_per_step"] - 0.14) < 1e-9
    assert row["greedy_80_actions"] is None  # no greedy curve
    points = [{"step": 500, "target_success": 0.5}, {"step": 1000, "target_success": 0.85}, {"step": 1500, "target_success": 0.7}]
    (run / "greedy_curve.json").write_text(json.dumps({"points": points, "converged": False}))
    assert summarise_run(run)["greedy_80_actions"] == 1000


def test_a_benchmark_compares_training_grasp_success_on_the_highest_level_both_reach(tmp_path):
    # ours: 100 lone-target episodes, then clutter whose grasps climb from 50% to 100%; vpg: 0% to 100%
    write_run(tmp_path / "ycb" / "ours", [(1, 1, True)] * 100 + [(2, 2, i % 2 == 0) for i in range(200)] + [(2, 2, True)] * 300)
    write_run(tmp_path / "ycb" / "vpg", [(2, 1, False)] * 200 + [(2, 1, True)] * 400)
    rows = {v: summarise_run(tmp_path / "ycb" / v) for v in ("ours", "vpg")}
    assert rows["ours"]["grasp_ladder"]["first_window"] == 0.5  # phase 1's grasps do not count
    (tmp_path / "ycb" / "results.json").write_text(json.dumps({"episodes": 1, "seed": 0, "variants": rows}))
    results = collect(tmp_path)
    r = results["sets"]["ycb"]["sample_efficiency"]["vpg"]
    assert r["level"] == 0.9 and r["other_actions"] == 380  # vpg's 380th grasp is its 380th action
    # ours' window first holds 180 held grasps at its 360th clutter grasp (100 + 360 / 2 of them)
    assert r["ours_actions"] == 100 + 2 * 360 and r["ratio"] == r["ours_actions"] / 380
    assert f"| ycb | vpg | 90% | {r['ours_actions']} | 380 |" in (tmp_path / "results.md").read_text()
    # a VPG that never holds the target shares no level: the table says how high each got
    (tmp_path / "ycb" / "vpg").rename(tmp_path / "ycb" / "vpg-learnt")
    write_run(tmp_path / "ycb" / "vpg", [(2, 1, False)] * 600)
    rows["vpg"] = summarise_run(tmp_path / "ycb" / "vpg")
    (tmp_path / "ycb" / "results.json").write_text(json.dumps({"episodes": 1, "seed": 0, "variants": rows}))
    assert collect(tmp_path)["sets"]["ycb"]["sample_efficiency"]["vpg"] is None
    assert "| ycb | vpg | no shared level (ours 90%, vpg none) |" in (tmp_path / "results.md").read_text()


def test_collect_builds_one_table_from_every_set(tmp_path):
    for name in ("suspension", "ycb"):
        run = tmp_path / name / "vpg"
        write_run(run, [(2, 3, False)] * 5)
        (tmp_path / name / "results.json").write_text(json.dumps(
            {"version": "x", "steps": 15, "episodes": 1, "seed": 0, "variants": {"vpg": summarise_run(run)}}))
    results = collect(tmp_path)
    assert set(results["sets"]) == {"suspension", "ycb"}
    table = (tmp_path / "results.md").read_text()
    assert "| suspension | vpg | 15 | 100.0%" in table and "| ycb | vpg |" in table


def test_a_benchmark_run_draws_its_greedy_curve_on_its_own_seeds(tmp_path):
    from stablegrasp.config import load_config
    from stablegrasp.evaluation.benchmark import run_benchmark
    from stablegrasp.evaluation.evaluate import CURVE_SEED_BASE
    from stablegrasp.method import Method
    from test_env import make_env

    cfg = load_config("suspension").replace(**{"learning.checkpoint_every": 4, "learning.replay_capacity": 64})
    results = run_benchmark([cfg], [Method.from_variant("vpg")], tmp_path, steps=4, episodes=2, progress=False,
                            make_env=make_env, eval_every=2, eval_episodes=3)
    row = results["sets"]["suspension"]["variants"]["vpg"]
    assert [p["step"] for p in row["greedy_curve"]] == [2, 4] and row["converged"] is False
    assert all(p["episodes"] == 3 and p["seeds"] == f"{CURVE_SEED_BASE}..{CURVE_SEED_BASE + 2}" for p in row["greedy_curve"])
    assert results["sets"]["suspension"]["eval_every"] == 2
    assert (tmp_path / "suspension" / "greedy_curves.png").stat().st_size > 0
    assert (tmp_path / "suspension" / "greedy_grasp_curves.png").stat().st_size > 0
    assert (tmp_path / "suspension" / "training_grasp_curves.png").stat().st_size > 0



def test_a_benchmark_with_a_selection_evaluates_the_selected_policy(tmp_path):
    from stablegrasp.config import load_config
    from stablegrasp.evaluation.benchmark import run_benchmark
    from stablegrasp.evaluation.evaluate import SELECTION_SEED_BASE
    from stablegrasp.method import Method
    from test_env import make_env

    cfg = load_config("suspension").replace(**{"learning.checkpoint_every": 4, "learning.replay_capacity": 64})
    run_benchmark([cfg], [Method.from_variant("vpg")], tmp_path, steps=4, episodes=2, progress=False,
                  make_env=make_env, eval_every=2, eval_episodes=3, select_episodes=2, select_top=2)
    run = tmp_path / "suspension" / "vpg"
    chosen = json.loads((run / "selection.json").read_text())
    assert [p["step"] for p in chosen["candidates"]] == [2, 4] and chosen["selected_step"] in (2, 4)
    assert all(p["seeds"] == f"{SELECTION_SEED_BASE}..{SELECTION_SEED_BASE + 1}" for p in chosen["candidates"])
    evaluation = json.loads((run / "evaluation.json").read_text())
    assert evaluation["settings"]["policy"] == str(run / "selected_weights.pt")

def test_quick_runs_every_stage_on_budgets_of_minutes(tmp_path, monkeypatch):
    from stablegrasp.cli.main import main
    from stablegrasp.evaluation import benchmark

    calls = []
    monkeypatch.setattr(benchmark, "run_benchmark", lambda *a, **kw: calls.append(kw))
    (tmp_path / "bench").mkdir()
    (tmp_path / "bench" / "results.md").write_text("table\n")
    assert main(["benchmark", "--quick", "--out", str(tmp_path / "bench"), "--objects", "teeth", "--variants", "vpg",
                 "--workers", "0", "--steps", "5000"]) == 0
    kw = calls[0]
    assert (kw["steps"], kw["episodes"], kw["eval_every"], kw["eval_episodes"]) == (40, 4, 20, 4)


def test_xu_cases_get_their_own_section_of_the_table(tmp_path):
    from stablegrasp.evaluation.metrics import rate

    run = tmp_path / "blocks" / "ours"
    write_run(run, [(2, 3, True)] * 5)
    case = {"episodes": 30, "target_success_rate": rate(29, 30), "grasp_success_rate": rate(27, 40),
            "mean_actions": 2.5, "push_ratio": 0.2}
    (run / "xu_cases.json").write_text(json.dumps(
        {**case, "settings": {"trials": 30}, "per_case": {"xu2021-case-00.txt": case, "test-10-obj-01.txt": case}}))
    (tmp_path / "blocks" / "results.json").write_text(json.dumps(
        {"version": "x", "steps": 15, "episodes": 1, "seed": 0, "variants": {"ours": summarise_run(run)}}))
    collect(tmp_path)
    table = (tmp_path / "results.md").read_text()
    assert "| blocks | ours | 30 | 96.7% [83-99] | 67.5% [52-80] | 2.50 | 97% / 68% | 97% / 68% |" in table
    assert "xu2021-case-00: completion / grasp" in table


def test_publishing_rebuilds_rows_made_by_an_older_version(tmp_path):
    run = tmp_path / "ycb" / "ours"
    write_run(run, [(2, 3, True)] * 5)
    old_row = {k: v for k, v in summarise_run(run).items() if k != "greedy_80_actions"}  # a 0.5.0 row
    (tmp_path / "ycb" / "results.json").write_text(json.dumps(
        {"version": "0.5.0", "steps": 15, "episodes": 1, "seed": 0, "variants": {"ours": old_row}}))
    assert "greedy_80_actions" not in collect(tmp_path)["sets"]["ycb"]["variants"]["ours"]
    assert not (tmp_path / "ycb" / "learning_curves.png").exists()
    results = collect(tmp_path, resummarise=True)
    assert "greedy_80_actions" in results["sets"]["ycb"]["variants"]["ours"]
    assert (tmp_path / "ycb" / "learning_curves.png").stat().st_size > 0  # the set's figures redrawn too
    assert "greedy_80_actions" in json.loads((tmp_path / "ycb" / "results.json").read_text())["variants"]["ours"]
    assert (tmp_path / "results.md").read_text().startswith("Benchmark (run by stablegrasp 0.5.0)")
