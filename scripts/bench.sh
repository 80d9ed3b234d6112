#!/usr/bin/env bash
# Benchmarks (not tests): each prints a table of ratios against a baseline measured in
# the same run and writes JSON into bench/results/. Usage: scripts/bench.sh [name ...]
# with names from bench/bench_<name>.py (default: all but soak, which takes 20 min:
# `scripts/bench.sh soak`, or `python bench/bench_soak.py --duration S` for a shorter one).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=/dev/null
source "$root/scripts/env.sh"
cd "$root"
mkdir -p bench/results
if [ "$#" -eq 0 ]; then
  for f in bench/bench_*.py; do
    b=${f#bench/bench_}
    [ "$b" = soak.py ] && continue
    set -- "$@" "${b%.py}"
  done
fi
for name in "$@"; do
  echo "== bench_${name} =="
  python "bench/bench_${name}.py"
done
