#!/usr/bin/env bash
# Builds the libFuzzer targets of tests/fuzz (clang-14, -fsanitize=fuzzer,address,undefined) in
# $BUILD_DIR (default build-fuzz) and runs each for N seconds, starting from the seed corpus in
# tests/fuzz/corpus/<target>/. New inputs go to $BUILD_DIR/corpus/<target>/ (the seeds in the
# source tree are never modified); crashes to $BUILD_DIR/artifacts/. docs/reliability.md.
#
#   scripts/fuzz.sh [SECONDS] [TARGET...]     default 30 s, every target
#   targets: kitti_calib trajectory sevenscenes_pose posed_manifest config ply
#
# Exits 0 when every target ran clean, 1 when one crashed (the report names the input), and 0
# with a message when clang-14 / libFuzzer is not installed (scripts/install-deps.sh --fuzz).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

seconds=${1:-30}
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  targets=(kitti_calib trajectory sevenscenes_pose posed_manifest config ply checkpoint)
fi
build_dir=${BUILD_DIR:-build-fuzz}
jobs=${JOBS:-$(nproc)}
export CCACHE_BASEDIR="$root"

if ! command -v clang++-14 >/dev/null 2>&1 ||
  ! ls /usr/lib/llvm-14/lib/clang/*/lib/linux/libclang_rt.fuzzer-x86_64.a >/dev/null 2>&1; then
  echo "fuzz: clang++-14 or the libFuzzer runtime is missing (scripts/install-deps.sh --fuzz); skipped"
  exit 0
fi

echo "fuzz: building ${targets[*]} in $build_dir"
build_start=$(date +%s)
mkdir -p "$build_dir"
if [ ! -f "$build_dir/CMakeCache.txt" ]; then
  cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++-14 \
    -DCMAKE_C_COMPILER=clang-14 -DDG_FUZZ=ON -DDG_BUILD_TESTS=OFF >"$build_dir/configure.log" 2>&1 ||
    { tail -30 "$build_dir/configure.log"; exit 1; }
fi
cmake --build "$build_dir" -j "$jobs" --target $(printf 'dg_fuzz_%s ' "${targets[@]}") \
  >"$build_dir/build.log" 2>&1 || { tail -30 "$build_dir/build.log"; exit 1; }
echo "fuzz: built in $(( $(date +%s) - build_start )) s; running each target for $seconds s"

mkdir -p "$build_dir/artifacts"
failed=()
printf '%-18s %10s %8s %8s %7s  %s\n' target runs cov corpus seconds result
for target in "${targets[@]}"; do
  corpus="$build_dir/corpus/$target"
  mkdir -p "$corpus"
  log="$build_dir/fuzz_$target.log"
  start=$(date +%s)
  status=0
  # -timeout: one input may take at most 10 s (a hang is a finding too).
  "$build_dir/bin/dg_fuzz_$target" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
    -print_final_stats=1 -artifact_prefix="$build_dir/artifacts/$target-" \
    "$corpus" "tests/fuzz/corpus/$target" >"$log" 2>&1 || status=$?
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | cut -d' ' -f2)
  files=$(find "$corpus" -type f | wc -l)
  if [ "$status" -eq 0 ]; then
    result=ok
  else
    result="CRASH (exit $status): $(grep -o "$build_dir/artifacts/$target-[^ ]*" "$log" | tail -1), log $log"
    failed+=("$target")
  fi
  printf '%-18s %10s %8s %8s %7s  %s\n' "$target" "${runs:-?}" "${cov:-?}" "$files" \
    "$(( $(date +%s) - start ))" "$result"
done

if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz: crashes in ${failed[*]}; reproduce with $build_dir/bin/dg_fuzz_<target> <artifact>"
  exit 1
fi
echo "fuzz: all ${#targets[@]} targets ran ${seconds} s without a crash"
