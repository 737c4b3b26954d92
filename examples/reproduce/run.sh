#!/usr/bin/env bash
# Run one problem's reproduction (both retrain seeds), draw both reports, print the table.
#   bash examples/reproduce/run.sh rem2d        # after `make test` or `make run` built .venv
set -euo pipefail
cd "$(dirname "$0")/../.."
problem=$1
out=${OUT:-runs}
.venv/bin/coopt run "examples/reproduce/$problem.yaml" --out "$out"
.venv/bin/coopt run "examples/reproduce/$problem-fresh.yaml" --out "$out"
for name in "reproduce-$problem" "reproduce-$problem-fresh"; do
    .venv/bin/coopt report "$out/$name" --reconstruct-retrain-end
    .venv/bin/coopt report "$out/$name" --as-study
done
.venv/bin/python examples/reproduce/table.py "$out/reproduce-$problem" "$out/reproduce-$problem-fresh"
