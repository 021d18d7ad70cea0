#!/usr/bin/env bash
# `make setup`: everything o2o-afford-ros needs, from a fresh Debian 12 / Python 3.11 machine.
#
#   1. Debian packages that are missing (libusb-1.0-0 for open3d, libvulkan1 for SAPIEN,
#      cmake/g++/make for the message package, python3-venv/python3-dev for Debian's python);
#      `apt-get update` runs only when something is missing.
#   2. .venv (Python 3.11: the ROS 2 Jazzy wheels are cp311) with requirements.txt installed
#      under constraints.txt (every version pinned; torch==2.13.0 is the CPU wheel here).
#   3. msg_schemas/ (the o2o_afford_msgs interface package) built with CMake into the venv,
#      and the interface packages the wheels lack (msg_schemas/fallback/: tf2_msgs) where
#      Python cannot import them already.
#   4. This project: `pip install -e .` plus the ament index files that an editable install
#      leaves out (tools/install_ament_files.py), so `ros2 run o2o_afford_ros affordance_node`
#      resolves, and AMENT_PREFIX_PATH covers the venv without sourcing anything.
#   5. A check that the result imports and resolves.
#
# Steps 2-4 are skipped when the content hash of their inputs is unchanged (stamps in
# .setup-stamps/, keyed also on the step's own code and on the venv's identity), so a
# second run only does the check. The message package goes into place file by file by
# rename, so processes already using the venv are not disturbed by a rebuild. Environment: VENV (default .venv), PYTHON (interpreter for a new venv).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
ROOT=$PWD
VENV=${VENV:-.venv}
STAMPS=$ROOT/.setup-stamps
LOGS=$STAMPS/logs
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST PIP_DISABLE_PIP_VERSION_CHECK=1
T0=$(date +%s)
trap 'printf "[setup] ERROR: tools/setup.sh line %s failed: %s\n" "$LINENO" "$BASH_COMMAND" >&2' ERR

say() { printf '[setup] %s\n' "$*"; }
die() { printf '[setup] ERROR: %s\n' "$*" >&2; exit 1; }
elapsed() { echo "$(( $(date +%s) - T0 )) s"; }

# Run a long command with its output in a log; on failure show the log's tail.
logged() {
  local name=$1; shift
  mkdir -p "$LOGS"
  if ! "$@" >"$LOGS/$name.log" 2>&1; then
    tail -n 40 "$LOGS/$name.log" >&2
    die "$name failed (full log: ${LOGS#"$ROOT"/}/$name.log)"
  fi
}

# ---------------------------------------------------------------- 1. Debian packages
choose_python() {
  if [ -x "$VENV/bin/python" ]; then echo "$VENV/bin/python"; return; fi
  local candidate
  for candidate in ${PYTHON:-} python3.11 python3; do
    if command -v "$candidate" >/dev/null 2>&1 \
       && "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
      "$candidate" -c 'import sys; print(sys.executable)'; return  # the real file, not a shim
    fi
  done
  die "Python 3.11 not found (the ROS 2 Jazzy wheels are built for CPython 3.11); set PYTHON=/path/to/python3.11"
}
BASE_PY=$(choose_python)

dpkg_has() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "install ok installed"; }
missing=()
if command -v dpkg-query >/dev/null 2>&1; then
  for pkg in libusb-1.0-0 libvulkan1; do dpkg_has "$pkg" || missing+=("$pkg"); done
  command -v cmake >/dev/null || missing+=(cmake)
  command -v g++ >/dev/null || missing+=(g++)
  command -v make >/dev/null || missing+=(make)
  if [ ! -x "$VENV/bin/python" ] && ! "$BASE_PY" -c 'import ensurepip, venv' 2>/dev/null; then
    missing+=(python3-venv)
  fi
  if ! "$BASE_PY" -c 'import os, sys, sysconfig; sys.exit(not os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")))'; then
    missing+=(python3-dev)
  fi
else
  say "not a Debian system: make sure libusb-1.0, libvulkan, cmake, g++ and the Python 3.11 headers are installed"
fi
if [ ${#missing[@]} -gt 0 ]; then
  say "installing Debian packages: ${missing[*]}"
  SUDO=""
  if [ "$(id -u)" != 0 ]; then
    command -v sudo >/dev/null || die "not root and no sudo: run  apt-get install ${missing[*]}  as root"
    SUDO=sudo
  fi
  logged apt-update $SUDO apt-get update
  logged apt-install $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${missing[@]}"
else
  say "Debian packages: all present"
fi

# ---------------------------------------------------------------- 2. venv + pinned packages
if [ ! -x "$VENV/bin/python" ]; then
  say "creating $VENV with $BASE_PY"
  "$BASE_PY" -m venv "$VENV"
fi
VENV=$(cd "$VENV" && pwd)
PY=$VENV/bin/python
"$PY" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' \
  || die "$VENV is not a Python 3.11 venv; remove it (or set VENV=...) and rerun"
export PATH=$VENV/bin:$PATH VIRTUAL_ENV=$VENV
# A recreated venv (new inode/mtime of pyvenv.cfg) invalidates every stamp.
VENV_ID="$VENV $(stat -c '%i %Y' "$VENV/pyvenv.cfg")"

# Each step is a function; it reruns when its stamp key changes: the venv identity, the
# step's own code (`declare -f`, so editing one step does not redo the others) and the
# names + contents of its input files.
stamp_key() {  # STEP FILE...
  local step=$1; shift
  { echo "$VENV_ID"; declare -f "$step"; sha256sum "$@"; } | sha256sum | cut -d' ' -f1
}
run_step() {  # STEP DESCRIPTION FILE...
  local step=$1 what=$2; shift 2
  local key; key=$(stamp_key "$step" "$@")
  if [ -f "$STAMPS/$step.stamp" ] && [ "$(cat "$STAMPS/$step.stamp")" = "$key" ]; then
    say "$what: up to date"
    return
  fi
  local t0; t0=$(date +%s)
  "$step"
  mkdir -p "$STAMPS"
  echo "$key" >"$STAMPS/$step.stamp"
  say "$what: installed in $(( $(date +%s) - t0 )) s"
}

python_packages() {
  say "installing Python packages from requirements.txt + constraints.txt (clean venv: several minutes; log: .setup-stamps/logs/pip.log)"
  logged pip-bootstrap "$PY" -m pip install --upgrade pip setuptools wheel -c constraints.txt
  logged pip "$PY" -m pip install --progress-bar off -r requirements.txt -c constraints.txt
}

# ---------------------------------------------------------------- 3. interface packages
# build_interfaces SRC BUILD NAME: an ament_cmake interface package built with plain CMake
# into the venv (the wheels' prefix).
build_interfaces() {
  local src=$1 build=$2 name=$3
  say "building $name ($src) with CMake into $VENV"
  local old_manifest
  old_manifest=$(cat "$build/install_manifest.txt" 2>/dev/null || true)
  rm -rf "$build"
  AMENT_PREFIX_PATH=$VENV CMAKE_PREFIX_PATH=$VENV logged "$name-configure" \
    cmake -S "$src" -B "$build" -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_INSTALL_PREFIX="$VENV" -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$PY"
  AMENT_PREFIX_PATH=$VENV CMAKE_PREFIX_PATH=$VENV logged "$name-build" \
    cmake --build "$build" -j "$(nproc)"
  DESTDIR=$build/stage logged "$name-install" cmake --install "$build"
  # Into place by rename (a new inode per file): a process of the shared venv that has the
  # old library loaded keeps it, instead of seeing it rewritten under it (cmake --install
  # overwrites in place).
  local f
  while IFS= read -r f; do
    [ -n "$f" ] || continue
    mkdir -p "$(dirname "$f")"
    cp -P --preserve=mode,timestamps "$build/stage$f" "$f.o2o-new"
    mv -f "$f.o2o-new" "$f"
  done < <(sort -u "$build/install_manifest.txt")
  # Files the previous build installed and this one did not (a renamed message) go.
  comm -23 <(sort -u <<<"$old_manifest") <(sort -u "$build/install_manifest.txt") \
    | while IFS= read -r f; do if [ -n "$f" ]; then rm -f -- "$f"; fi; done
}
message_package() { build_interfaces msg_schemas "$ROOT/msg_schemas/build" msgs; }
# Interface packages the wheels lack (msg_schemas/fallback/README.md): built only where
# Python cannot import them from outside this venv (a full ROS install's real one wins).
FALLBACK_PACKAGES=(tf2_msgs)
fallback_packages() {
  local pkg where
  for pkg in "${FALLBACK_PACKAGES[@]}"; do
    where=$("$PY" -c "import importlib.util as u; s = u.find_spec('$pkg'); print(s.origin if s else '')" 2>/dev/null || true)
    if [ -n "$where" ] && [[ "$where" != "$VENV"/* ]]; then
      say "$pkg: the installed one ($where)"
      continue
    fi
    build_interfaces "msg_schemas/fallback/$pkg" "$STAMPS/build/$pkg" "$pkg"
  done
}

# ---------------------------------------------------------------- 4. this project
editable_install() {
  say "installing o2o_afford_ros into $VENV (editable: o2o_core, sim_datagen, o2o_afford_ros)"
  logged pip-project "$PY" -m pip install --no-deps --no-build-isolation -e .
}
ament_index_files() {
  say "installing the ament index files of o2o_afford_ros into $VENV"
  "$PY" tools/install_ament_files.py
}

files_of() { find "$@" -type f ! -path 'msg_schemas/build/*' | LC_ALL=C sort; }
mapfile -t msg_files < <(files_of msg_schemas/msg msg_schemas/srv msg_schemas/cmake msg_schemas/CMakeLists.txt msg_schemas/package.xml)
mapfile -t fallback_files < <(files_of msg_schemas/fallback msg_schemas/cmake)
mapfile -t ament_files < <(files_of setup.py package.xml tools/install_ament_files.py resource scripts config launch rviz)

run_step python_packages "Python packages" requirements.txt constraints.txt
run_step message_package "o2o_afford_msgs" constraints.txt "${msg_files[@]}"
run_step fallback_packages "fallback interface packages" constraints.txt "${fallback_files[@]}"
run_step editable_install "o2o_afford_ros (editable install)" setup.py
run_step ament_index_files "ament index files" "${ament_files[@]}"

# The fast path's C kernels (o2o_core/native): compiled once into the user cache, so the
# first prediction does not pay ~1 s for it.  Without a C compiler inference still works
# (the k-d tree path), so a failure here is a warning.
if lib=$("$PY" -c "from o2o_core import native; print(native.build())" 2>&1); then
  say "native inference kernels: $lib"
else
  say "warning: the native inference kernels did not build; inference falls back to the k-d tree path: $lib"
fi

# ---------------------------------------------------------------- 5. check
"$PY" - <<'EOF' || die "the installed environment does not work (see above)"
import os
import rclpy  # noqa: F401
from ament_index_python.packages import get_package_prefix
from o2o_afford_msgs.msg import AffordanceResult, PoseSuggestion  # noqa: F401
from o2o_afford_msgs.srv import PredictAffordance  # noqa: F401
from tf2_msgs.msg import TFMessage  # noqa: F401

for name in ("affordance_node", "affordance_lifecycle_node"):
    exe = os.path.join(get_package_prefix("o2o_afford_ros"), "lib", "o2o_afford_ros", name)
    if not os.access(exe, os.X_OK):
        raise SystemExit(f"{exe} is missing or not executable")
EOF
say "ready in $(elapsed): . $(realpath --relative-to="$ROOT" "$VENV")/bin/activate; make test; make demo"
