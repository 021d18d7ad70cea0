#!/usr/bin/env bash
# `make setup-vulkan`: a software Vulkan device (Mesa's lavapipe) for SAPIEN's camera on a
# machine without a GPU, unpacked into a project-local folder; the system is not changed.
#
# Debian 12's own lavapipe is too old for SAPIEN 3; Mesa 25 from Debian's
# bookworm-backports works.  Steps (one `[setup-vulkan]` line each):
#   1. if SAPIEN can already create a render system (a GPU driver, a system lavapipe that
#      works), there is nothing to do;
#   2. `apt-get update` with a private source list (bookworm + bookworm-backports) and
#      private state folders under $VULKAN_DIR/apt, so the system's apt state is untouched;
#   3. `apt-get download` mesa-vulkan-drivers, libdrm2 and libdrm-amdgpu1 from backports,
#      plus any of their run-time dependencies this system lacks (from bookworm);
#   4. `dpkg-deb -x` each into $VULKAN_DIR/root, and write $VULKAN_DIR/lvp_icd.json (the
#      ICD with an absolute library_path), env.sh (VK_ICD_FILENAMES + LD_LIBRARY_PATH, which
#      tools/hermetic.sh sources) and env.json (what sim_datagen.camera.lavapipe reads);
#   5. check that SAPIEN creates a render system with it.
# A stamp (hash of this script + the folder's path) makes a second run a no-op.
# Variables: VULKAN_DIR (default <repo>/.vulkan), PY (default .venv/bin/python).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VULKAN_DIR="${VULKAN_DIR:-$ROOT/.vulkan}"
PY="${PY:-$ROOT/.venv/bin/python}"
STAMP="$VULKAN_DIR/stamp"
LIBDIR="$VULKAN_DIR/root/usr/lib/x86_64-linux-gnu"
PROBE="import sapien; sapien.render.RenderSystem(); print('ok')"
BACKPORTS=(mesa-vulkan-drivers libdrm2 libdrm-amdgpu1)
START=$(date +%s.%N)

say() { echo "[setup-vulkan] $*"; }
die() { echo "[setup-vulkan] error: $*" >&2; exit 1; }
elapsed() { python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f} s')" "$START" "$(date +%s.%N)"; }
probe() { timeout 120 "$PY" -c "$PROBE" 2>/dev/null | grep -q '^ok$'; }

[ -x "$PY" ] || die "$PY not found: run make setup first"
want="$(sha256sum "${BASH_SOURCE[0]}" | cut -c1-16) $VULKAN_DIR"
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ]; then
  say "up to date ($([ -f "$VULKAN_DIR/env.sh" ] && echo "lavapipe in $VULKAN_DIR" || echo "system Vulkan driver"))"
  exit 0
fi

# ---------------------------------------------------------------- 1. a driver already there?
if [ -z "${VK_ICD_FILENAMES:-}" ] && probe; then
  say "SAPIEN already finds a Vulkan device here: nothing to install"
  mkdir -p "$VULKAN_DIR" && rm -f "$VULKAN_DIR/env.sh" "$VULKAN_DIR/env.json"
  echo "$want" > "$STAMP"
  exit 0
fi
[ "$(uname -m)" = x86_64 ] || die "the lavapipe recipe is for x86_64 Debian 12; install a Vulkan driver yourself"
command -v apt-get >/dev/null && command -v dpkg-deb >/dev/null || die "not a Debian system (no apt-get / dpkg-deb)"
dpkg-query -W -f='${Status}' libvulkan1 2>/dev/null | grep -q "ok installed" \
  || die "Debian's libvulkan1 is missing: run make setup (it installs it) or apt-get install libvulkan1"

# ---------------------------------------------------------------- 2. private apt state
rm -rf "$VULKAN_DIR/root" "$VULKAN_DIR/debs" "$STAMP"
mkdir -p "$VULKAN_DIR/apt/lists/partial" "$VULKAN_DIR/apt/cache/archives/partial" "$VULKAN_DIR/debs" "$VULKAN_DIR/root"
cat > "$VULKAN_DIR/apt/sources.list" <<EOF
deb [signed-by=/usr/share/keyrings/debian-archive-keyring.gpg] http://deb.debian.org/debian bookworm main
deb [signed-by=/usr/share/keyrings/debian-archive-keyring.gpg] http://deb.debian.org/debian bookworm-backports main
EOF
APT=(-o "Dir::Etc::SourceList=$VULKAN_DIR/apt/sources.list" -o "Dir::Etc::SourceParts=/dev/null"
     -o "Dir::State::Lists=$VULKAN_DIR/apt/lists" -o "Dir::Cache=$VULKAN_DIR/apt/cache"
     -o "APT::Sandbox::User=root" -q)
apt-get "${APT[@]}" update > "$VULKAN_DIR/apt/update.log" 2>&1 \
  || die "apt-get update with the private source list failed (see $VULKAN_DIR/apt/update.log)"
say "package lists of bookworm and bookworm-backports ($(elapsed))"

# ---------------------------------------------------------------- 3. download
cd "$VULKAN_DIR/debs"
apt-get "${APT[@]}" download "${BACKPORTS[@]/%//bookworm-backports}" > ../apt/download.log 2>&1 \
  || die "apt-get download ${BACKPORTS[*]} failed (see $VULKAN_DIR/apt/download.log)"
# Run-time dependencies the system lacks, recursively (first alternative of each).
declare -A seen=()
for p in "${BACKPORTS[@]}"; do seen[$p]=1; done
queue=(./*.deb)
while [ ${#queue[@]} -gt 0 ]; do
  deb="${queue[0]}"; queue=("${queue[@]:1}")
  deps="$(dpkg-deb -f "$deb" Depends 2>/dev/null || true)"
  IFS=',' read -ra items <<< "$deps"
  for item in "${items[@]}"; do
    pkg="$(echo "${item%%|*}" | sed -E 's/\(.*\)//; s/:any//; s/[[:space:]]//g')"
    [ -n "$pkg" ] && [ -z "${seen[$pkg]:-}" ] || continue
    seen[$pkg]=1
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "ok installed" && continue
    apt-get "${APT[@]}" download "$pkg" >> ../apt/download.log 2>&1 \
      || die "cannot download dependency $pkg (see $VULKAN_DIR/apt/download.log)"
    queue+=(./"$pkg"_*.deb)
    say "dependency not on this system, unpacked locally: $pkg"
  done
done
say "downloaded $(ls ./*.deb | wc -l) packages, $(du -sh . | cut -f1) ($(elapsed))"

# ---------------------------------------------------------------- 4. unpack, ICD, environment
for deb in ./*.deb; do dpkg-deb -x "$deb" "$VULKAN_DIR/root"; done
[ -f "$LIBDIR/libvulkan_lvp.so" ] || die "libvulkan_lvp.so missing after unpacking mesa-vulkan-drivers"
"$PY" - "$VULKAN_DIR" "$LIBDIR" <<'EOF'
import json, os, sys
vulkan_dir, libdir = sys.argv[1:]
icd = json.load(open(os.path.join(vulkan_dir, "root/usr/share/vulkan/icd.d/lvp_icd.json")))
icd["ICD"]["library_path"] = os.path.join(libdir, "libvulkan_lvp.so")
json.dump(icd, open(os.path.join(vulkan_dir, "lvp_icd.json"), "w"), indent=2)
# libraries to preload (newer than the system's: libdrm >= 2.4.121), dependencies first
preload = [os.path.join(libdir, name) for name in ("libdrm.so.2", "libdrm_amdgpu.so.1")]
json.dump({"VK_ICD_FILENAMES": os.path.join(vulkan_dir, "lvp_icd.json"), "LD_LIBRARY_PATH": libdir,
           "preload": preload}, open(os.path.join(vulkan_dir, "env.json"), "w"), indent=2)
EOF
cat > "$VULKAN_DIR/env.sh" <<EOF
# Written by tools/setup_vulkan.sh: SAPIEN's camera on Mesa lavapipe (software Vulkan).
export VK_ICD_FILENAMES="\${VK_ICD_FILENAMES:-$VULKAN_DIR/lvp_icd.json}"
export LD_LIBRARY_PATH="$LIBDIR\${LD_LIBRARY_PATH:+:\$LD_LIBRARY_PATH}"
EOF
cd "$ROOT"
rm -rf "$VULKAN_DIR/debs" "$VULKAN_DIR/apt/cache" "$VULKAN_DIR/apt/lists"

# ---------------------------------------------------------------- 5. check
( . "$VULKAN_DIR/env.sh"; probe ) || die "SAPIEN still finds no Vulkan device with $VULKAN_DIR/lvp_icd.json"
echo "$want" > "$STAMP"
say "ready in $(elapsed): lavapipe in $VULKAN_DIR ($(du -sh "$VULKAN_DIR" | cut -f1)); tools/hermetic.sh uses it"
