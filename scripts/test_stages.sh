#!/usr/bin/env bash
# The test suite in its three stages (tests/conftest.py, "Stages"): what `make test` and
# the image's tests (docker/test_container.sh) run.
#
#   scripts/test_stages.sh [SELECTION] [PYTEST ARGS]     (SELECTION: '' or not starting with -)
#
# SELECTION (a pytest -m expression, default: every test) narrows all three stages:
#   1. the core and ros tiers, one worker per core
#   2. the graph and tools tiers, two workers per core (a graph test mostly waits on its
#      node processes and on DDS); the tests that share a module's fixture on one worker
#   3. the serial tests (the real-time runs) one at a time, the machine to themselves
# A stage that selects no test is skipped; the first stage that fails stops the suite.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
sel=''
if [ $# -gt 0 ] && [ "${1:0:1}" != - ]; then sel="$1"; shift; fi
and() { if [ -n "$sel" ]; then echo "($sel) and ($1)"; else echo "$1"; fi; }
cores="$(nproc)"
stage() {
  local name="$1" expr="$2"; shift 2
  echo "test_stages: $name: -m '$expr' $*"
  local t0 rc=0
  t0=$(date +%s)
  bash "$root/scripts/test.sh" -m "$expr" "$@" || rc=$?
  echo "test_stages: $name: $(( $(date +%s) - t0 )) s"
  # 5: no test selected (this selection has none of this stage)
  [ "$rc" = 0 ] || [ "$rc" = 5 ] || exit "$rc"
}
stage 'core and ros' "$(and '(core or ros) and not serial')" \
  -n "$cores" --dist loadgroup "$@"
stage 'graph and tools' "$(and '(graph or tools) and not serial')" \
  -n "$((2 * cores))" --dist loadgroup "$@"
stage 'serial' "$(and 'serial')" "$@"
