#!/usr/bin/env bash
# A cohort on a Slurm cluster as one job array: task i runs `motiontf process`
# on study i (found as `motiontf batch --list` finds them), and a last job,
# once every task has ended, writes OUT/summary.csv with `motiontf summarise`.
#
#   workflow/slurm-array.sh [--wait] [--sbatch "OPTIONS"] OUT FOLDER... [-- PROCESS_OPTIONS...]
#
#   workflow/slurm-array.sh /data/cohort-out /data/cohort -- --design fig8c-motion-times-intensity --size 512 512
#
# OUT must be on a file system the nodes share. Prints the array's job ID and
# the summary job's. --wait returns once the summary is written; a task that
# failed shows as FAILED in sacct, and its study as failed in summary.csv.
# MOTIONTF names the executable (default: motiontf on PATH); the job's
# environment is the submitter's (sbatch --export=ALL). OUT/.slurm (the
# jobs' logs, and while the array runs its study list, which names the input
# folders) is readable by its owner only; the summary job removes the list.
set -euo pipefail

wait_flag=()
sbatch_options=()
while [ $# -gt 0 ]; do
  case "$1" in
  --wait) wait_flag=(--wait); shift ;;
  --sbatch) read -r -a sbatch_options <<<"$2"; shift 2 ;;
  *) break ;;
  esac
done
[ $# -ge 2 ] || { echo "usage: $0 [--wait] [--sbatch \"OPTIONS\"] OUT FOLDER... [-- PROCESS_OPTIONS...]" >&2; exit 2; }
out=$(realpath -m "$1"); shift
folders=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do folders+=("$1"); shift; done
[ "${1:-}" = "--" ] && shift
process_options=("$@")
[ ${#process_options[@]} -gt 0 ] || process_options=(--design fig8c-motion-times-intensity)

motiontf=$(command -v "${MOTIONTF:-motiontf}") || { echo "slurm-array: ${MOTIONTF:-motiontf} not found" >&2; exit 2; }
here=$(cd "$(dirname "$0")" && pwd)
jobs="$out/.slurm"
mkdir -p "$jobs"
chmod 0700 "$jobs"

# One line per study: label, folder, name (tab-separated); the options one
# per line. In a folder of this submission's own: an array still queued from
# an earlier submission keeps reading its own list.
submission=$(mktemp -d "$jobs/submission-XXXXXX")
"$motiontf" batch "${folders[@]}" --list --out "$out" | /usr/bin/python3 -c '
import json, sys
for s in json.load(sys.stdin):
    if any(c in v for v in (s["label"], s["folder"], s["name"]) for c in "\t\n"):
        sys.exit("slurm-array: a study folder whose name holds a tab or a line break cannot be listed: rename it")
    print("\t".join((s["label"], s["folder"], s["name"])))' >"$submission/studies.tsv"
printf '%s\n' "${process_options[@]}" >"$submission/options"
count=$(wc -l <"$submission/studies.tsv")
[ "$count" -gt 0 ] || { echo "slurm-array: no studies below ${folders[*]}" >&2; exit 2; }

array=$(sbatch --parsable --export=ALL,MOTIONTF="$motiontf" --job-name=motiontf-process --array="0-$((count - 1))" \
  --output="$jobs/process-%A_%a.log" "${sbatch_options[@]}" "$here/slurm-task.sh" "$submission" "$out")
array=${array%%;*}
summary=$(sbatch --parsable "${wait_flag[@]}" --export=ALL --job-name=motiontf-summary --dependency="afterany:$array" \
  --output="$jobs/summary-%j.log" "${sbatch_options[@]}" \
  --wrap "$(printf '%q summarise %q; status=$?; rm -rf %q; exit $status' "$motiontf" "$out" "$submission")")
summary=${summary%%;*}
echo "array $array ($count studies), summary $summary"
