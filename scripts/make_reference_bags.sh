#!/usr/bin/env bash
# Regenerate the reference bags in bags/reference/<mode>/: one 10 s lockstep run per
# mode with the paper's exact configuration (config/ with config/variants/paper.yaml),
# recorded by the project's recorder.
# Only the bag itself (metadata.yaml, the .mcap parts) and the recorder's report are
# kept; `ndsmc-analyze bags/reference/<mode>` makes the figures and report on demand.
# tests/test_graph_loop.py (test_current_code_records_the_reference_bag) fails when the
# current code records something else:
# then run this and commit the result with the change that caused it.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="$root/bags/reference"
domain_id="${ROS_DOMAIN_ID:-0}"
mkdir -p "$out"
for mode in smc dsmc dsmc_ltro; do
  rm -rf "${out:?}/$mode" "$out/$mode.logs"
  bash "$root/scripts/run_loop.sh" --mode "$mode" --timing lockstep --duration 10 \
    --params "$root/config/variants/paper.yaml" --bags-dir "$out" --bag "$mode" --domain-id "$domain_id"
  (cd "$out/$mode" && find . -mindepth 1 -maxdepth 1 \
    ! -name metadata.yaml ! -name '*.mcap' ! -name recording_report.json \
    -exec rm -rf {} +)
  rm -rf "$out/$mode.logs"
done
du -sh "$out"/*
