#!/usr/bin/env bash
# Regenerate every report in benchmarks/results/, or with --check only list the stale ones (those whose
# sources changed since they were written: benchmarks/check_reports.py). About 40 minutes on a quiet 2-core
# machine (the 60 s learning runs and the 10,000-mutation fuzz dominate). The Robotics Toolbox comparison of
# bench_speed needs the `bench` extra: pip install -e ".[bench]". FUZZ_COUNT=N fuzzes N mutants per reader
# instead of 10,000 (the report's command line says which).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
if [ "${1:-}" = "--check" ]; then
    exec "$PY" benchmarks/check_reports.py
fi
for bench in approximation controllers faults learning mismatch plants arms speed periods sweep batch; do
    "$PY" "benchmarks/bench_${bench}.py" --out benchmarks/results
done
"$PY" benchmarks/bench_fuzz.py --count "${FUZZ_COUNT:-10000}" --out benchmarks/results
"$PY" benchmarks/check_reports.py
