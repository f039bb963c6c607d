#!/usr/bin/env bash
# Sanitizer builds of granjet and its test suite (fuzzing: fuzz/README.md).
#   bash scripts/sanitize.sh asan   # g++, ASan + UBSan, the whole ctest suite, in build-asan/
#   bash scripts/sanitize.sh tsan   # clang-14 + libomp + Archer, the OpenMP tests, in build-tsan/
# Every report of the tests and of the granjet processes they start goes to
# BUILD/sanitizer-logs/; the script fails if any test fails or any report is
# there. GRANJET_SANITIZE_JOBS sets the build's parallel jobs (default 1),
# GRANJET_SANITIZE_TIMEOUT the per-test timeout of the asan run (default
# 1800 s), GRANJET_TSAN_FILTER the GoogleTest filter of the tsan run.
set -euo pipefail
mode=${1:-asan}
here=$(cd "$(dirname "$0")/.." && pwd)
jobs=${GRANJET_SANITIZE_JOBS:-1}

need=()
case "$mode" in
  asan) ;;
  tsan) for p in clang-14 libomp-14-dev libclang-rt-14-dev; do dpkg -s "$p" >/dev/null 2>&1 || need+=("$p"); done ;;
  *) echo "usage: sanitize.sh asan|tsan" >&2; exit 2 ;;
esac
if [ ${#need[@]} -gt 0 ]; then
  echo "installing: ${need[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q && apt-get install -y -q --no-install-recommends "${need[@]}"
fi

build=${GRANJET_BUILD_DIR:-$here/build-$mode}
logs=$build/sanitizer-logs
start=$(date +%s)
if [ "$mode" = asan ]; then
  cmake -S "$here" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DGRANJET_BUILD_BENCH=OFF \
        -DGRANJET_SANITIZE=address,undefined
else
  # GCC's libgomp is invisible to TSan; clang's libomp with the Archer tool
  # tells TSan about OpenMP's barriers, tasks and reductions.
  cmake -S "$here" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DGRANJET_BUILD_BENCH=OFF \
        -DCMAKE_C_COMPILER=clang-14 -DCMAKE_CXX_COMPILER=clang++-14 -DGRANJET_SANITIZE=thread
fi
cmake --build "$build" --target granjet granjet_tests -j "$jobs"
built=$(date +%s)
rm -rf "$logs" && mkdir -p "$logs"

status=0
if [ "$mode" = asan ]; then
  export ASAN_OPTIONS="log_path=$logs/asan:detect_leaks=1:detect_stack_use_after_return=1:check_initialization_order=1:strict_init_order=1"
  export LSAN_OPTIONS="suppressions=$here/scripts/lsan.supp:print_suppressions=0"
  export UBSAN_OPTIONS="log_path=$logs/ubsan:print_stacktrace=1:halt_on_error=1"
  # gtest_discover_tests gives every test TIMEOUT 300, and a test's own
  # TIMEOUT wins over ctest --timeout: raise it here, after the build has
  # (re)generated the test list. The longest tests (the 50-run ensemble, the
  # schema and streaming runs) need more than 300 s under ASan on a busy
  # machine. GRANJET_SANITIZE_TIMEOUT sets it (default 1800 s).
  timeout=${GRANJET_SANITIZE_TIMEOUT:-1800}
  # The corpus test's own kill timer (60 s of wall time per case) too.
  export GRANJET_TEST_TIME_SCALE=${GRANJET_TEST_TIME_SCALE:-10}
  testfile=$build/tests/CTestTestfile.cmake
  sed -i '/^# sanitize.sh: timeout/,$d' "$testfile"
  printf '%s\n' '# sanitize.sh: timeout' 'foreach(t IN LISTS granjet_tests_TESTS)' \
    "  set_tests_properties(\"\${t}\" PROPERTIES TIMEOUT $timeout)" 'endforeach()' >> "$testfile"
  mpi_test='Ensemble.JobsMpirunAndArrayTasksGiveBitwiseIdenticalCombinedTables'
  (cd "$build" && ctest --output-on-failure -j 2 --timeout "$timeout" -E "$mpi_test") || status=$?
  # Open MPI's plugins leak at exit and are unloaded before LeakSanitizer
  # looks: keep them loaded and record whole stacks (slow, so for the one
  # mpirun test only) so that lsan.supp can name them.
  (cd "$build" && ASAN_OPTIONS="$ASAN_OPTIONS:fast_unwind_on_malloc=0" \
     OMPI_MCA_mca_base_component_disable_dlclose=1 PMIX_MCA_mca_base_component_disable_dlclose=1 \
     ctest --output-on-failure --timeout "$timeout" -R "$mpi_test") || status=$?
else
  archer=$(ls /usr/lib/llvm-14/lib/libarcher.so)
  export OMP_TOOL_LIBRARIES=$archer
  export ARCHER_OPTIONS="verbose=1"
  export TSAN_OPTIONS="log_path=$logs/tsan:ignore_noninstrumented_modules=1:history_size=4"
  # The OpenMP paths on 2 threads: the step loop in process against 1 thread
  # and every kernel (Determinism), through the binary (--threads 2), the
  # pair list and its rebuilds, dense contacts, the analyser.
  export OMP_NUM_THREADS=2
  # Two threads however few the active slots (the step otherwise runs small
  # test jets on one thread), so the threaded step, its planned ranges and
  # the threaded pair search are what TSan sees.
  export GRANJET_MIN_SLOTS_PER_THREAD=1
  filter=${GRANJET_TSAN_FILTER:-"Determinism.*:EndToEnd.OneAndTwoThreadsAndScalarAndSimdAreBitwiseIdentical:PairList.*:StickingContact.*:ContactHistory.*:TwoGrains.PairMomentumHoldsAtEveryStep:DenseCluster.*:Analyser.*:RigidJet.*"}
  echo "tsan filter: $filter"
  "$build/tests/granjet_tests" --gtest_filter="$filter" || status=$?
fi
end=$(date +%s)

reports=$(find "$logs" -type f | wc -l)
if [ "$reports" -gt 0 ]; then
  echo "== $reports sanitizer report(s) in $logs:"
  for f in "$logs"/*; do echo "--- $f"; head -60 "$f"; done
  status=1
fi
echo "sanitize $mode: build $((built - start)) s, tests $((end - built)) s, reports $reports, status $status"
exit $status
