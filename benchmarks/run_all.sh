#!/usr/bin/env bash
# Regenerate every report in benchmarks/results/ (about 2 minutes on a 2-core machine, then the long fuzz).
# Needs the `bench` extra for the Robotics Toolbox comparison: pip install -e ".[bench]".
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
for bench in approximation controllers speed faults; do
    "$PY" "benchmarks/bench_${bench}.py" --out benchmarks/results
done
# Not a timing benchmark: 10,000 mutants per reader, about 30 minutes on 2 cores (it may share them).
"$PY" benchmarks/bench_fuzz.py --out benchmarks/results
