#!/usr/bin/env bash
# Installs every Debian 12 package TomoFluid needs to build, test and run, then builds it
# (Release, OpenMP) and optionally runs the demo or the test suite.
# Usage (as root):  bash tools/setup.sh [--demo | --test] [--no-build] [--build-dir DIR]
#   --demo   then run `tomofluid demo` (writes ./tomofluid-demo/)
#   --test   then run the whole test suite with CTest (the real-time tests, label `timing`, in a
#            second pass with retries; it fails if either pass fails)
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build_dir="${here}/build"
do_build=1
run_demo=0
run_tests=0
while [ $# -gt 0 ]; do
  case "$1" in
    --no-build) do_build=0 ;;
    --demo) run_demo=1 ;;
    --test) run_tests=1 ;;
    --build-dir) build_dir="$2"; shift ;;
    *) echo "setup.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
  shift
done

packages=(
  build-essential cmake ninja-build pkg-config git
  libeigen3-dev libyaml-cpp-dev libcli11-dev libspdlog-dev libfmt-dev
  libopencv-dev libtiff-dev libpng-dev
  libmrcal-dev python3-mrcal python3-numpy mrcal python3-matplotlib
  libapriltag-dev
  libmrgingham-dev mrgingham
  libceres-dev
  libaravis-dev libusb-1.0-0-dev aravis-tools
  libv4l-dev
  libopenvdb-dev libtbb-dev libboost-iostreams-dev libblosc-dev libimath-dev
  libfftw3-dev
  libhwy-dev
  libopenmpi-dev openmpi-bin
  libgtest-dev libgmock-dev
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" -ne 0 ]; then
    echo "setup.sh: missing packages (${missing[*]}); run as root to install them" >&2
    exit 1
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q
  apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

if [ "$do_build" -eq 1 ]; then
  cmake -S "$here" -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=Release
  cmake --build "$build_dir" -j "$(nproc)"
fi
if [ "$run_demo" -eq 1 ]; then
  "$build_dir/tools/tomofluid" demo
fi
if [ "$run_tests" -eq 1 ]; then
  # Two passes: everything but the real-time tests, then those (label `timing`, see
  # tests/CMakeLists.txt) with up to 3 tries each, since a loaded machine can fail them without
  # a bug. Both always run; the suite fails if either does.
  status=0
  echo "setup.sh: tests (all but the label timing)"
  ctest --test-dir "$build_dir" --output-on-failure -j "$(nproc)" -LE timing || status=1
  echo "setup.sh: real-time tests (label timing, up to 3 tries each)"
  ctest --test-dir "$build_dir" --output-on-failure -j "$(nproc)" -L timing \
    --repeat until-pass:3 || status=1
  [ "$status" -eq 0 ] || { echo "setup.sh: tests failed" >&2; exit 1; }
fi
