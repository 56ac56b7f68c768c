#!/usr/bin/env bash
# Build the Python module robot_interface (the A1's low-level interface) from an unitree_legged_sdk v3.3.1
# checkout, for the Python that runs this script (3.11 or later).
#
#   git clone https://github.com/unitreerobotics/unitree_legged_sdk SDK_DIR && git -C SDK_DIR checkout v3.3.1
#   sudo apt-get install -y g++ libboost-dev liblcm-dev && pip install pybind11
#   scripts/build_a1_sdk.sh SDK_DIR OUT_DIR
#
# v3.3.1 only: v3.3.2 changes Safety::PowerProtect, the UDP constructor and the datagram lengths. The tag
# is read from git, else recognised by the hash of the prebuilt library. The SDK's headers are copied into
# OUT_DIR with comm.h's C arrays turned into std::array (the same packed layout, checked at compile time by
# the wrapper's static_asserts) so that pybind11 can bind them; the wrapper is scripts/a1_sdk/robot_interface.cpp;
# pybind11 comes from PyPI; the module links the SDK's prebuilt library, liblcm and pthread. Every failure
# is one line on stderr and exit status 2.
set -euo pipefail

fail() {
    echo "build_a1_sdk.sh: error: $*" >&2
    exit 2
}

[ $# -eq 2 ] || fail "usage: scripts/build_a1_sdk.sh SDK_DIR OUT_DIR"
SDK_DIR=$1
OUT_DIR=$2
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
PYTHON=${PYTHON:-python3}
TAG=v3.3.1
# git blob hashes of lib/libunitree_legged_sdk_{amd64,arm64}.so at tag v3.3.1
BLOB_amd64=278aadaaa876bb9fa6395e37602eb7e999915bcf
BLOB_arm64=3a97245a2d9551f9511205161f0cb82f508f2cce

[ -f "$SDK_DIR/include/unitree_legged_sdk/comm.h" ] ||
    fail "$SDK_DIR is not an unitree_legged_sdk checkout (no include/unitree_legged_sdk/comm.h)"

case $(uname -m) in
x86_64) ARCH=amd64 ;;
aarch64 | arm64) ARCH=arm64 ;;
*) fail "no prebuilt SDK library for $(uname -m) (the SDK ships amd64 and arm64)" ;;
esac
LIBRARY=$SDK_DIR/lib/libunitree_legged_sdk_$ARCH.so
[ -f "$LIBRARY" ] || fail "$LIBRARY is missing"

command -v git >/dev/null || fail "git is missing (apt-get install git)"
found=$(git -C "$SDK_DIR" describe --tags --exact-match HEAD 2>/dev/null || true)
if [ -z "$found" ]; then
    blob=$(git hash-object "$LIBRARY")
    want=BLOB_$ARCH
    if [ "$blob" = "${!want}" ]; then found=$TAG; else found="an untagged version (library $blob)"; fi
fi
[ "$found" = "$TAG" ] ||
    fail "$SDK_DIR is unitree_legged_sdk $found; this builds $TAG only (git -C $SDK_DIR checkout $TAG)"

command -v g++ >/dev/null || fail "g++ is missing (apt-get install g++)"
command -v "$PYTHON" >/dev/null || fail "$PYTHON is missing (set PYTHON=...)"
"$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 11))' ||
    fail "$PYTHON is $("$PYTHON" -c 'import sys; print(sys.version.split()[0])'); expected 3.11 or later"
PY_INCLUDES=$("$PYTHON" -m pybind11 --includes 2>/dev/null) || fail "pybind11 is missing (pip install pybind11)"
PY_INCLUDE=$("$PYTHON" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
[ -f "$PY_INCLUDE/Python.h" ] || fail "Python.h is missing in $PY_INCLUDE (apt-get install python3-dev)"
[ -f /usr/include/boost/version.hpp ] || fail "Boost headers are missing (apt-get install libboost-dev)"
[ -f /usr/include/lcm/lcm-cpp.hpp ] || fail "LCM is missing (apt-get install liblcm-dev)"
SUFFIX=$("$PYTHON" -c 'import sysconfig; print(sysconfig.get_config_var("EXT_SUFFIX"))')

mkdir -p "$OUT_DIR/include/unitree_legged_sdk"
OUT_DIR=$(cd "$OUT_DIR" && pwd)
cp "$SDK_DIR"/include/unitree_legged_sdk/*.h "$OUT_DIR/include/unitree_legged_sdk/"
# comm.h: "float quaternion[4];" -> "std::array<float, 4> quaternion;" (inside #pragma pack(1): same bytes)
COMM=$OUT_DIR/include/unitree_legged_sdk/comm.h
sed -E -i \
    -e 's/^([[:space:]]*)([A-Za-z_][A-Za-z0-9_]*)[[:space:]]+([A-Za-z_][A-Za-z0-9_]*)\[([0-9]+)\];/\1std::array<\2, \4> \3;/' \
    -e 's/^#include <stdint.h>/#include <stdint.h>\n#include <array>/' "$COMM"
grep -q 'std::array<float, 4> quaternion;' "$COMM" || fail "patching $COMM failed: its IMU is not v3.3.1's"
cp "$LIBRARY" "$OUT_DIR/"

MODULE=$OUT_DIR/robot_interface$SUFFIX
# shellcheck disable=SC2086  # PY_INCLUDES is a list of -I flags
g++ -O2 -std=c++14 -shared -fPIC $PY_INCLUDES -I"$OUT_DIR/include" "$HERE/a1_sdk/robot_interface.cpp" \
    -o "$MODULE" -L"$OUT_DIR" -l:"$(basename "$LIBRARY")" -llcm -lpthread -Wl,-rpath,'$ORIGIN' 2>"$OUT_DIR/build.log" ||
    fail "compiling the wrapper failed: $(grep -m1 'error' "$OUT_DIR/build.log" || tail -n1 "$OUT_DIR/build.log")"
PYTHONPATH=$OUT_DIR "$PYTHON" -c 'import robot_interface as r; assert r.SDK_VERSION == "v3.3.1"' ||
    fail "$MODULE does not import"
echo "built $MODULE (unitree_legged_sdk $TAG, $ARCH)"
echo "export PYTHONPATH=$OUT_DIR\${PYTHONPATH:+:\$PYTHONPATH}"
