#!/usr/bin/env bash
# make test-container: build the image, run the loop in it, check what it left on the
# host, then in the image the smoke set (the installed commands, machine-independent
# results) and the graph and tools tiers (tests/conftest.py): what the image changes.
# The core tier is the host's (make test). Prints the image size and the times.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
t0=$(date +%s)
bash docker/build.sh
t1=$(date +%s)
mkdir -p bags
before="$(mktemp)"; trap 'rm -f "$before"' EXIT
find bags -maxdepth 1 -mindepth 1 -type d | sort >"$before"
bash docker/run.sh --mode dsmc --timing lockstep --duration 5
t2=$(date +%s)
new="$(find bags -maxdepth 1 -mindepth 1 -type d ! -name '*.logs' | sort | comm -13 "$before" -)"
[ "$(echo "$new" | grep -c .)" = 1 ] || { echo "test-container: expected one new bag in bags/, found: ${new:-none}" >&2; exit 1; }
for f in metadata.yaml metrics.json report.md; do
  [ -s "$new/$f" ] || { echo "test-container: $new/$f is missing" >&2; exit 1; }
done
owner="$(stat -c %u "$new/metrics.json")"
[ "$owner" = "$(id -u)" ] || { echo "test-container: $new/metrics.json belongs to uid $owner, not the caller $(id -u)" >&2; exit 1; }
python3 - "$new/metrics.json" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
assert m['mode'] == 'dsmc' and m['samples'] == 500, m
assert m['messages_recorded'] == m['messages_expected'], m
print(f"test-container: {sys.argv[1]}: mode dsmc, {m['samples']} samples, "
      f"{m['messages_recorded']}/{m['messages_expected']} messages recorded")
PY
echo "test-container: the smoke set and the graph and tools tiers inside the image"
# (the image has no browser: the viewer's web page is tested on the host, `browser`)
bash docker/run.sh -- bash scripts/test_stages.sh '(smoke or graph or tools) and not browser' \
  --durations=10
t3=$(date +%s)
source docker/engine.sh
size="$("${ENGINE[@]}" image inspect ndsmc:latest --format '{{.Size}}')"
echo "test-container: passed. image $((size / 1000000)) MB; build $((t1 - t0)) s, loop run $((t2 - t1)) s, tests in the image $((t3 - t2)) s"
