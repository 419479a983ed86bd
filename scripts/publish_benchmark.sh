#!/usr/bin/env bash
# Copy what the benchmark wrote into the tracked tree: weights into the package, JSON/PNG into benchmarks/.
set -euo pipefail
cd "$(dirname "$0")/.."
for dir in runs/benchmark/*/*/; do
  set_name=$(basename "$(dirname "$dir")"); variant=$(basename "$dir")
  [ -f "$dir/evaluation.json" ] || continue
  mkdir -p "src/stablegrasp/weights/$set_name" "benchmarks/diagnosis/$set_name/$variant"
  case $variant in  # the package ships the two methods; ablation weights stay with their results
    ours|vpg) cp "$dir/weights.pt" "src/stablegrasp/weights/$set_name/$variant.pt" ;;
    *) cp "$dir/weights.pt" "benchmarks/diagnosis/$set_name/$variant/weights.pt" ;;
  esac
  cp "$dir/evaluation.json" "$dir/settings.json" "$dir/learning_curves.png" "benchmarks/diagnosis/$set_name/$variant/"
  gzip -nc "$dir/actions.jsonl" > "benchmarks/diagnosis/$set_name/$variant/actions.jsonl.gz"
done
for f in runs/benchmark/*/results.json runs/benchmark/*/learning_curves.png; do
  s=$(basename "$(dirname "$f")"); mkdir -p "benchmarks/diagnosis/$s"; cp "$f" "benchmarks/diagnosis/$s/"
done
.venv/bin/python -c "
from pathlib import Path
from stablegrasp.evaluation.benchmark import collect
collect(Path('runs/benchmark'))"
cp runs/benchmark/results.json runs/benchmark/results.md benchmarks/diagnosis/
