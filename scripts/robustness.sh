#!/usr/bin/env bash
# Regenerate docs/robustness.md and docs/figures/robustness/ (the robustness study of
# the three loops: ndsmc-sweep over initial states, uncertainties, plant models, the
# observer's eta/rho plane, the h1/h2 reading and the observer designs).
# Usage: scripts/robustness.sh [--out DIR]   (sweep outputs, default out/robustness)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=/dev/null
source "$root/scripts/env.sh"
cd "$root"
python scripts/robustness.py "$@"
