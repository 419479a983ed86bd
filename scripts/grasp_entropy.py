"""Does the gate's entropy tell a grasp that will hold from one that will not? (docs/diagnosis.md)

    .venv/bin/python scripts/grasp_entropy.py benchmarks/v0.5.0/teeth/ours/actions.jsonl.gz [...] [--bins 5]
        [--json FILE]

Reads training action logs (``actions.jsonl``, or gzipped), takes the executed grasps of phase 2 (in
clutter, each chosen because the entropy was below the gate's threshold) and splits them into
``--bins`` equal-count bins by the entropy of the state they were chosen in; for each bin it gives the
share that held the target, with its 95% interval. If lower entropy meant better grasps, a lower
threshold (more pushes first) would buy grasp success; a flat profile says it would not.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from stablegrasp.evaluation.metrics import rate
from stablegrasp.learning.outcomes import read_log


def profile(lines: list[dict], bins: int) -> list[dict]:
    """Held-the-target rate of phase-2 executed grasps, by equal-count bins of the state's entropy."""
    grasps = [x for x in lines if x["phase"] == 2 and x["primitive"] == "grasp" and x["refused"] is None]
    if len(grasps) < bins:
        return []
    entropy = np.array([x["entropy"] for x in grasps])
    held = np.array([x["grasp_outcome"] == "held_target" for x in grasps])
    order = np.argsort(entropy, kind="stable")
    return [{"entropy_nats": [float(entropy[part[0]]), float(entropy[part[-1]])],
             "held_target": rate(int(held[part].sum()), len(part))}
            for part in np.array_split(order, bins)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="+", type=Path, help="actions.jsonl or actions.jsonl.gz of training runs")
    parser.add_argument("--bins", type=int, default=5)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    results = {}
    for log in args.logs:
        rows = profile(read_log(log), args.bins)
        results[str(log)] = rows
        print(log)
        for r in rows:
            lo, hi = r["entropy_nats"]
            h = r["held_target"]
            print(f"  entropy {lo:.2f}-{hi:.2f} nats: held the target {h['successes']}/{h['n']} "
                  f"= {100 * h['value']:.0f}% [{100 * h['ci95'][0]:.0f}-{100 * h['ci95'][1]:.0f}]")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
