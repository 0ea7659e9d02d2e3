#!/bin/bash
# A cohort on a real Slurm: a one-node cluster (munge, slurmctld, slurmd) on
# loopback in a scratch folder, the studies submitted as one job array by
# workflow/slurm-array.sh, then sacct's record of every job, the studies'
# summaries and summary.csv. It fails, saying why, when Slurm cannot start.
#   slurm_test.sh MOTIONTF_BINARY SOURCE_DIR SHARED_DATA
set -uo pipefail
bin=$(realpath "$1") source=$(realpath "$2") data=$3
. "$source/tests/cohort/cohort_common.sh"
real="$data/sunnybrook_scd_sax/final_data/dicoms/SCD0000301"
scratch=$(mktemp -d)
chmod 0755 "$scratch"  # munge checks that its socket's folders are searchable by all
cluster="$scratch/cluster"
trap '"$source/tools/slurm/local-cluster.sh" stop "$cluster"; rm -rf "$scratch"' EXIT
export MOTIONTF_CACHE_DIR="$scratch/cache" HOME="$scratch/home"
studies="$scratch/studies" out="$scratch/out"
mkdir -p "$studies" "$HOME"
make_phantoms "$bin" "$studies" heart-a heart-b
# A broken study: real files cut short (or, without the shared data, a file that only claims to be DICOM).
if [ -d "$real" ]; then make_broken "$real" "$studies/broken"; else mkdir -p "$studies/broken" && echo "not DICOM" > "$studies/broken/x.dcm"; fi
expected=3

env_line=$("$source/tools/slurm/local-cluster.sh" start "$cluster") || fail "Slurm did not start (see above)"
eval "$env_line"
sinfo

echo "== the cohort as a job array"
MOTIONTF="$bin" "$source/workflow/slurm-array.sh" --wait "$out" "$studies" -- --design fig8c-motion-times-intensity --size 96 96 \
  > "$scratch/submit.log" 2>&1 || { cat "$scratch/submit.log"; tail -n 20 "$cluster"/log/*.log; fail "slurm-array.sh failed"; }
cat "$scratch/submit.log"
# The array's tasks and the summary job, as sacct reads them from the job completion records.
jobs=$(sacct --completion -n -P -o JobID,JobName,State,ExitCode 2> /dev/null)
echo "$jobs"
[ "$(echo "$jobs" | grep -c '|motiontf-process|COMPLETED|0:0$')" = $expected ] || fail "not all $expected array tasks completed: $jobs"
[ "$(echo "$jobs" | grep -c '|motiontf-process|')" = $expected ] || fail "the array did not have $expected tasks: $jobs"
echo "$jobs" | grep -q '|motiontf-summary|COMPLETED|0:0$' || fail "the summary job did not complete: $jobs"
csv="$out/summary.csv"
[ -f "$csv" ] || fail "no summary.csv"
cat "$csv" | cut -d, -f1-5
[ "$(($(wc -l < "$csv") - 1))" = $expected ] || fail "summary.csv has $(($(wc -l < "$csv") - 1)) rows, not $expected"
[ "$(grep -c ',done,' "$csv")" = 2 ] || fail "the two phantoms are not done"
grep -q ',failed: bad input,' "$csv" || fail "the broken study is not listed with its reason"
for d in "$out"/ST-*; do
  [ -f "$d/.motiontf-done.json" ] && [ -s "$d/loop-fig8c-motion-times-intensity.mp4" ] || fail "$d is not complete: $(ls -A "$d")"
done
# The study list names the input folders; the summary job removes it.
[ -z "$(find "$out/.slurm" -name studies.tsv)" ] || fail "the study list was left in $out/.slurm"
echo "slurm_test: passed"
