"""Two benchmarks side by side, per set and variant: what one setting changed (e.g. the replay ratio).

    .venv/bin/python scripts/compare_benchmarks.py benchmarks/v0.5.2 benchmarks/v0.5.2-replay4 \
        --labels "replay 1" "replay 4" [--json FILE]

Reads each benchmark's ``results.json`` (as ``stablegrasp benchmark`` and ``scripts/publish_benchmark.sh``
write it) and prints a markdown table of the runs both hold: training actions to convergence, target
and grasp success of the 200-episode evaluation with their 95% intervals, and seconds per training
action. A pair whose intervals do not overlap is marked; overlapping intervals are no evidence of a
difference either way. A folder without ``results.json`` is read as ``stablegrasp evaluate --json``
files (the same weights evaluated again, e.g. ``benchmarks/v0.6.1-reevaluation/``): each is a run
named by its set and method, ``(Xu)`` added for Xu's cases, with no training columns.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from stablegrasp.storage import write_json


def runs(folder: Path) -> dict[tuple[str, str], dict[str, Any]]:
    """(set, variant) -> the run's summary, for every evaluated run of the benchmark in ``folder``."""
    if not (folder / "results.json").is_file():
        return evaluations(folder)
    doc = json.loads((folder / "results.json").read_text())
    return {(name, variant): run for name, bench in doc["sets"].items()
            for variant, run in bench["variants"].items() if run.get("evaluation")}


def evaluations(folder: Path) -> dict[tuple[str, str], dict[str, Any]]:
    """The same for a folder of evaluation JSON files, as runs without training figures."""
    found = {}
    for path in sorted(folder.glob("*.json")):
        doc = json.loads(path.read_text())
        if "object_set" in doc and "target_success_rate" in doc:
            variant = doc["method"] + (" (Xu)" if "per_case" in doc else "")
            found[(doc["object_set"], variant)] = {"evaluation": doc, "training_actions": None,
                                                   "training_seconds_per_step": None}
    return found


def _rate(run: dict[str, Any], key: str) -> dict[str, Any]:
    r = run["evaluation"][key]
    return {"value": r["value"], "ci95": r["ci95"]}


def compare(a: dict, b: dict) -> list[dict[str, Any]]:
    rows = []
    for key in sorted(set(a) & set(b)):
        row: dict[str, Any] = {"set": key[0], "variant": key[1]}
        for side, run in (("a", a[key]), ("b", b[key])):
            row[side] = {"training_actions": run["training_actions"], "seconds_per_action": run["training_seconds_per_step"],
                         "target_success": _rate(run, "target_success_rate"),
                         "grasp_success": _rate(run, "grasp_success_rate")}
        for metric in ("target_success", "grasp_success"):
            lo_a, hi_a = row["a"][metric]["ci95"]
            lo_b, hi_b = row["b"][metric]["ci95"]
            row[f"{metric}_apart"] = hi_a < lo_b or hi_b < lo_a
        rows.append(row)
    return rows


def _cell(rate: dict[str, Any], apart: bool) -> str:
    lo, hi = rate["ci95"]
    text = f"{100 * rate['value']:.1f}% [{100 * lo:.0f}-{100 * hi:.0f}]"
    return f"**{text}**" if apart else text


def _pair(a: float | None, b: float | None, spec: str) -> str:
    return " / ".join("-" if v is None else format(v, spec) for v in (a, b))


def table(rows: list[dict[str, Any]], labels: tuple[str, str]) -> str:
    a, b = labels
    lines = [f"| set | variant | actions ({a} / {b}) | target success, {a} | {b} | grasp success, {a} | {b} "
             f"| s per action ({a} / {b}) |", "| --- " * 8 + "|"]
    for r in rows:
        lines.append(
            f"| {r['set']} | {r['variant']} | {_pair(r['a']['training_actions'], r['b']['training_actions'], 'd')} "
            f"| {_cell(r['a']['target_success'], r['target_success_apart'])} "
            f"| {_cell(r['b']['target_success'], r['target_success_apart'])} "
            f"| {_cell(r['a']['grasp_success'], r['grasp_success_apart'])} "
            f"| {_cell(r['b']['grasp_success'], r['grasp_success_apart'])} "
            f"| {_pair(r['a']['seconds_per_action'], r['b']['seconds_per_action'], '.2f')} |")
    return "\n".join(lines) + "\n\nBold: the two intervals do not overlap."


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    parser.add_argument("--labels", nargs=2, default=("a", "b"))
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    rows = compare(runs(args.a), runs(args.b))
    print(table(rows, tuple(args.labels)))
    if args.json:
        write_json(args.json, {"a": str(args.a), "b": str(args.b), "labels": list(args.labels), "rows": rows})


if __name__ == "__main__":
    main()
