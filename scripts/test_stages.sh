#!/usr/bin/env bash
# The test suite in its stages (tests/conftest.py, "Stages"): what `make test` and the
# image's tests (docker/test_container.sh) run.
#
#   scripts/test_stages.sh [SELECTION] [PYTEST ARGS]     (SELECTION: '' or not starting with -)
#
# SELECTION (a pytest -m expression, default: every test) narrows every stage:
#   1. the serial tests (the real-time runs) one at a time at normal priority, and beside
#      them the core and tools tiers, one worker per core at idle priority (SCHED_IDLE,
#      `chrt -i 0`; `nice -n 19` where chrt is missing or refused): those tests use
#      only the CPU the real-time runs leave, and they have no wall-clock wait that
#      starving could break
#   2. the ros and graph tiers, two workers per core (a graph test mostly waits on its
#      node processes and on DDS); the tests that share a module's fixture on one worker
# Stage 1 shows the serial run as it goes and the other run's output once both ended. A
# stage that selects no test is skipped; a stage that fails stops the suite.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
sel=''
if [ $# -gt 0 ] && [ "${1:0:1}" != - ]; then sel="$1"; shift; fi
and() { if [ -n "$sel" ]; then echo "($sel) and ($1)"; else echo "$1"; fi; }
cores="$(nproc)"
if chrt -i 0 true 2>/dev/null; then idle=(chrt -i 0); else idle=(nice -n 19); fi
ok() { [ "$1" = 0 ] || [ "$1" = 5 ]; }      # 5: no test selected
prio=()
run() {   # NAME EXPR [PYTEST ARGS]: one pytest run (prefixed by ${prio[@]}); its status
  local name="$1" expr="$2"; shift 2
  echo "test_stages: $name: -m '$expr' $*"
  local t0 rc=0
  t0=$(date +%s)
  ${prio[@]+"${prio[@]}"} bash "$root/scripts/test.sh" -m "$expr" "$@" || rc=$?
  echo "test_stages: $name: $(( $(date +%s) - t0 )) s"
  return "$rc"
}

log="$(mktemp)"
trap 'rm -f "$log"' EXIT
( prio=("${idle[@]}")
  run 'core and tools, at idle priority beside the serial tests' \
    "$(and '(core or tools) and not serial')" -n "$cores" --dist loadgroup "$@" ) >"$log" 2>&1 &
core_pid=$!
serial_rc=0
run 'serial' "$(and 'serial')" "$@" || serial_rc=$?
core_rc=0
wait "$core_pid" || core_rc=$?
cat "$log"
ok "$serial_rc" || exit "$serial_rc"
ok "$core_rc" || exit "$core_rc"

rc=0
run 'ros and graph' "$(and '(ros or graph) and not serial')" \
  -n "$((2 * cores))" --dist loadgroup "$@" || rc=$?
ok "$rc" || exit "$rc"
