#!/usr/bin/env bash
# Build the ndsmc image with docker or podman, whichever works here.
#
#   docker/build.sh [--base IMAGE] [--tag TAG] [--debian]
#
# 1. Picks the engine: docker if its daemon answers, else podman.
# 2. Picks the base: IMAGE (default: the official ros:jazzy-ros-base-noble). Where that
#    cannot be pulled (no registry reachable), or with --debian, it makes a local Debian
#    bookworm base itself (debootstrap --variant=minbase, then `import`), says so, and
#    the image gets ROS 2 from the project's pinned wheels instead.
# 3. Prepares the wheelhouse the build installs from (pip inside a build cannot be
#    relied on to reach a registry, and robots build offline): the project's pins,
#    downloaded on the host for the base's Python into .cache/container/wheels.
# 4. Builds docker/Dockerfile with the repository as context, and prints the size and
#    the time it took.
# Caches (the Debian root file system, the wheelhouses) live in .cache/container/
# (git-ignored); delete it to start over.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
die() { echo "build.sh: $*" >&2; exit 2; }

official=docker.io/library/ros:jazzy-ros-base-noble
base="$official"; tag=ndsmc:latest; debian=0
while [ $# -gt 0 ]; do
  case "$1" in
    --base) base="${2:?}"; shift 2 ;;
    --tag) tag="${2:?}"; shift 2 ;;
    --debian) debian=1; shift ;;
    -h|--help) sed -n '2,18p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) die "unknown argument $1 (see --help)" ;;
  esac
done

# shellcheck source=docker/engine.sh
source "$root/docker/engine.sh"
echo "build.sh: engine: ${ENGINE[*]}"

cache="$root/.cache/container"
mkdir -p "$cache"
t_start=$(date +%s)

# -- the base ------------------------------------------------------------------------
debian_base=localhost/ndsmc-base:bookworm
have_image() { "${ENGINE[@]}" image inspect "$1" >/dev/null 2>&1; }
if [ "$debian" = 0 ] && ! have_image "$base"; then
  echo "build.sh: pulling $base"
  if ! timeout 120 "${ENGINE[@]}" pull "$base" >"$cache/pull.log" 2>&1; then
    [ "$base" = "$official" ] || die "cannot pull $base ($(tail -n 1 "$cache/pull.log"))"
    echo "build.sh: $base cannot be pulled here ($(tail -n 1 "$cache/pull.log"));"
    echo "build.sh: building on a local Debian bookworm base instead (ROS 2 from the project's wheels)"
    debian=1
  fi
fi
if [ "$debian" = 1 ]; then
  base="$debian_base"
  if ! have_image "$base"; then
    command -v debootstrap >/dev/null || die "debootstrap is missing (apt-get install debootstrap)"
    [ "$(id -u)" = 0 ] || die "making the Debian base needs root (debootstrap); run as root once, or pass --base"
    tarball="$cache/bookworm-minbase.tar"
    if [ ! -s "$tarball" ]; then
      rootfs="$cache/bookworm-rootfs"
      rm -rf "$rootfs"
      echo "build.sh: debootstrap --variant=minbase bookworm (about 30 s)"
      debootstrap --variant=minbase bookworm "$rootfs" "${DEBIAN_MIRROR:-http://deb.debian.org/debian}" \
        >"$cache/debootstrap.log" 2>&1 || { tail -n 20 "$cache/debootstrap.log" >&2; die "debootstrap failed"; }
      # the image's apt goes to the mirror the base was made from
      tar -C "$rootfs" -cf "$tarball.tmp" . && mv "$tarball.tmp" "$tarball"
      rm -rf "$rootfs"
    fi
    echo "build.sh: importing the Debian base as $base"
    "${ENGINE[@]}" import "$tarball" "$base" >"$cache/import.log" 2>&1
  fi
fi

# -- the wheelhouse for the base's Python ----------------------------------------------
pyver="$("${ENGINE[@]}" run --rm "${RUN_FLAGS[@]}" --entrypoint /bin/sh "$base" -c \
  'python3 -c "import sys; print(\"%d.%d\" % sys.version_info[:2])" 2>/dev/null || echo none')"
ros_in_base="$("${ENGINE[@]}" run --rm "${RUN_FLAGS[@]}" --entrypoint /bin/sh "$base" -c \
  'test -d /opt/ros/jazzy && echo yes || echo no')"
if [ "$pyver" = none ]; then pyver=3.11; fi   # minbase: python3 comes with the image's apt step
reqs=(-r requirements/base.txt)
[ "$ros_in_base" = yes ] || reqs+=(-r requirements/ros.txt)
wheels="$cache/wheels"
stamp="$wheels/.for-$pyver-ros_$ros_in_base-$(cat requirements/*.txt constraints.txt | sha256sum | cut -c1-16)"
if [ ! -f "$stamp" ]; then
  echo "build.sh: wheelhouse for Python $pyver ($([ "$ros_in_base" = yes ] && echo 'ROS from the base' || echo 'ROS from wheels')) into $wheels"
  rm -rf "$wheels"; mkdir -p "$wheels"
  pip=(python3 -m pip)
  "${pip[@]}" --version >/dev/null 2>&1 || pip=("$root/.venv/bin/python" -m pip)
  hostpy="$("${pip[0]}" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null || true)"
  if [ "$hostpy" = "$pyver" ]; then
    # the host's Python is the image's: pip wheel also builds the few sdist-only pins
    "${pip[@]}" wheel --disable-pip-version-check -q -w "$wheels" "${reqs[@]}" -c constraints.txt \
      >"$cache/wheels.log" 2>&1 || fail=1
  else
    "${pip[@]}" download --disable-pip-version-check -q --only-binary=:all: \
      --python-version "$pyver" --implementation cp --platform manylinux_2_28_x86_64 \
      --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
      -d "$wheels" "${reqs[@]}" -c constraints.txt >"$cache/wheels.log" 2>&1 || fail=1
  fi
  if [ "${fail:-0}" = 1 ]; then
    grep -v '^WARNING: Location' "$cache/wheels.log" | tail -n 20 >&2; die "preparing the wheelhouse failed"
  fi
  touch "$stamp"
fi

# -- the image -------------------------------------------------------------------------
echo "build.sh: building $tag on $base"
t_build=$(date +%s)
sha="$(git -C "$root" rev-parse HEAD 2>/dev/null || true)"
if [ -n "$sha" ] && [ -n "$(git -C "$root" status --porcelain -uno 2>/dev/null)" ]; then sha+=+dirty; fi
"${ENGINE[@]}" build "${BUILD_FLAGS[@]}" -f docker/Dockerfile --build-arg "BASE=$base" \
  --build-arg "NDSMC_GIT_SHA=$sha" -t "$tag" . \
  >"$cache/build.log" 2>&1 || { tail -n 30 "$cache/build.log" >&2; die "build failed (log: $cache/build.log)"; }
t_end=$(date +%s)
size="$("${ENGINE[@]}" image inspect "$tag" --format '{{.Size}}')"
echo "build.sh: built $tag on $base: $((size / 1000000)) MB; image build $((t_end - t_build)) s, all $((t_end - t_start)) s"
