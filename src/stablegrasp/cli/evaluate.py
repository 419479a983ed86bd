"""`stablegrasp evaluate`: greedy episodes of a trained policy; the metrics of :mod:`stablegrasp.evaluation.metrics` as JSON.

    stablegrasp evaluate --objects SET --policy {pretrained,RUN_DIR,FILE} [--method {ours,vpg}]
                         [--episodes N] [--seed S] [--depth-noise l515] [--entropy-threshold NATS]
                         [--cases FILE ... --mesh-dir DIR --goals FILE] [--json FILE]

Seeded scenes use seeds S..S+N-1 (default 0..N-1), disjoint from training seeds. ``--cases`` runs
VPG's test-case files instead (blocks), each once, with its goal object from ``--goals`` as target.
``--entropy-threshold`` runs the weights with another gate threshold than the one they carry (the
gate is a rule, not learnt); study it on development seeds (``--seed 800000``), never on the
evaluation seeds a result is reported on.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stablegrasp.errors import UserError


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
    p.add_argument("--cases", type=Path, nargs="+", help="VPG test-case files (blocks)")
    p.add_argument("--mesh-dir", type=Path, help="folder of the case files' meshes (default: the shipped VPG blocks)")
    p.add_argument("--goals", type=Path, help="goals.json naming each case's target (default: the shipped one)")
    p.add_argument("--json", type=Path, help="write the metrics here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from stablegrasp.config import load_config
    from stablegrasp.evaluation.evaluate import evaluate, evaluation_seeds, make_eval_env, report, seeded_jobs
    from stablegrasp.policy.agent import Agent, resolve_policy
    from stablegrasp.storage import write_json

    if args.episodes <= 0:
        raise UserError(f"--episodes must be > 0, not {args.episodes}")
    cfg = load_config(args.objects)
    torch.set_num_threads(2)
    weights = resolve_policy(args.policy, cfg.name, args.method)
    agent = Agent.load(weights, cfg)
    if args.entropy_threshold is not None:
        if not agent.rule.entropy_gate:
            raise UserError(f"--entropy-threshold: {weights} chooses its primitive without the entropy gate")
        if not 0 <= args.entropy_threshold < float("inf"):
            raise UserError(f"--entropy-threshold must be a finite number >= 0, not {args.entropy_threshold}")
        agent.set_threshold(args.entropy_threshold)
    env = make_eval_env(cfg, agent, args.depth_noise)
    if args.cases:
        jobs = list(case_jobs(args.cases, args.mesh_dir, args.goals))
        records = evaluate(env, agent, jobs, total=len(jobs), progress=not args.quiet)
        where = {"cases": [str(c) for c in args.cases]}
    else:
        try:
            seeds = evaluation_seeds(args.seed, args.episodes)
        except ValueError as exc:
            raise UserError(str(exc)) from None
        records = evaluate(env, agent, seeded_jobs(seeds), total=len(seeds), progress=not args.quiet)
        where = {"seeds": [seeds[0], seeds[-1]]}
    result = report(cfg, agent, records, policy=str(weights), depth_noise=args.depth_noise,
                    entropy_threshold_override=args.entropy_threshold, **where)
    print_summary(result)
    if args.json:
        write_json(args.json, result)
    return 0


def case_jobs(cases: list[Path], mesh_dir: Path | None, goals: Path | None):
    from stablegrasp.evaluation.evaluate import shipped_vpg_assets
    from stablegrasp.world.scenes import DEFAULT_MESH_DIR, load_vpg_case

    goals = goals or shipped_vpg_assets() / "goals.json"
    for i, case in enumerate(cases):
        if not case.is_file():
            raise UserError(f"case file not found: {case}")
        yield i, load_vpg_case(case, mesh_dir or DEFAULT_MESH_DIR, goals)


def print_summary(result: dict) -> None:
    t, g = result["target_success_rate"], result["grasp_success_rate"]

    def pct(r):
        return "n/a" if r["value"] is None else f"{100 * r['value']:.1f}% [{100 * r['ci95'][0]:.1f}, {100 * r['ci95'][1]:.1f}]"

    print(
        f"{result['object_set']}/{result['method']}: target success {pct(t)} over {result['episodes']} episodes; "
        f"grasp success {pct(g)} of {g['n']} grasps; mean actions {result['mean_actions']}; "
        f"push ratio {result['push_ratio']}; grasp outcomes {result['grasp_outcomes']}"
    )
