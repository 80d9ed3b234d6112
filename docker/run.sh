#!/usr/bin/env bash
# Run the ndsmc loop inside the image, with its outputs on the host.
#
#   docker/run.sh [run_loop.sh options]      e.g. --mode dsmc --timing lockstep --duration 5
#   docker/run.sh -- COMMAND [ARGS]          any command in the image, e.g. -- make test
#
# The loop (scripts/run_loop.sh in the container) writes its bag, the node logs,
# report.md and metrics.json into ./bags/ of the current directory on the host (mounted
# at /ndsmc/bags), owned by the calling user: the container runs with the caller's uid
# and gid (rootless podman: --userns=keep-id). ./config/ of the repository is mounted
# read-only as the parameter files, so that an edited gain needs no rebuild.
# NDSMC_IMAGE (default ndsmc:latest) picks the image, NDSMC_NETWORK (default none:
# the whole graph runs in the container, DDS on its loopback) the network; use
# NDSMC_NETWORK=host with --discovery-range SUBNET to reach a driver on the LAN.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=docker/engine.sh
source "$root/docker/engine.sh"
image="${NDSMC_IMAGE:-ndsmc:latest}"
"${ENGINE[@]}" image inspect "$image" >/dev/null 2>&1 \
  || { echo "run.sh: no image $image; build it first: docker/build.sh" >&2; exit 2; }

tty=(); [ -t 0 ] && [ -t 1 ] && tty=(-it)
net=(--network "${NDSMC_NETWORK:-none}")
if [ "${1:-}" = -- ]; then
  shift
  [ $# -gt 0 ] || { echo "run.sh: -- needs a command" >&2; exit 2; }
  exec "${ENGINE[@]}" run --rm "${RUN_FLAGS[@]}" "${tty[@]}" "${net[@]}" "$image" "$@"
fi

bags="$PWD/bags"
mkdir -p "$bags"
user=(--user "$(id -u):$(id -g)")
if [ "${ENGINE[0]}" = podman ] && [ "$(id -u)" != 0 ]; then user+=(--userns=keep-id); fi
mounts=(-v "$bags:/ndsmc/bags:z")
[ -d "$root/config" ] && mounts+=(-v "$root/config:/ndsmc/config:ro,z")
rc=0
"${ENGINE[@]}" run --rm "${RUN_FLAGS[@]}" "${tty[@]}" "${net[@]}" "${user[@]}" "${mounts[@]}" \
  -e "ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-42}" \
  "$image" bash scripts/run_loop.sh --bags-dir /ndsmc/bags "$@" || rc=$?
echo "run.sh: /ndsmc/bags in the container is $bags on this host"
exit "$rc"
