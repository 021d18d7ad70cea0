#!/usr/bin/env bash
# colcon build of this repository's two ROS 2 packages in a workspace of their own:
#   o2o_afford_msgs  (ament_cmake, msg_schemas/)    and    o2o_afford_ros  (ament_python, .)
#
#   bash tools/colcon_build.sh [WORKSPACE]     (default ~/.cache/o2o-afford/colcon_ws)
#
# colcon stops descending at the repository root's package.xml, so the message package
# beside it is named as a second base path; the one command this runs (from WORKSPACE,
# which receives build/, install/ and log/; the checkout is only read) is
#
#   colcon build --base-paths <repo> <repo>/msg_schemas [--cmake-args ...]
#
# (msg_schemas/fallback/ carries COLCON_IGNORE: colcon never builds it.)  Afterwards
# `. WORKSPACE/install/setup.sh` puts both packages first on AMENT_PREFIX_PATH and
# PYTHONPATH, and `ros2 run o2o_afford_ros affordance_node` resolves to
# WORKSPACE/install/o2o_afford_ros/lib/o2o_afford_ros/affordance_node.
#
# Which ROS: with a venv made by `make setup` (VENV, default .venv) that holds colcon, its
# ROS 2 wheels are the underlay (CMAKE_PREFIX_PATH / AMENT_PREFIX_PATH = VENV, its python
# for the generators); otherwise the colcon and ROS already on PATH (a sourced ROS 2
# install).  Remove WORKSPACE for a clean build.  Extra arguments after `--` go to colcon
# build.  (--symlink-install fails on the venv route: colcon-core 0.19 runs
# `setup.py develop --editable` for it, an option setuptools >= 80 no longer has.)
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
WS=${1:-$HOME/.cache/o2o-afford/colcon_ws}
shift $(( $# > 0 ? 1 : 0 ))
[ "${1:-}" = "--" ] && shift
VENV=${VENV:-$ROOT/.venv}
T0=$(date +%s)

cmake_args=(-DBUILD_TESTING=OFF)
if [ -x "$VENV/bin/colcon" ]; then
  VENV=$(cd "$VENV" && pwd)
  export PATH=$VENV/bin:$PATH VIRTUAL_ENV=$VENV
  export CMAKE_PREFIX_PATH=$VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}
  export AMENT_PREFIX_PATH=$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}
  cmake_args+=("-DPython3_EXECUTABLE=$VENV/bin/python")
  underlay="the venv $VENV"
elif command -v colcon >/dev/null; then
  underlay="the ROS 2 install on PATH (AMENT_PREFIX_PATH=${AMENT_PREFIX_PATH:-unset})"
else
  echo "tools/colcon_build.sh: no colcon: run make setup (it installs colcon into .venv)" \
       "or source a ROS 2 install" >&2
  exit 1
fi

mkdir -p "$WS"
cd "$WS"
echo "[colcon] building o2o_afford_msgs and o2o_afford_ros from $ROOT in $WS on $underlay"
# console_direct- : package output goes to WS/log/latest_build/<package>/ only (colcon-output);
# a failed package's log tail is shown.
if ! colcon build --base-paths "$ROOT" "$ROOT/msg_schemas" --event-handlers console_direct- \
      "$@" --cmake-args "${cmake_args[@]}" 2>&1 | tee "$WS/colcon_build.out"; then
  for package in $(sed -n 's/^Failed *<<< \([^ ]*\).*/\1/p' "$WS/colcon_build.out"); do
    log=log/latest_build/$package/stdout_stderr.log
    if [ -s "$log" ]; then echo "--- $WS/$log (last 40 lines)"; tail -n 40 "$log"; fi
  done >&2
  echo "[colcon] FAILED after $(( $(date +%s) - T0 )) s (logs: $WS/log/latest_build)" >&2
  exit 1
fi
echo "[colcon] built in $(( $(date +%s) - T0 )) s: . $WS/install/setup.sh"
