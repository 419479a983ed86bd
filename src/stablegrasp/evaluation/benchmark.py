"""Train and evaluate several methods on several object sets in one harness; tables and plots.

    stablegrasp benchmark --out DIR [--objects SET ...] [--variants V ...] [--steps N] [--episodes N]
                          [--workers N] [--ray-address HOST:PORT]

A benchmark directory holds one run directory per (set, variant), each trained with the same action
budget (a cap, with ``--until-converged``) and seed and evaluated greedily on the same evaluation seeds (disjoint from training seeds).
A variant is a :class:`~stablegrasp.method.Method`, named by :attr:`~stablegrasp.method.Method.variant`
(:data:`stablegrasp.method.VARIANTS`):

    DIR/<set>/<variant>/          the trainer's run directory (checkpoint, weights, actions.jsonl, curves)
    DIR/<set>/<variant>/evaluation.json
    DIR/blocks/<variant>/xu_cases.json  with --case-trials T: Xu et al.'s ten cases, T perturbed trials each
    DIR/<set>/learning_curves.png  rolling target success of every variant against training actions
    DIR/<set>/greedy_curves.png    with --eval-every: greedy target success of every variant, 95% bands (Fig. 6)
    DIR/<set>/greedy_grasp_curves.png  the same for grasp success
    DIR/<set>/training_grasp_curves.png  rolling training grasp success in clutter of every variant
    DIR/<set>/results.json         that set's variants
    DIR/results.json, DIR/results.md   every set, rebuilt after each set

Every piece that exists is reused, so a killed benchmark continues where it stopped: an unfinished
run resumes from its checkpoint, a finished evaluation is not redone.

Each (set, variant) is one job, :func:`run_variant`: train, then evaluate in the same process. With
``workers`` 0 the jobs run one after another in this process; with N, as Ray tasks of one CPU each,
N at a time (about 20 minutes each for 3000 actions), in any order. This process alone writes the
tables, as each job finishes, so jobs never race on a file. A job whose worker died is redone once
(:func:`stablegrasp.fanout.fan_out`) and so resumes from its last checkpoint. On a cluster, DIR must
be on a filesystem every node shares (local Ray workers run in this process's directory).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from functools import partial
from pathlib import Path
from typing import Any

from stablegrasp import __version__
from stablegrasp.config import ObjectSetConfig
from stablegrasp.errors import UserError
from stablegrasp.evaluation.evaluate import (
    EnvFactory,
    CASE_KEYS,
    EvalSetup,
    case_jobs,
    evaluate,
    evaluation_seeds,
    report,
    seeded_jobs,
    training_evaluators,
    xu_case_files,
)
from stablegrasp.evaluation.metrics import GRASP_LEVELS, ladder_ratio, level_ladder, sample_efficiency
from stablegrasp.learning.settings import TrainSettings
from stablegrasp.learning.trainer import SELECTED_WEIGHTS, Trainer
from stablegrasp.method import VARIANTS, Method
from stablegrasp.storage import write_json
from stablegrasp.world.env import GRASP_OUTCOMES


def train_variant(cfg: ObjectSetConfig, variant: Method, steps: int, seed: int, run_dir: Path, progress: bool,
                  make_env: EnvFactory | None = None, *, eval_every: int = 0, eval_episodes: int = 50,
                  until_converged: bool = False, min_steps: int = 0, select_episodes: int = 0,
                  select_top: int = 3) -> bool:
    """Train (or resume) one variant's run to ``steps`` actions (or to convergence of its greedy curve,
    :mod:`stablegrasp.learning.trainer`), and choose among its best points with ``select_episodes``;
    False when it had finished already."""
    settings = TrainSettings(
        method=variant,
        steps=steps,
        seed=seed,
        eval_every=eval_every,
        eval_episodes=eval_episodes,
        until_converged=until_converged,
        min_steps=min_steps,
        select_episodes=select_episodes,
        select_top=select_top,
    )
    run_dir.mkdir(parents=True, exist_ok=True)
    greedy_eval, select_eval = training_evaluators(cfg, settings, make_env)
    trainer = Trainer(cfg, settings, run_dir, make_env=make_env, greedy_eval=greedy_eval, select_eval=select_eval)
    if (run_dir / "checkpoint.pt").is_file():
        trainer.restore()
    else:  # killed before its first checkpoint: start afresh, not after the dead run's log lines
        (run_dir / "actions.jsonl").unlink(missing_ok=True)
    if (trainer.progress.step >= steps or trainer.converged()) and not trainer.selection_pending():
        return False
    trainer.run(progress=progress)
    return True


def run_variant(cfg: ObjectSetConfig, variant: Method, out: Path, *, steps: int, episodes: int, seed: int,
                progress: bool, make_env: EnvFactory | None = None, case_trials: int = 0,
                **curve: Any) -> dict[str, Any]:
    """One job: train (or resume) a variant's run, evaluate it unless its evaluation is current (and,
    for blocks with ``case_trials``, on Xu et al.'s cases); its row of the table (:func:`summarise_run`).
    ``make_env(cfg, reward)``: tests' env over a fake cell; ``curve``: the greedy curve's settings
    (``eval_every``, ``eval_episodes``, ``until_converged``, ``min_steps``) and the selection's
    (``select_episodes``, ``select_top``: then the selected policy is the one evaluated)."""
    run_dir = out / cfg.name / variant.variant
    print(f"== {cfg.name} / {variant.variant}: training to {steps} actions in {run_dir}", flush=True)
    trained = train_variant(cfg, variant, steps, seed, run_dir, progress, make_env, **curve)
    policy = run_dir / (SELECTED_WEIGHTS if curve.get("select_episodes") else "weights.pt")
    eval_path = run_dir / "evaluation.json"
    if trained or not eval_path.is_file():  # new weights: the old evaluation is stale
        print(f"== {cfg.name} / {variant.variant}: evaluating {episodes} episodes of {policy.name}", flush=True)
        env, agent = EvalSetup(cfg, policy, make_env=make_env).build()
        seeds = evaluation_seeds(0, episodes)
        records = evaluate(env, agent, seeded_jobs(seeds), total=episodes, progress=progress)
        write_json(eval_path, report(cfg, agent, records, policy=str(policy), seeds=[seeds[0], seeds[-1]]))
    if cfg.name == "blocks" and case_trials:
        evaluate_cases(cfg, policy, case_trials, progress, make_env, stale=trained)
    return summarise_run(run_dir)


def evaluate_cases(cfg: ObjectSetConfig, policy: Path, trials: int, progress: bool,
                   make_env: EnvFactory | None = None, *, stale: bool = False) -> None:
    """DIR/blocks/<variant>/xu_cases.json: the greedy policy of a run's weights file ``policy`` on Xu
    et al.'s ten cases, ``trials`` perturbed trials each (:func:`~stablegrasp.evaluation.evaluate.case_jobs`),
    unless current."""
    run_dir = policy.parent
    path = run_dir / "xu_cases.json"
    if not stale and path.is_file() and json.loads(path.read_text())["settings"]["trials"] == trials:
        return
    cases = xu_case_files()
    print(f"== {cfg.name} / {run_dir.name}: Xu's {len(cases)} cases, {trials} trials each", flush=True)
    env, agent = EvalSetup(cfg, policy, make_env=make_env).build()
    jobs = case_jobs(cases, trials=trials)
    records = evaluate(env, agent, jobs, total=len(jobs), progress=progress)
    write_json(path, report(cfg, agent, records, case_jobs_run=jobs, policy=str(policy),
                            cases=[c.name for c in cases], trials=trials))


def _run_variant_task(*args: Any, **kwargs: Any) -> dict[str, Any]:
    """:func:`run_variant` in a Ray worker, on the one CPU Ray gives it."""
    import torch

    torch.set_num_threads(1)
    return run_variant(*args, **kwargs)


def run_benchmark(
    configs: list[ObjectSetConfig],
    variants: list[Method],
    out: Path,
    *,
    steps: int,
    episodes: int,
    seed: int = 0,
    progress: bool = True,
    workers: int = 0,
    make_env: EnvFactory | None = None,
    case_trials: int = 0,
    **curve: Any,
) -> dict[str, Any]:
    """Every (set, variant) job, then the tables; ``workers`` 0: in this process, one job after another;
    N: N Ray tasks at a time (Ray must be running: :func:`stablegrasp.cluster.ray_session`);
    ``curve``: the greedy curve's settings, as :func:`run_variant`."""
    header = {"version": __version__, "steps": steps, "episodes": episodes, "seed": seed, "case_trials": case_trials, **curve}
    tables = {cfg.name: _earlier_variants(out / cfg.name / "results.json", episodes, seed) for cfg in configs}
    jobs = [(cfg, variant) for cfg in configs for variant in variants]
    # Declared: mypy's own type of a partial with **curve would bind cfg and variant too.
    job: partial[dict[str, Any]] = partial(run_variant, out=out, steps=steps, episodes=episodes, seed=seed,
                                           make_env=make_env, case_trials=case_trials, **curve)
    finished: Iterator[tuple[int, dict[str, Any]]]
    if workers == 0:
        finished = ((i, job(cfg, variant, progress=progress)) for i, (cfg, variant) in enumerate(jobs))
    else:
        import ray

        from stablegrasp.fanout import fan_out

        # max_retries=0: fan_out redoes a job whose worker died, once, and says so.
        task = ray.remote(num_cpus=1, max_retries=0)(_run_variant_task)
        finished = fan_out(jobs, lambda j, _: task.remote(*j, **job.keywords, progress=False), slots=workers,
                           label=lambda j: f"{j[0].name} / {j[1].variant}")
    left = {name: len(variants) for name in tables}
    for index, row in finished:
        cfg, variant = jobs[index]
        rows = {**tables[cfg.name], variant.variant: row}
        tables[cfg.name] = {name: rows[name] for name in VARIANTS if name in rows}  # one order, whatever finished first
        write_json(out / cfg.name / "results.json", {**header, "variants": tables[cfg.name]})
        left[cfg.name] -= 1
        print(f"== {cfg.name} / {variant.variant}: done", flush=True)
        if not left[cfg.name]:
            _plot_set(cfg.name, out, [VARIANTS[name] for name in tables[cfg.name]])
            collect(out)
    return collect(out)


def _earlier_variants(set_file: Path, episodes: int, seed: int) -> dict[str, Any]:
    """The rows of variants run earlier (or by another command) on a set, which stay in its table."""
    if not set_file.is_file():
        return {}
    earlier = json.loads(set_file.read_text())
    if (earlier["episodes"], earlier["seed"]) != (episodes, seed):
        raise UserError(f"{set_file} holds a benchmark with other --episodes/--seed; choose another --out")
    return earlier["variants"]


def collect(out: Path, *, resummarise: bool = False) -> dict[str, Any]:
    """DIR/results.json and DIR/results.md from every set's DIR/<set>/results.json.

    ``resummarise``: first rebuild each set's rows from its run directories with this version's
    :func:`summarise_run`, and its plots (what ``scripts/publish_benchmark.sh`` does, so that a row has
    every column of today's table, and a set every figure, whichever version ran the benchmark). The
    table names the version(s) that ran.
    One benchmark command per object set may run at a time (each writes its sets' files).
    """
    results: dict[str, Any] = {"version": __version__, "sets": {}}
    for set_file in sorted(out.glob("*/results.json")):
        per_set = json.loads(set_file.read_text())
        if resummarise:
            per_set["variants"] = {name: summarise_run(set_file.parent / name) for name in per_set["variants"]
                                   if (set_file.parent / name / "evaluation.json").is_file()}
            write_json(set_file, per_set)
            _plot_set(set_file.parent.name, out, [VARIANTS[name] for name in per_set["variants"] if name in VARIANTS])
        per_set["sample_efficiency"] = _efficiency(per_set["variants"])
        results["sets"][set_file.parent.name] = per_set
    write_json(out / "results.json", results)
    _write_table(results, out / "results.md")
    return results


def _efficiency(rows: dict[str, Any]) -> dict[str, Any]:
    """Per variant beside ``ours``: :func:`~stablegrasp.evaluation.metrics.ladder_ratio` of their
    training grasp success (rows from before 0.8.8 have no ladder and are left out)."""
    if "grasp_ladder" not in rows.get("ours", {}):
        return {}
    return {name: ladder_ratio(rows["ours"]["grasp_ladder"], row["grasp_ladder"])
            for name, row in rows.items() if name != "ours" and "grasp_ladder" in row}


METRIC_KEYS = (
    "episodes",
    "target_success_rate",
    "grasp_success_rate",
    "mean_actions",
    "push_ratio",
    "in_hand_drift_mm",
    "in_hand_rotation_deg",
    "grasp_outcomes",
    "refusals",
    "refused_ahead",
    "episodes_out_of_reach",
)


def summarise_run(run_dir: Path) -> dict[str, Any]:
    """One variant's row, from its run directory's action log and evaluation.

    Sample efficiency counts clutter episodes and grasps only (phase 2 for ours, all of VPG's) against
    all training actions: phase 1's lone-target episodes are easy and would flatter ours, but the
    actions they cost are counted.
    """
    import numpy as np

    lines, episodes, grasps = _training_log(run_dir)
    clutter = [(step, held) for step, held, phase in episodes if phase == 2]
    evaluation = json.loads((run_dir / "evaluation.json").read_text())
    curve_file = run_dir / "greedy_curve.json"
    curve = json.loads(curve_file.read_text()) if curve_file.is_file() else None
    cases_file = run_dir / "xu_cases.json"
    cases = json.loads(cases_file.read_text()) if cases_file.is_file() else None
    return {
        "greedy_curve": None if curve is None else curve["points"],
        "converged": None if curve is None else curve["converged"],
        # evaluations before 0.2 lack the outcomes, before 0.8.17 the out-of-reach count
        "evaluation": {k: evaluation.get(k) for k in METRIC_KEYS},
        "training_actions": lines[-1]["step"] if lines else 0,
        "training_episodes": len(episodes),
        "phase2_start_step": min((x["step"] for x in lines if x["phase"] == 2), default=None),
        "training_seconds_per_step": float(np.median([sum(x["seconds"].values()) for x in lines])) if lines else None,
        "sample_efficiency_actions": sample_efficiency([h for _, h in clutter], [s for s, _ in clutter]),
        # the greedy curve's first point at 80% target success (its resolution is --eval-every)
        "greedy_80_actions": next((p["step"] for p in curve["points"] if p["target_success"] >= 0.8), None) if curve else None,
        # the paper's curve, rolling grasp success in clutter: it is not saturated where target success is
        "grasp_ladder": level_ladder([h for _, h in grasps], [s for s, _ in grasps]),
        "training_clutter_success_last200": float(np.mean([h for _, h in clutter[-200:]])) if clutter else None,
        "xu_cases": None if cases is None else {
            "trials": cases["settings"]["trials"], **{k: cases[k] for k in CASE_KEYS}, "per_case": cases["per_case"]},
    }


def _training_log(run_dir: Path) -> tuple[list[dict[str, Any]], list[tuple[int, bool, int]], list[tuple[int, bool]]]:
    """A run's action log: its lines, its episodes as (last action, target held, phase) in order, and
    its clutter grasps (phase 2) as (action, held the target)."""
    from stablegrasp.learning.outcomes import read_log

    lines = read_log(run_dir / "actions.jsonl")
    episodes: dict[int, tuple[int, bool, int]] = {}
    for line in lines:  # an episode ends at a held target or at the budget: its last action tells which
        episodes[line["episode"]] = (line["step"], bool(line["target_held"]), line["phase"])
    grasps = [(x["step"], bool(x["target_held"])) for x in lines if x.get("primitive") == "grasp" and x["phase"] == 2]
    return lines, sorted(episodes.values()), grasps


def _plot_set(name: str, out: Path, variants: list[Method]) -> None:
    """DIR/<set>/learning_curves.png (rolling training target success of every variant),
    training_grasp_curves.png (rolling training grasp success in clutter, which the sample-efficiency
    ladder reads) and, where the runs drew greedy curves, DIR/<set>/greedy_curves.png and
    greedy_grasp_curves.png (the paper's Fig. 6: greedy target and grasp success with 95% bands)."""
    from stablegrasp.learning.curves import WINDOW, rolling_rate, save_success_plot, success_axes

    logs = {v.variant: _training_log(out / name / v.variant) for v in variants
            if (out / name / v.variant / "actions.jsonl").is_file()}
    for file_name, ylabel, events in (
        ("learning_curves.png", f"target success (rolling {WINDOW} episodes)",
         lambda log: [(step, held) for step, held, _ in log[1]]),
        ("training_grasp_curves.png", f"grasp success in clutter (rolling {WINDOW} grasps)", lambda log: log[2]),
    ):
        fig, ax = success_axes()
        for label, log in logs.items():
            x, y = rolling_rate(events(log), WINDOW)
            ax.plot(x, y, label=label)
        save_success_plot(fig, ax, out / name / file_name, ylabel, f"{name}: learning curves")
    paths = {v.variant: out / name / v.variant / "greedy_curve.json" for v in variants}
    curves = {label: json.loads(path.read_text())["points"] for label, path in paths.items() if path.is_file()}
    if not curves:
        return
    for measure, file_name in (("target", "greedy_curves.png"), ("grasp", "greedy_grasp_curves.png")):
        fig, ax = success_axes()
        for label, points in curves.items():
            # a point with no grasp has no grasp success: a gap in the line
            shown = [p for p in points if p[f"{measure}_ci"] is not None]
            steps = [p["step"] for p in shown]
            ax.plot(steps, [p[f"{measure}_success"] for p in shown], marker="o", label=label)
            ax.fill_between(steps, [p[f"{measure}_ci"][0] for p in shown], [p[f"{measure}_ci"][1] for p in shown], alpha=0.2)
        save_success_plot(fig, ax, out / name / file_name, f"greedy {measure} success (95% interval)",
                          f"{name}: greedy evaluation during training")


def _write_table(results: dict[str, Any], path: Path) -> None:
    def pct(r: dict) -> str:
        if r["value"] is None:
            return "n/a"
        return f"{100 * r['value']:.1f}% [{100 * r['ci95'][0]:.0f}-{100 * r['ci95'][1]:.0f}]"

    def num(v: float | None, fmt: str = "{:.2f}") -> str:
        return "n/a" if v is None else fmt.format(v)

    def outcomes(counts: dict[str, int] | None) -> str:
        if counts is None:
            return "n/a"
        return " / ".join(str(counts.get(k, 0)) for k in GRASP_OUTCOMES)

    rows = [
        f"Benchmark (run by stablegrasp {', '.join(sorted({r.get('version', '?') for r in results['sets'].values()}))}): "
        "per set, every variant trained with the same seed and "
        "action budget (a cap where a run stops at the convergence of its greedy curve), evaluated greedily "
        "on the same scenes (seeds 0..episodes-1, disjoint from training).",
        "",
        "| set | method | training actions | target success [95% CI] | grasp success [95% CI] | episodes | mean actions "
        "| push ratio | drift mm | rotation deg | grasps: " + " / ".join(GRASP_OUTCOMES) + " "
        "| actions to 80% (rolling 200) | greedy curve at 80% | s/step |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, per_set in results["sets"].items():
        for variant, r in per_set["variants"].items():
            e = r["evaluation"]
            rows.append(
                f"| {name} | {variant} | {r['training_actions']} | {pct(e['target_success_rate'])} | "
                f"{pct(e['grasp_success_rate'])} | {e['episodes']} | {num(e['mean_actions'])} | {num(e['push_ratio'])} | "
                f"{num(e['in_hand_drift_mm'])} | {num(e['in_hand_rotation_deg'])} | {outcomes(e.get('grasp_outcomes'))} | "
                f"{num(r['sample_efficiency_actions'], '{:d}')} | {num(r.get('greedy_80_actions'), '{:d}')} | "
                f"{num(r['training_seconds_per_step'])} |"
            )
    rows += _efficiency_rows(results)
    rows += _case_rows(results, pct, num)
    path.write_text("\n".join(rows) + "\n")


def _efficiency_rows(results: dict[str, Any]) -> list[str]:
    """Sample efficiency by the training grasp success in clutter, each variant against ours."""
    def highest(ladder: dict[str, Any]) -> str:
        reached = [lv for lv, a in ladder["actions"].items() if a is not None]
        return f"{100 * float(max(reached, key=float)):.0f}%" if reached else "none"

    pairs = [(name, variant, r, per_set["variants"]) for name, per_set in results["sets"].items()
             for variant, r in per_set.get("sample_efficiency", {}).items()]
    if not pairs:
        return []
    levels = ", ".join(f"{100 * lv:.0f}" for lv in GRASP_LEVELS)
    rows = ["", "Sample efficiency: training actions until the rolling grasp success in clutter (200 grasps) first "
            f"reaches the highest level of {levels}% that both runs reach above their first full window "
            "(where there is none, the highest level each reached).", "",
            "| set | against | level | ours' actions | its actions | ratio (ours / it) |", "| --- " * 6 + "|"]
    for name, variant, r, rows_of_set in pairs:
        rows.append(f"| {name} | {variant} | no shared level (ours {highest(rows_of_set['ours']['grasp_ladder'])}, "
                    f"{variant} {highest(rows_of_set[variant]['grasp_ladder'])}) |  |  |  |" if r is None else
                    f"| {name} | {variant} | {100 * r['level']:.0f}% | {r['ours_actions']} | {r['other_actions']} "
                    f"| {r['ratio']:.2f} |")
    return rows


def _percent(r: dict) -> str:
    return "n/a" if r["value"] is None else f"{100 * r['value']:.0f}%"


def _case_rows(results: dict[str, Any], pct: Any, num: Any) -> list[str]:
    """The section of Xu et al.'s cases: overall and per case, for every variant that ran them."""
    runs = {(name, variant): r["xu_cases"] for name, per_set in results["sets"].items()
            for variant, r in per_set["variants"].items() if r.get("xu_cases")}
    if not runs:
        return []
    cases = list(next(iter(runs.values()))["per_case"])
    rows = ["", "Xu et al.'s ten challenging cases (blocks policy, never trained on them): completion (target "
            "success), goal grasp success and motions (mean actions of completed trials); each trial moves the "
            "arrangement up to 5 mm and turns it up to 5 degrees.", "",
            "| set | method | trials a case | completion | goal grasp success | motions | "
            + " | ".join(f"{Path(c).stem}: completion / grasp" for c in cases) + " |",
            "| --- " * (6 + len(cases)) + "|"]
    for (name, variant), x in runs.items():
        per = " | ".join(f"{_percent(m['target_success_rate'])} / {_percent(m['grasp_success_rate'])}"
                         for m in x["per_case"].values())
        rows.append(f"| {name} | {variant} | {x['trials']} | {pct(x['target_success_rate'])} | "
                    f"{pct(x['grasp_success_rate'])} | {num(x['mean_actions'])} | {per} |")
    return rows
