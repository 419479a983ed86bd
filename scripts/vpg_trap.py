"""Did a training run learn to hold the target, or stay in the corner trap? (docs/diagnosis.md)

    .venv/bin/python scripts/vpg_trap.py RUN_DIR [RUN_DIR ...] [--json FILE]

For each run directory (``settings.json`` and ``actions.jsonl``, or a published ``actions.jsonl.gz``)
it counts the actions, the targets held, the grasps and how many of them lay within 3 px of a
heightmap corner, and the targets held in the first and the last 100 actions. A trapped run holds
nothing and grasps at the corners; see docs/diagnosis.md, "the canvas edge" and "a second seed".
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from stablegrasp.learning.outcomes import heightmap_pixels, read_log, run_log

CORNER_PX = 3


def summary(run: Path) -> dict:
    settings = json.loads((run / "settings.json").read_text())
    n = heightmap_pixels(settings)
    log = run_log(run)
    if log is None:
        raise SystemExit(f"{run}: no actions.jsonl or actions.jsonl.gz")
    lines = read_log(log)
    grasps = [x for x in lines if x["primitive"] == "grasp"]
    corner = [x for x in grasps if min(x["pixel"][0], n - 1 - x["pixel"][0]) <= CORNER_PX
              and min(x["pixel"][1], n - 1 - x["pixel"][1]) <= CORNER_PX]
    return {"run": str(run), "method": settings["method"], "seed": settings["seed"], "actions": len(lines),
            "targets_held": sum(bool(x["target_held"]) for x in lines), "grasps": len(grasps),
            "corner_grasps": len(corner),
            "held_first_100": sum(bool(x["target_held"]) for x in lines[:100]),
            "held_last_100": sum(bool(x["target_held"]) for x in lines[-100:])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    rows = [summary(run) for run in args.runs]
    for r in rows:
        print(f"{r['run']}: seed {r['seed']}, {r['actions']} actions, held {r['targets_held']}, "
              f"{r['corner_grasps']}/{r['grasps']} grasps at a corner, held {r['held_first_100']} in the first "
              f"100 actions and {r['held_last_100']} in the last 100")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
