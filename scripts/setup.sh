#!/usr/bin/env bash
# Set up this checkout: .venv with ROS 2 Jazzy (pip wheels), pybullet, the test tools and
# the [cluster] extra (Dask distributed, for fcp-campaign --scheduler and its test),
# the interface packages of msg_defs/ (fcp_gait_msgs; tf2_msgs, which has no wheel) generated
# and compiled into .venv, and this project installed in editable mode.  Nothing to source
# afterwards: use .venv/bin/python.
#
#   scripts/setup.sh           set up, or bring up to date (a no-op run takes about a second)
#   scripts/setup.sh --clean   remove .venv and build/ first, then set up from scratch
#
# Environment: FCP_PYTHON=/path/to/python3.X picks the interpreter for a new .venv.
#
# Idempotent: each step keeps a stamp in .venv/.fcp-setup/ holding the hash of its inputs
# (requirements*.txt, msg_defs/**, setup.py, package.xml, resource/, this script) and runs
# again only when they change.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV="$ROOT/.venv"
BUILD="$ROOT/build"
LOGS="$BUILD/logs"
STAMPS="$VENV/.fcp-setup"
T0=$(date +%s)

say() { printf 'setup: %s\n' "$*"; }
die() { printf 'setup: %s\n' "$*" >&2; exit 1; }

case "${1:-}" in
  "") ;;
  --clean) CLEAN=1 ;;
  -h|--help) sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
  *) die "unknown argument '$1' (usage: scripts/setup.sh [--clean])" ;;
esac

mkdir -p "$BUILD"
# One set-up at a time in a checkout (tests and demos of other shells may call this too).
if command -v flock >/dev/null 2>&1; then
  exec 9>"$BUILD/.setup.lock"
  if ! flock -n 9; then
    say "waiting for another scripts/setup.sh in this checkout ..."
    flock 9
  fi
fi

if [ "${CLEAN:-0}" = 1 ]; then
  say "--clean: removing .venv and build/"
  rm -rf "$VENV" "$BUILD/msg_defs" "$BUILD/tf2_msgs" "$LOGS"
fi
mkdir -p "$LOGS"

# ------------------------------------------------------------------ input hashes
hash_files() {  # hash_files PATH...: one hash over the names and contents of the files
  (cd "$ROOT" && { find "$@" -type f ! -name '*.pyc' ! -path '*/__pycache__/*' 2>/dev/null || true; } \
     | LC_ALL=C sort | xargs -r sha256sum | sha256sum | cut -d' ' -f1)
}
SELF_HASH=$(hash_files scripts/setup.sh)
DEPS_HASH=$(hash_files requirements.txt requirements-build.txt requirements-dev.txt requirements-cluster.txt)
MSGS_HASH=$(hash_files msg_defs)
PROJ_HASH=$(hash_files setup.py package.xml resource)

stamp_ok() { [ -f "$STAMPS/$1" ] && [ "$(cat "$STAMPS/$1")" = "$2" ]; }
write_stamp() { mkdir -p "$STAMPS"; printf '%s\n' "$2" >"$STAMPS/$1"; }

# ------------------------------------------------------------------ the venv's state
venv_python_ok() {
  [ -x "$VENV/bin/python" ] && "$VENV/bin/python" -c \
    'import sys; sys.exit(0 if (3, 10) <= sys.version_info[:2] <= (3, 13) else 1)' >/dev/null 2>&1
}
# A venv counts once its creation finished (stamp "venv"; a venv set up before that stamp
# existed is recognised by its "deps" stamp) and its interpreter still runs.
NEED_VENV=0
{ venv_python_ok && { [ -f "$STAMPS/venv" ] || [ -f "$STAMPS/deps" ]; }; } || NEED_VENV=1
if [ "$NEED_VENV" = 0 ]; then
  PYVER=$("$VENV/bin/python" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
  DEPS_KEY="$DEPS_HASH $SELF_HASH py$PYVER"
  MSGS_KEY="$MSGS_HASH $DEPS_KEY"
  PROJ_KEY="$PROJ_HASH $DEPS_KEY"
  if stamp_ok deps "$DEPS_KEY" && stamp_ok msgs "$MSGS_KEY" && stamp_ok project "$PROJ_KEY" \
     && [ -f "$VENV/share/fcp_gait_msgs/package.xml" ] && [ -f "$VENV/share/tf2_msgs/package.xml" ] \
     && "$VENV/bin/python" -c 'import rclpy, fcp_gait_msgs.msg, tf2_msgs.msg, fcp_gait_ros' >/dev/null 2>&1; then
    say "up to date ($VENV, Python $PYVER, $(( $(date +%s) - T0 )) s)"
    exit 0
  fi
fi

# ------------------------------------------------------------------ prerequisites
# probe_python CMD: prints "X.Y ok" or "X.Y <what is missing>"; fails if CMD does not run.
probe_python() {
  "$1" - <<'EOF' 2>/dev/null
import importlib.util, os, sys, sysconfig
v = "%d.%d" % sys.version_info[:2]
if importlib.util.find_spec("venv") is None or importlib.util.find_spec("ensurepip") is None:
    print(v, "venv")
elif not os.path.isfile(os.path.join(sysconfig.get_paths()["include"], "Python.h")):
    print(v, "headers")
else:
    print(v, "ok", sys.executable)
EOF
}

BASE_PY=""; BASE_VER=""; LACKS=""
try_python() {  # try_python CMD VERSIONS...: accept CMD if it runs one of VERSIONS completely
  local cmd=$1 out ver what exe; shift
  [ -n "$BASE_PY" ] && return 0
  command -v "$cmd" >/dev/null 2>&1 || [ -x "$cmd" ] || return 0
  out=$(probe_python "$cmd") || return 0
  read -r ver what exe <<<"$out"
  case " $* " in *" $ver "*) ;; *) return 0 ;; esac
  if [ "$what" = ok ]; then
    BASE_PY=${exe:-$cmd}; BASE_VER=$ver
  else
    LACKS="$LACKS $ver:$what"
  fi
}
find_python() {  # find_python VERSIONS...: PATH first, then ~/.pyenv/versions
  local v d
  for v in "$@"; do try_python "python$v" "$@"; done
  try_python python3 "$@"
  for v in "$@"; do
    for d in $(ls -d "$HOME"/.pyenv/versions/"$v".* 2>/dev/null | sort -V -r); do
      try_python "$d/bin/python$v" "$@"
    done
  done
}

if [ "$NEED_VENV" = 1 ]; then
  if [ -n "${FCP_PYTHON:-}" ]; then
    try_python "$FCP_PYTHON" 3.10 3.11 3.12 3.13
    [ -n "$BASE_PY" ] || die "FCP_PYTHON=$FCP_PYTHON is not a complete Python 3.10-3.13 (needs venv, ensurepip and the C headers)"
  else
    find_python 3.11 3.10
    [ -n "$BASE_PY" ] || find_python 3.12 3.13
  fi
  if [ -z "$BASE_PY" ]; then
    case "$LACKS" in
      *venv*|*headers*) die "found Python${LACKS} but it lacks venv/ensurepip or its C headers: install them (Debian: apt-get install python3-venv python3-dev)" ;;
      *) die "no Python 3.10-3.13 found: install Python 3.11 with venv and headers (Debian 12: apt-get install python3 python3-venv python3-dev)" ;;
    esac
  fi
fi
command -v cmake >/dev/null 2>&1 || die "cmake not found: install cmake >= 3.16 (Debian: apt-get install cmake)"
command -v make >/dev/null 2>&1 || die "make not found: install make (Debian: apt-get install build-essential)"
{ command -v cc || command -v gcc; } >/dev/null 2>&1 \
  || die "no C compiler found: install gcc and g++ (Debian: apt-get install build-essential)"
{ command -v c++ || command -v g++; } >/dev/null 2>&1 \
  || die "no C++ compiler found (rosidl generates C++ too): install g++ (Debian: apt-get install build-essential)"

# run_logged LOG CMD...: run quietly into LOG; on failure show its tail and stop.
run_logged() {
  local log=$1; shift
  if ! "$@" >"$log" 2>&1; then
    tail -n 40 "$log" >&2
    die "failed: $* (full log: ${log#"$ROOT"/})"
  fi
}

# ------------------------------------------------------------------ 1. the venv
if [ "$NEED_VENV" = 1 ]; then
  say "creating .venv with Python $BASE_VER ($BASE_PY)"
  rm -rf "$VENV" "$BUILD/msg_defs" "$BUILD/tf2_msgs"
  "$BASE_PY" -m venv "$VENV"
  write_stamp venv "$BASE_PY $BASE_VER"
fi
PY="$VENV/bin/python"
PYVER=$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
DEPS_KEY="$DEPS_HASH $SELF_HASH py$PYVER"
MSGS_KEY="$MSGS_HASH $DEPS_KEY"
PROJ_KEY="$PROJ_HASH $DEPS_KEY"

# ------------------------------------------------------------------ 2. pinned requirements
if ! stamp_ok deps "$DEPS_KEY"; then
  WAIT="about 1 min when nothing is cached"
  case "$PYVER" in
    3.12|3.13)
      say "WARNING: Python $PYVER: pybullet 3.2.7 has binary wheels only for 3.10/3.11, so pip builds it from source now (about 4 min more on 2 cores)"
      WAIT="about 5 min" ;;
  esac
  say "installing pinned requirements into .venv ($WAIT; log: build/logs/pip.log)"
  run_logged "$LOGS/pip.log" "$PY" -m pip install --disable-pip-version-check --progress-bar off \
    -r "$ROOT/requirements.txt" -r "$ROOT/requirements-build.txt" -r "$ROOT/requirements-dev.txt" \
    -r "$ROOT/requirements-cluster.txt"
  write_stamp deps "$DEPS_KEY"
fi

# ------------------------------------------------------------------ 3. interfaces (msg_defs/)
# build_interfaces NAME SOURCE: generate and compile one rosidl package into .venv
build_interfaces() {
  local name=$1 src=$2 jobs
  jobs=$(nproc 2>/dev/null || echo 2)
  mkdir -p "$BUILD/$name"
  (
    cd "$BUILD/$name"
    export AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV"
    cmake "$src" \
      -DCMAKE_BUILD_TYPE=Release \
      -DCMAKE_PREFIX_PATH="$VENV" \
      -DCMAKE_INSTALL_PREFIX="$VENV" \
      -DPython3_EXECUTABLE="$PY" \
      -DBUILD_TESTING=OFF
    make -j"$jobs" install
  ) >"$LOGS/$name.log" 2>&1 || { tail -n 40 "$LOGS/$name.log" >&2; die "building $name failed (full log: build/logs/$name.log)"; }
}
if ! stamp_ok msgs "$MSGS_KEY" || [ ! -f "$VENV/share/fcp_gait_msgs/package.xml" ] \
   || [ ! -f "$VENV/share/tf2_msgs/package.xml" ]; then
  # tf2_msgs (msg_defs/tf2_msgs, the vendored upstream TFMessage: no wheel has it) first
  say "building msg_defs/ (tf2_msgs, fcp_gait_msgs) with cmake into .venv (about 30 s; logs: build/logs/tf2_msgs.log, msg_defs.log)"
  build_interfaces tf2_msgs "$ROOT/msg_defs/tf2_msgs"
  build_interfaces msg_defs "$ROOT/msg_defs"
  write_stamp msgs "$MSGS_KEY"
fi

# ------------------------------------------------------------------ 4. this project (editable)
if ! stamp_ok project "$PROJ_KEY"; then
  say "installing fcp_gait_ros (editable) into .venv (log: build/logs/project.log)"
  run_logged "$LOGS/project.log" "$PY" -m pip install --disable-pip-version-check --no-deps \
    --no-build-isolation --use-pep517 -e "$ROOT"
  # An editable install does not copy setup.py's data_files; link them into .venv/share the
  # way `colcon build --symlink-install` does, so ament_index finds the package and its
  # share folder (package.xml, config/) follows the checkout.
  mkdir -p "$VENV/share/ament_index/resource_index/packages" "$VENV/share/fcp_gait_ros"
  ln -sfn "$ROOT/resource/fcp_gait_ros" "$VENV/share/ament_index/resource_index/packages/fcp_gait_ros"
  ln -sfn "$ROOT/package.xml" "$VENV/share/fcp_gait_ros/package.xml"
  ln -sfn "$ROOT/config" "$VENV/share/fcp_gait_ros/config"
  write_stamp project "$PROJ_KEY"
fi

# ------------------------------------------------------------------ check
if ! "$PY" -c 'import rclpy, fcp_gait_msgs.msg, tf2_msgs.msg, fcp_gait_ros' >"$LOGS/check.log" 2>&1; then
  cat "$LOGS/check.log" >&2
  rm -rf "$STAMPS"
  die "the installed environment does not import (stamps removed; run scripts/setup.sh again, or with --clean)"
fi
say "done in $(( $(date +%s) - T0 )) s: use $VENV/bin/python (nothing to source)"
