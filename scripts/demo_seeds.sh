#!/usr/bin/env bash
# The whole pipeline (perception -> task plan -> motion -> decisions) over demo seeds, one JSON each,
# and their tally: scripts/demo_seeds.sh SET [FIRST] [LAST] [VIEW] [by-class]  ->  benchmarks/demo/SET/{seed_S,summary}.json
# (VIEW side, the default; wrist: the wrist camera's taught overview, into benchmarks/demo-wrist/SET/;
# by-class: seed S asks for any object of a class, --target CLASS, into benchmarks/demo[-wrist]-by-class/SET/:
# the set's class S mod the number of classes, or where the scene holds none of it the next class it holds;
# DEMO_OUT=DIR puts the JSON into DIR instead, for development scenes kept apart from the demo's)
set -euo pipefail
cd "$(dirname "$0")/.."
set_name=$1; first=${2:-0}; last=${3:-19}; view=${4:-side}; targets=${5:-}
out=benchmarks/demo
[ "$view" = side ] || out=$out-$view
[ -z "$targets" ] || out=$out-$targets
out=${DEMO_OUT:-$out/$set_name}
[ -z "$targets" ] || [ "$targets" = by-class ] || { echo "the fifth argument is by-class or nothing, not $targets" >&2; exit 2; }
asked=()  # by-class: the class asked for at each seed, first to last
[ -z "$targets" ] || asked=($(PYTHONPATH="scripts${PYTHONPATH:+:$PYTHONPATH}" .venv/bin/python -c "import sys
from class_census import asked_class
from stablegrasp.config import load_config
cfg = load_config(sys.argv[1])
print(*(asked_class(cfg, s) for s in range(int(sys.argv[2]), int(sys.argv[3]) + 1)))" "$set_name" "$first" "$last"))
runs=runs/demo_seeds/$view${targets:+-$targets}
mkdir -p "$out" "$runs/$set_name"
for s in $(seq "$first" "$last"); do
  rm -f "$out/seed_$s.json"  # a seed that fails now must not be tallied from an earlier run
  target=()
  [ -z "$targets" ] || target=(--target "${asked[$((s - first))]}")
  .venv/bin/stablegrasp demo --objects "$set_name" --seed "$s" --no-gif --view "$view" "${target[@]}" \
    --out "$runs/$set_name/$s" --json "$out/seed_$s.json" > "$runs/$set_name.$s.log" 2>&1 \
    || echo "seed $s: exit $?"
done
.venv/bin/python - "$out" "$set_name" <<'PY'
import json, sys
from pathlib import Path
from stablegrasp.evaluation.metrics import rate
from stablegrasp.storage import write_json
out, set_name = Path(sys.argv[1]), sys.argv[2]
runs = sorted((json.loads(p.read_text()) for p in out.glob("seed_*.json")), key=lambda r: r["scene_seed"])
# A success counts only when the simulator confirms it: the object perception chose was placed (for a
# class target: the claimed grasp held an object of the class).
ok = [r["scene_seed"] for r in runs if r["ground_truth"]["confirmed_successes"] > 0]
claimed = [r["scene_seed"] for r in runs if any(t["success"] for t in r["targets"])]
success = rate(len(ok), len(runs))
write_json(out / "summary.json", {"objects": set_name, "seeds": [r["scene_seed"] for r in runs],
                                  "target_success_rate": success, "successful_seeds": ok,
                                  "claimed_by_the_planner": claimed,
                                  "targets": [r["settings"]["target"] for r in runs]})
low, high = success["ci95"]
print(f"{set_name}: {len(ok)}/{len(runs)} targets grasped and placed (95% CI {100*low:.0f}-{100*high:.0f}%), "
      f"confirmed by the simulator; the planner claimed {len(claimed)}")
PY
