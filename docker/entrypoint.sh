#!/usr/bin/env bash
# Entry point of the ndsmc image: ROS 2 from the base where it has one, then the
# project environment (scripts/env.sh: the venv and the colcon install), then the command.
set -eo pipefail
if [ -f "/opt/ros/${ROS_DISTRO:-jazzy}/setup.bash" ]; then
  # shellcheck source=/dev/null
  source "/opt/ros/${ROS_DISTRO:-jazzy}/setup.bash"
fi
# shellcheck source=/dev/null
source /ndsmc/scripts/env.sh
cd /ndsmc
exec "$@"
