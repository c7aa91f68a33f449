#!/bin/sh
# Build the ViSP peer of the IBVS diagram (docs/IBVS.md), on request only; the test suite never
# builds or needs it. Needs Debian's libvisp-dev (apt-get install -y libvisp-dev) and pkg-config.
#
#   sh bench/peers/build.sh        -> bench/peers/build/ibvs_4pts_visp
set -e
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$here/build"
if ! pkg-config --exists visp; then
  echo "build.sh: ViSP not found by pkg-config (Debian: apt-get install -y libvisp-dev)" >&2
  exit 2
fi
# shellcheck disable=SC2046
${CXX:-g++} -O2 -o "$here/build/ibvs_4pts_visp" "$here/ibvs_4pts_visp.cpp" $(pkg-config --cflags --libs visp)
echo "built $here/build/ibvs_4pts_visp (ViSP $(pkg-config --modversion visp))"
