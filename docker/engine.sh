# shellcheck shell=bash
# shellcheck disable=SC2034  # ENGINE, RUN_FLAGS, BUILD_FLAGS are for the scripts sourcing this
# Sourced by docker/build.sh and docker/run.sh: picks the container engine and the flags
# this machine needs. Sets ENGINE (the command), RUN_FLAGS and BUILD_FLAGS (arrays).
# NDSMC_ENGINE=docker|podman forces one.
ENGINE=(); RUN_FLAGS=(); BUILD_FLAGS=()
_want="${NDSMC_ENGINE:-}"
if { [ -z "$_want" ] || [ "$_want" = docker ]; } && command -v docker >/dev/null 2>&1 \
    && timeout 20 docker info >/dev/null 2>&1; then
  ENGINE=(docker)
elif { [ -z "$_want" ] || [ "$_want" = podman ]; } && command -v podman >/dev/null 2>&1; then
  ENGINE=(podman)
  # Where crun refuses the cgroup layout and resource limits cannot be raised (CI
  # machines of this project): the cgroupfs manager, runc, and limits no higher than the
  # hard limits of this shell. Harmless elsewhere.
  command -v runc >/dev/null 2>&1 && ENGINE+=(--runtime runc)
  ENGINE+=(--cgroup-manager=cgroupfs)
  _n="$(ulimit -Hn)"; [ "$_n" = unlimited ] && _n=1048576; [ "$_n" -gt 20000 ] && _n=20000
  _u="$(ulimit -Hu)"; [ "$_u" = unlimited ] && _u=4096; [ "$_u" -gt 4096 ] && _u=4096
  RUN_FLAGS=(--ulimit "nofile=$_n:$_n" --ulimit "nproc=$_u:$_u")
  BUILD_FLAGS=("${RUN_FLAGS[@]}")
  unset _n _u
else
  echo "no container engine: neither a docker daemon that answers nor podman${_want:+ (NDSMC_ENGINE=$_want)}" >&2
  exit 2
fi
unset _want
