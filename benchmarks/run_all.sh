#!/usr/bin/env bash
# Regenerate every report in benchmarks/results/, or with --check only list the stale ones (those whose
# sources changed since they were written: benchmarks/check_reports.py). About 40 minutes on a quiet 2-core
# machine (the 60 s learning runs and the 10,000-mutation fuzz dominate). The Robotics Toolbox comparison of
# bench_speed needs the `bench` extra: pip install -e ".[bench]".
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
if [ "${1:-}" = "--check" ]; then
    exec "$PY" benchmarks/check_reports.py
fi
for bench in approximation controllers faults learning speed sweep batch fuzz; do
    if [ -f "benchmarks/bench_${bench}.py" ]; then
        "$PY" "benchmarks/bench_${bench}.py" --out benchmarks/results
    fi
done
"$PY" benchmarks/check_reports.py
