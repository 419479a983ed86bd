"""What a run's training grasps came to: ``python -m stablegrasp.learning.outcomes RUN_DIR [--last N]``.

Reads ``actions.jsonl`` (plain or gzipped) and prints, for the last N grasps in clutter (phase 2), how
many held the target, held a neighbour, closed on nothing, dropped what they closed on, or were
refused (and why), with the median distance of each kind's pixel from the heightmap's centre (the
target's place) and its median Q. Lines from before a log carried ``grasp_outcome`` are classified
from ``target_held``, ``held_id`` and ``refused`` (an empty grasp then counts as closed on nothing).
The push share and the greedy share of the same window come next, and last phase 1 (the target
alone): its length in actions and what its greedy and its exploratory grasps came to. By default
phase 1 ends on the rolling success of all its grasps, and where exploration is drawn to the target
(the action prior's occupied cells) its grasps hold before the greedy ones do (docs/diagnosis.md,
"0.7.0").
"""

from __future__ import annotations

import argparse
from collections import Counter
import gzip
import json
from pathlib import Path

import numpy as np

from stablegrasp.config import HeightmapConfig
from stablegrasp.world.env import refusal_kind


def read_log(path: Path) -> list[dict]:
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt") as f:
        return [json.loads(line) for line in f if line.strip()]


def run_log(run: Path) -> Path | None:
    """A run directory's action log: ``actions.jsonl``, or the published ``actions.jsonl.gz``."""
    return next((run / name for name in ("actions.jsonl", "actions.jsonl.gz") if (run / name).is_file()), None)


def heightmap_pixels(settings: dict) -> int:
    """Heightmap cells a side of the run whose settings.json this is."""
    return HeightmapConfig(**settings["config"]["heightmap"]).pixels


def outcome_of(line: dict) -> str:
    if line.get("grasp_outcome"):
        return line["grasp_outcome"]
    if line["refused"]:
        return "refused"
    if line["target_held"]:
        return "held_target"
    return "held_neighbour" if line["held_id"] is not None else "closed_on_nothing"


def summarise_log(lines: list[dict], pixels: int, last: int = 400) -> dict:
    """Outcome counts, median centre distance (px) and median Q of the last ``last`` phase-2 grasps,
    all of them and the greedy ones alone."""
    clutter = [line for line in lines if line["phase"] == 2]
    grasps = [line for line in clutter if line["primitive"] == "grasp"][-last:]
    window = clutter[-max(1, len(grasps) * 3):] if grasps else clutter
    return {
        "grasps": len(grasps),
        "outcomes": _outcomes(grasps, pixels),
        "greedy_outcomes": _outcomes([line for line in grasps if not line["explored"]], pixels),
        "refusals": dict(Counter(refusal_kind(line["refused"]) for line in grasps if line["refused"]).most_common()),
        "push_share": float(np.mean([line["primitive"] == "push" for line in window])) if window else None,
        "explored_share": float(np.mean([line["explored"] for line in window])) if window else None,
        "phase1": phase1_summary(lines),
    }


def phase1_summary(lines: list[dict]) -> dict:
    """Phase 1's length (actions) and, for its greedy and its exploratory grasps, how many there were
    and how many held the target."""
    alone = [line for line in lines if line["phase"] == 1]
    grasps = [line for line in alone if line["primitive"] == "grasp"]
    held = lambda group: sum(outcome_of(line) == "held_target" for line in group)  # noqa: E731
    greedy = [line for line in grasps if not line["explored"]]
    explored = [line for line in grasps if line["explored"]]
    return {"actions": len(alone), "greedy_grasps": len(greedy), "greedy_held": held(greedy),
            "explored_grasps": len(explored), "explored_held": held(explored)}


def _outcomes(grasps: list[dict], pixels: int) -> dict:
    centre = (pixels - 1) / 2.0
    kinds: dict[str, dict] = {}
    for line in grasps:
        kind = outcome_of(line)
        entry = kinds.setdefault(kind, {"count": 0, "distance_px": [], "q": []})
        entry["count"] += 1
        entry["distance_px"].append(float(np.hypot(line["pixel"][0] - centre, line["pixel"][1] - centre)))
        entry["q"].append(line["q"])
    return {k: {"count": v["count"], "median_distance_px": round(float(np.median(v["distance_px"])), 1),
                "median_q": round(float(np.median(v["q"])), 3)} for k, v in sorted(kinds.items(), key=lambda kv: -kv[1]["count"])}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m stablegrasp.learning.outcomes", description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="run directory (settings.json, actions.jsonl[.gz])")
    p.add_argument("--last", type=int, default=400, help="grasps in clutter to look at (default 400)")
    args = p.parse_args(argv)
    log = run_log(args.run)
    settings = args.run / "settings.json"
    if log is None or not settings.is_file():
        raise SystemExit(f"{args.run}: not a run directory (needs settings.json and actions.jsonl)")
    n = heightmap_pixels(json.loads(settings.read_text()))
    print(json.dumps(summarise_log(read_log(log), n, args.last), indent=2))


if __name__ == "__main__":
    main()
