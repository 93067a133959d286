#!/usr/bin/env bash
# Build tf2_msgs/msg/TFMessage's typesupport into a pip-installed ROS 2 Jazzy venv.
#   tools/tf2_msgs/build.sh [VENV]        (default .venv; `make venv` runs it)
# Needs cmake, a C/C++ compiler and the Python headers (python3.11-dev); ~15 s on 2 cores.
# Idempotent: skips the build when tf2_msgs already imports and serializes.
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
VENV=$(cd "${1:-.venv}" && pwd)
PY="$VENV/bin/python"
check() {
  "$PY" -c "from tf2_msgs.msg import TFMessage; from rclpy.serialization import \
serialize_message as s; s(TFMessage())" 2>/dev/null
}
if check; then echo "tf2_msgs: already built in $VENV"; exit 0; fi
"$VENV/bin/pip" install -q -r "$HERE/requirements-build.txt"
# The ros-jazzy wheels' CMake export files name the include directories of the machine they
# were built on (/opt/python/cpXY-cpXY/...); point them at this venv's Python and numpy.
PYINC=$("$PY" -c "import sysconfig; print(sysconfig.get_paths()['include'])")
NPINC=$("$PY" -c "import numpy; print(numpy.get_include())")
if [ ! -f "$PYINC/Python.h" ]; then
  echo "tf2_msgs: $PYINC/Python.h missing (install python3.11-dev)" >&2; exit 1
fi
grep -rl --include='*.cmake' "/opt/python/" "$VENV/share" | xargs -r sed -i -E \
  -e "s#/opt/python/cp[0-9]+-cp[0-9]+/lib/python3\.[0-9]+/site-packages/numpy/_core/include#$NPINC#g" \
  -e "s#/opt/python/cp[0-9]+-cp[0-9]+/include/python3\.[0-9]+#$PYINC#g"
BUILD=$(mktemp -d /tmp/tf2_msgs-build.XXXXXX)
trap 'rm -rf "$BUILD"' EXIT
export AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH"
run() { "$@" >>"$BUILD/build.log" 2>&1 || { tail -40 "$BUILD/build.log" >&2; exit 1; }; }
run cmake -S "$HERE" -B "$BUILD" -DCMAKE_INSTALL_PREFIX="$VENV" -DPython3_EXECUTABLE="$PY" \
  -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF
run cmake --build "$BUILD" -j2
run cmake --install "$BUILD"
check || { echo "tf2_msgs: built, but the Python typesupport does not load" >&2; exit 1; }
echo "tf2_msgs: built into $VENV"
