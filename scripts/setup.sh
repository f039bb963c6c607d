#!/usr/bin/env bash
# granjet set-up on Debian 12, as root: installs the Debian packages granjet
# needs, builds it (Release), installs `granjet` on the PATH, then either
# runs the default rheology jet (`run`) or the test suite (`test`).
set -euo pipefail
mode=${1:-run}
here=$(cd "$(dirname "$0")/.." && pwd)
build=${GRANJET_BUILD_DIR:-$here/build}

packages=(cmake g++ make libeigen3-dev libxsimd-dev libhdf5-dev hdf5-tools libcli11-dev libtoml11-dev
          libomp-dev libgtest-dev libgmock-dev libbenchmark-dev libopenmpi-dev openmpi-bin
          python3 python3-numpy python3-matplotlib python3-h5py)
missing=()
for p in "${packages[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q
  apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

jobs=$(nproc)
cmake -S "$here" -B "$build" -DCMAKE_BUILD_TYPE=Release
cmake --build "$build" -j "$jobs"
cmake --install "$build" --prefix /usr/local >/dev/null

case "$mode" in
  run)
    shift || true
    cd "$here"
    exec granjet run --output granjet.h5 "$@"
    ;;
  test)
    # A short benchmark whose figures CI can plot over commits (nothing is
    # asserted on timing), then the whole pipeline on two tiny runs, then
    # the test suite.
    echo "== CI benchmark (Google Benchmark JSON) =="
    bash "$here/perf/ci_bench.sh" "$build"
    echo "== validation pipeline, quick =="
    GRANJET="$build/granjet" bash "$here/scripts/validate.sh" --quick --no-lammps
    echo "== tests =="
    cd "$build"
    ctest --output-on-failure -j "$jobs" --timeout 600
    ;;
  *)
    echo "usage: setup.sh run|test" >&2
    exit 2
    ;;
esac
