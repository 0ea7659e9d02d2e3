#!/bin/bash
# Runs every fuzz target of a libFuzzer build for a bounded time:
#   tools/fuzz/run.sh FUZZ_BUILD MOTIONTF_BINARY SHARED_DATA SECONDS [JOBS [TARGET...]]
# Corpora grow in FUZZ_BUILD/corpus/<target> from run to run, seeded from
# tests/fuzz/inputs and tools/fuzz/seeds.sh. A crash, leak, hang or
# undefined behaviour leaves its input in FUZZ_BUILD/artifacts/<target>/ and
# fails the run; a minimised copy belongs in tests/fuzz/inputs/<target>/,
# which the normal test run replays. The summary, executions per target
# included, goes to FUZZ_BUILD/fuzz-summary.txt.
set -euo pipefail
build=$(cd "$1" && pwd) motiontf=$2 shared=$3 seconds=$4 jobs=${5:-1}
source=$(cd "$(dirname "$0")/../.." && pwd)
targets=(dicom_file cine_folder expression design_session scene)
[ $# -gt 5 ] && targets=("${@:6}")

[ -d "$build/seeds" ] || "$source/tools/fuzz/seeds.sh" "$motiontf" "$shared" "$build/seeds"

run_one() {
  local target=$1 corpus=$build/corpus/$1 artifacts=$build/artifacts/$1 log=$build/fuzz-$1.log
  mkdir -p "$corpus" "$artifacts"
  local extra=()
  case $target in
    expression|design_session|scene) extra=(-max_len=8192 -dict="$source/tools/fuzz/$target.dict") ;;
    dicom_file) extra=(-max_len=140000) ;;
    cine_folder) extra=(-max_len=1100000) ;;
  esac
  local seeds=("$source/tests/fuzz/inputs/$target")
  [ -d "$build/seeds/$target" ] && seeds+=("$build/seeds/$target")
  # -timeout: one input over 20 s is a hang; -rss_limit_mb: over 2 GiB resident is unbounded memory.
  # -malloc_limit_mb: in a deflated stream DCMTK allocates an element's declared length (up to 4 GiB,
  # never touched, freed with its refusal) before it finds the stream too short; the header walk
  # (dicom/DicomFileRead.h) refuses the files it can follow, and this lets the rest be judged by RSS.
  if MOTIONTF_FUZZ_SCRATCH=/dev/shm "$build/tests/fuzz/fuzz_$target" -max_total_time="$seconds" -timeout=20 -rss_limit_mb=2048 -malloc_limit_mb=4200 \
      -print_final_stats=1 -artifact_prefix="$artifacts/" "${extra[@]}" "$corpus" "${seeds[@]}" > "$log" 2>&1; then
    status=ok
  else
    status="FAILED (see $log and $artifacts)"
  fi
  local runs
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  printf '%-15s %6s s  %10s executions  corpus %5s inputs  %s\n' "$target" "$seconds" "${runs:-?}" "$(ls "$corpus" | wc -l)" "$status"
}
export -f run_one
export build source seconds

printf '%s\n' "${targets[@]}" | xargs -P "$jobs" -I{} bash -c 'run_one {}' | tee "$build/fuzz-summary.txt"
! grep -q FAILED "$build/fuzz-summary.txt"
