#!/usr/bin/env bash
# Run a command so that none of its network traffic can leave this machine.
#
# Where `unshare -n` works (root on Linux) the command runs in a fresh private network
# namespace with only the loopback interface up: Ray, Fast DDS and everything else can
# then only reach 127.0.0.1.  Elsewhere (a user's laptop) it runs as is, with the
# loopback-only settings that the Makefile exports (ROS_AUTOMATIC_DISCOVERY_RANGE).
set -euo pipefail
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export RAY_USAGE_STATS_ENABLED=0
# SAPIEN's camera on the project's software Vulkan driver, where `make setup-vulkan` put one.
_vulkan_env="$(dirname "${BASH_SOURCE[0]}")/../.vulkan/env.sh"
if [ -f "$_vulkan_env" ]; then . "$_vulkan_env"; fi
if [ "${O2O_NO_NETNS:-0}" != 1 ] && unshare -n true 2>/dev/null; then
  export O2O_IN_NETNS=1
  exec unshare -n bash -c 'ip link set lo up && exec "$@"' hermetic "$@"
fi
echo "tools/hermetic.sh: unshare -n not available; running with loopback-only ROS settings" >&2
exec "$@"
