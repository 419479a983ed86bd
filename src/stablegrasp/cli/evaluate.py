"""`stablegrasp evaluate`: greedy episodes of a trained policy; the metrics of :mod:`stablegrasp.evaluation.metrics` as JSON.

    stablegrasp evaluate --objects SET --policy {pretrained,RUN_DIR,FILE} [--method {ours,vpg}]
                         [--episodes N] [--seed S] [--depth-noise l515] [--entropy-threshold NATS]
                         [--action-prior {on,off}] [--finger-check {on,off}] [--cases FILE ... --mesh-dir DIR --goals FILE | --xu-cases] [--trials T]
                         [--json FILE]
                         [--workers N [--ray-address HOST:PORT]]

Seeded scenes use seeds S..S+N-1 (default 0..N-1), disjoint from training seeds. ``--cases`` runs
VPG's test-case files instead (blocks), each once, with its goal object from ``--goals`` as target;
``--xu-cases`` runs the ten of Xu et al.'s Table I (2021), which the package ships. ``--trials T``
runs each case T times, each trial with the arrangement moved by up to 5 mm and turned by up to 5
degrees (:func:`stablegrasp.world.scenes.perturb_case`), and the JSON holds each case's completion
(target success), goal grasp success and motions (mean actions of completed trials) under ``per_case``.
``--entropy-threshold`` runs the weights with another gate threshold than the one they carry (the
gate is a rule, not learnt); study it on development seeds (``--seed 800000``), never on the
evaluation seeds a result is reported on. ``--action-prior on|off`` selects with ours' action prior
switched on or off whatever the weights trained with, which parts the prior's effect on selection
from its effect on what the networks learnt (ours' weights only). ``--finger-check on|off`` gates with
or without the check that the open fingers can reach the target (``entropy.finger_check``), whatever
the weights trained with (weights with the gate only).

``--workers N`` splits the episodes (seeds or cases) across N Ray actors of one CPU each, each with
its own env and CPU copy of the policy; the JSON is the serial run's (``--workers 0``, the default,
runs them in this process). Ray starts inside the command with N CPUs, or ``--ray-address`` joins a
running cluster (:mod:`stablegrasp.cluster`; the weights must be readable at the same path on every
node). See :mod:`stablegrasp.evaluation.evaluate`.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from stablegrasp.errors import UserError

if TYPE_CHECKING:  # torch and the simulator load only when a command runs
    from stablegrasp.evaluation.evaluate import EvalSetup, Job
    from stablegrasp.evaluation.metrics import EpisodeRecord
    from stablegrasp.policy.agent import Agent


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="evaluate a policy over seeded scenes or VPG test cases")
    p.add_argument("--objects", required=True, help="object set name or settings YAML")
    p.add_argument("--policy", required=True, help="pretrained, a run directory or a weights file")
    p.add_argument("--method", choices=("ours", "vpg"), default="ours", help="which pretrained weights (default ours)")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=0, help="first evaluation scene seed")
    p.add_argument("--depth-noise", choices=("l515", "d435"), default=None, help="simulate wrist camera noise")
    p.add_argument("--entropy-threshold", type=float, metavar="NATS",
                   help="gate threshold instead of the weights' own (methods with the gate only)")
    p.add_argument("--action-prior", choices=("on", "off"),
                   help="select with the action prior on or off instead of as trained (ours' weights only)")
    p.add_argument("--finger-check", choices=("on", "off"),
                   help="gate with the finger check on or off instead of as trained (weights with the gate only)")
    p.add_argument("--cases", type=Path, nargs="+", help="VPG test-case files (blocks)")
    p.add_argument("--mesh-dir", type=Path, help="folder of the case files' meshes (default: the shipped VPG blocks)")
    p.add_argument("--goals", type=Path, help="goals.json naming each case's target (default: the shipped one)")
    p.add_argument("--xu-cases", action="store_true", help="the ten challenging cases of Xu et al. 2021 (blocks)")
    p.add_argument("--trials", type=int, default=1, metavar="T",
                   help="trials a case, each perturbed by a few mm and degrees (default 1: as laid out)")
    p.add_argument("--json", type=Path, help="write the metrics here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--workers", type=int, default=0, metavar="N",
                   help="run the episodes on N Ray workers, one CPU each (default 0: in this process)")
    p.add_argument("--ray-address", metavar="HOST:PORT", help="join this Ray cluster (with --workers)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from stablegrasp.config import load_config
    from stablegrasp.cli.checks import check_range
    from stablegrasp.evaluation.evaluate import (
        CASE_TRIAL_SEEDS, EvalSetup, case_jobs, evaluation_seeds, load_agent, report, seeded_jobs, xu_case_files,
    )
    from stablegrasp.cluster import check_workers
    from stablegrasp.policy.agent import resolve_policy
    from stablegrasp.storage import check_output, write_json

    if args.episodes <= 0:
        raise UserError(f"--episodes must be > 0, not {args.episodes}")
    if not args.cases and (args.mesh_dir or args.goals):
        raise UserError("--mesh-dir and --goals go with --cases")
    if args.xu_cases and args.cases:
        raise UserError("--xu-cases runs the shipped cases: give it or --cases, not both")
    if args.trials != 1 and not (args.cases or args.xu_cases):
        raise UserError("--trials goes with --cases or --xu-cases")
    check_range("--trials", args.trials, 1, CASE_TRIAL_SEEDS)
    check_output(args.json, "--json")
    check_workers(args.workers, args.ray_address)
    cfg = load_config(args.objects, args.set)
    if (args.cases or args.xu_cases) and cfg.name != "blocks":
        raise UserError(f"VPG's test cases hold blocks: use --objects blocks, not {args.objects}")
    torch.set_num_threads(2)
    weights = resolve_policy(args.policy, cfg.name, args.method)
    # Absolute: a Ray worker may run in another directory.
    prior, fingers = (None if v is None else v == "on" for v in (args.action_prior, args.finger_check))
    setup = EvalSetup(cfg, weights.resolve(), args.entropy_threshold, args.depth_noise, action_prior=prior,
                      finger_check=fingers)
    # refuses a bad threshold, prior or finger check before any work
    agent = load_agent(setup.weights, cfg, args.entropy_threshold, prior, fingers)
    cases = xu_case_files() if args.xu_cases else args.cases
    if cases:
        jobs = case_jobs(cases, args.mesh_dir, args.goals, args.trials)
        where: dict[str, Any] = {"cases": [str(c) for c in cases], "trials": args.trials}
    else:
        try:
            seeds = evaluation_seeds(args.seed, args.episodes)
        except ValueError as exc:
            raise UserError(str(exc)) from None
        jobs = list(seeded_jobs(seeds))
        where = {"seeds": [seeds[0], seeds[-1]]}
    records = run_jobs(setup, agent, jobs, args.workers, args.ray_address, progress=not args.quiet)
    result = report(cfg, agent, records, case_jobs_run=jobs if cases else None, policy=str(weights),
                    depth_noise=args.depth_noise, entropy_threshold_override=args.entropy_threshold,
                    action_prior_override=args.action_prior, finger_check_override=args.finger_check, **where)
    if cases:
        print(case_table(result["per_case"]))
    print_summary(result)
    if args.json:
        write_json(args.json, result)
    return 0


def run_jobs(setup: EvalSetup, agent: Agent, jobs: list[Job], workers: int, address: str | None, *,
             progress: bool) -> list[EpisodeRecord]:
    """The episodes' records in job order: in this process (workers 0), or on Ray workers."""
    from stablegrasp.evaluation.evaluate import evaluate, evaluate_parallel, make_eval_env
    from stablegrasp.cluster import ray_session

    if workers == 0:
        env = make_eval_env(setup.cfg, agent, setup.depth_noise)
        return evaluate(env, agent, jobs, total=len(jobs), progress=progress)
    with ray_session(address, num_cpus=workers):
        return evaluate_parallel(setup, jobs, workers=workers, progress=progress)


def case_table(cases: dict[str, dict]) -> str:
    """Completion, goal grasp success and motions per case, as Xu et al.'s Table I gives them."""
    def pct(r: dict) -> str:
        return "n/a" if r["value"] is None else f"{100 * r['value']:.1f}%"

    lines = ["| case | trials | completion | goal grasp success | motions |", "| --- | --- | --- | --- | --- |"]
    for name, m in cases.items():
        motions = "n/a" if m["mean_actions"] is None else f"{m['mean_actions']:.2f}"
        lines.append(f"| {Path(name).stem} | {m['episodes']} | {pct(m['target_success_rate'])} "
                     f"| {pct(m['grasp_success_rate'])} | {motions} |")
    return "\n".join(lines)


def print_summary(result: dict) -> None:
    t, g = result["target_success_rate"], result["grasp_success_rate"]

    def pct(r):
        return "n/a" if r["value"] is None else f"{100 * r['value']:.1f}% [{100 * r['ci95'][0]:.1f}, {100 * r['ci95'][1]:.1f}]"

    print(
        f"{result['object_set']}/{result['method']}: target success {pct(t)} over {result['episodes']} episodes; "
        f"grasp success {pct(g)} of {g['n']} grasps; mean actions {result['mean_actions']}; "
        f"push ratio {result['push_ratio']}; grasp outcomes {result['grasp_outcomes']}"
        + (f"; {n} of the episodes ended with the target out of the cell's reach" if (n := result["episodes_out_of_reach"]) else "")
    )
