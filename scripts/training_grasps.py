"""What a run's greedy grasps did in training, and its greedy curve against the grasps it had made.

    .venv/bin/python scripts/training_grasps.py RUN_DIR [RUN_DIR ...] [--after STEP] [--json FILE]

RUN_DIR is a trainer's run directory or a published one (``actions.jsonl`` or ``actions.jsonl.gz``,
``greedy_curve.json``). For the greedy grasps (not ε-explored) after training action ``--after``,
the outcomes split by what came just before in the episode: a push, or nothing (the episode's first
action, or a grasp). Then each greedy-curve point with the number of grasps the run had made by
then, so that two methods can be compared at the same amount of grasp experience, not the same
number of actions (one that pushes half the time grasps half as often).
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

from stablegrasp.learning.outcomes import outcome_of, read_log, run_log


def summarise(run: Path, after: int) -> dict:
    log = run_log(run)
    if log is None:
        raise SystemExit(f"{run}: no actions.jsonl or actions.jsonl.gz")
    lines = read_log(log)
    split: dict[str, Counter] = {"after_a_push": Counter(), "first_or_after_a_grasp": Counter()}
    for prev, line in zip(lines[:-1], lines[1:]):
        if line["step"] <= after or line["primitive"] != "grasp" or line["explored"]:
            continue
        pushed = prev["episode"] == line["episode"] and prev["primitive"] == "push"
        split["after_a_push" if pushed else "first_or_after_a_grasp"][outcome_of(line)] += 1
    grasps_by_step, made = {}, 0
    for line in lines:
        made += line["primitive"] == "grasp"
        grasps_by_step[line["step"]] = made
    curve_file = run / "greedy_curve.json"
    points = json.loads(curve_file.read_text())["points"] if curve_file.is_file() else []
    return {
        "run": str(run),
        "greedy_grasps_after": after,
        "outcomes": {k: {"grasps": sum(c.values()), **{o: n / sum(c.values()) for o, n in c.most_common()}}
                     for k, c in split.items() if c},
        "curve_by_grasps": [{"step": p["step"], "grasps_made": grasps_by_step.get(p["step"], made),
                             "greedy_grasp_success": p["grasp_success"]} for p in points],
    }


def percent(rate: float | None) -> str:
    return "n/a" if rate is None else f"{100 * rate:.0f}%"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--after", type=int, default=2500, help="greedy grasps after this training action (default 2500)")
    p.add_argument("--json", type=Path)
    args = p.parse_args()
    results = [summarise(run, args.after) for run in args.runs]
    for r in results:
        print(r["run"])
        for k, o in r["outcomes"].items():
            print(f"  {k}: {o['grasps']} greedy grasps, " + ", ".join(f"{n} {100 * v:.0f}%" for n, v in o.items() if n != "grasps"))
        print("  curve: " + "  ".join(f"{p['step']}: {p['grasps_made']} grasps, {percent(p['greedy_grasp_success'])}"
                                      for p in r["curve_by_grasps"]))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
