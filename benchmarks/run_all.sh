#!/usr/bin/env bash
# Regenerate every report in benchmarks/results/ (about 2 minutes on a 2-core machine).
# Needs the `bench` extra for the Robotics Toolbox comparison: pip install -e ".[bench]".
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
for bench in approximation controllers speed faults; do
    "$PY" "benchmarks/bench_${bench}.py" --out benchmarks/results
done
