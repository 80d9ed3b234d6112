# ndsmc: the commands that matter are `make run`, `make test` and `make test-fast`.
# Each bootstraps what is missing first (`make setup`): a venv of pinned wheels and a
# colcon build of ros2_ws. Nothing is downloaded at run time.

SHELL := /bin/bash
VENV  := .venv
STAMP := $(VENV)/.installed-$(if $(filter jazzy,$(ROS_DISTRO)),system-ros,wheels)
REQS  := requirements/base.txt $(if $(filter jazzy,$(ROS_DISTRO)),,requirements/ros.txt)

MODE     ?= dsmc
DURATION ?= 10
TIMING   ?= real_time

.PHONY: setup venv build browser run test test-fast test-container bench clean

setup: $(STAMP) build

# The venv alone (the container image builds it in a layer of its own).
venv: $(STAMP)

# With a system Jazzy sourced, the venv sees its rclpy (system site packages) and only
# the non-ROS requirements are installed into it.
$(STAMP): $(REQS) constraints.txt
	python3 -m venv $(if $(filter jazzy,$(ROS_DISTRO)),--system-site-packages,) $(VENV)
	$(VENV)/bin/pip install --disable-pip-version-check -q $(addprefix -r ,$(REQS)) -c constraints.txt
	rm -f $(VENV)/.installed-*
	touch $@

build: $(STAMP)
	bash scripts/build.sh

# Debian's chromium, headless: the viewer's web page is tested in it
# (tests/test_graph_viewer_page.py). Installed with apt-get when missing and run as
# root (CI, this machine); otherwise the command to run is printed and make stops.
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium; \
	  else \
	    echo 'make: the tests need chromium: sudo apt-get install chromium' >&2; exit 1; \
	  fi; }

run: setup
	bash scripts/run_loop.sh --mode $(MODE) --duration $(DURATION) --timing $(TIMING)

# Every tier (tests/conftest.py): what CI runs, in two stages (scripts/test_stages.sh):
# the real-time runs one at a time, beside them the core and tools tiers on one worker
# per core (pytest-xdist) at idle priority; then the ros and graph tiers on two workers
# per core. The 25 slowest tests of each run are listed.
test: setup browser
	bash scripts/test_stages.sh --durations=25

# The loop to work in: the core and ros tiers (the library, the CLIs, the analysis of
# synthetic bags, rclpy in-process); no node process, no wall-clock run.
test-fast: setup
	bash scripts/test.sh -m 'core or ros' -n auto --dist loadgroup --durations=10

bench: setup
	bash scripts/bench.sh

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log

# The image, built and run: docker/build.sh (docker or podman; where the official ROS
# base cannot be pulled, a local Debian base), a 5 s lockstep DSMC loop in the container
# whose bag, metrics.json and report.md must land in ./bags/ on the host, then in the
# image the smoke set and the graph and tools tiers. Times and the image size are printed.
test-container:
	bash docker/test_container.sh
