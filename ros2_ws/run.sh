#!/usr/bin/env bash
# Run one command inside the project's environment: the virtual environment with the
# ROS 2 Jazzy wheels, the built colcon workspace, and the DDS settings every run uses.
set -e
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(dirname "$here")
export VIRTUAL_ENV="$root/.venv"
export PATH="$VIRTUAL_ENV/bin:$PATH"
export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$VIRTUAL_ENV"
if [ -f "$here/install/setup.bash" ]; then
  # shellcheck disable=SC1091
  set +u; source "$here/install/setup.bash"
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_LOG_DIR="${ROS_LOG_DIR:-$here/log/ros}"
# A private DDS domain per run unless the caller chose one (valid ids: 0-101, 215-232).
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( 1 + $$ % 100 ))}"
export MPLBACKEND="${MPLBACKEND:-Agg}"
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$here/build/numba_cache}"
exec "$@"
