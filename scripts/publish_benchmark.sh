#!/usr/bin/env bash
# Copy what a benchmark wrote into the tracked tree: weights into the package, JSON/PNG into benchmarks/.
#   scripts/publish_benchmark.sh [RUNS_DIR [DEST [--weights-with-results]]]
#   (default runs/benchmark -> benchmarks/diagnosis; --weights-with-results: a second seed's run, whose
#   weights stay beside its results and never replace the package's)
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-runs/benchmark}
dest=${2:-benchmarks/diagnosis}
ship=yes; [ "${3:-}" = "--weights-with-results" ] && ship=no
for dir in "$runs"/*/*/; do
  set_name=$(basename "$(dirname "$dir")"); variant=$(basename "$dir")
  [ -f "$dir/evaluation.json" ] || continue
  mkdir -p "src/stablegrasp/weights/$set_name" "$dest/$set_name/$variant"
  # the policy the evaluation measured: the selected one where the run chose among its best points
  policy="$dir/weights.pt"; [ -f "$dir/selected_weights.pt" ] && policy="$dir/selected_weights.pt"
  case $ship/$variant in  # the package ships the two methods; ablation weights stay with their results
    yes/ours|yes/vpg) cp "$policy" "src/stablegrasp/weights/$set_name/$variant.pt" ;;
    *) cp "$policy" "$dest/$set_name/$variant/$(basename "$policy")" ;;
  esac
  cp "$dir/evaluation.json" "$dir/settings.json" "$dir/learning_curves.png" "$dest/$set_name/$variant/"
  for f in greedy_curve.json greedy_curve.png selection.json xu_cases.json; do [ -f "$dir/$f" ] && cp "$dir/$f" "$dest/$set_name/$variant/"; done
  gzip -nc "$dir/actions.jsonl" > "$dest/$set_name/$variant/actions.jsonl.gz"
done
# every row rebuilt by this version's summary, so that the table has all of today's columns
.venv/bin/python -c "
import sys
from pathlib import Path
from stablegrasp.evaluation.benchmark import collect
collect(Path(sys.argv[1]), resummarise=True)" "$runs"
for f in "$runs"/*/results.json "$runs"/*/learning_curves.png "$runs"/*/greedy_curves.png "$runs"/*/greedy_grasp_curves.png "$runs"/*/training_grasp_curves.png; do
  [ -f "$f" ] || continue
  s=$(basename "$(dirname "$f")"); mkdir -p "$dest/$s"; cp "$f" "$dest/$s/"
done
cp "$runs/results.json" "$runs/results.md" "$dest/"
