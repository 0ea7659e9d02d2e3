#!/usr/bin/env bash
# One task of workflow/slurm-array.sh: study number SLURM_ARRAY_TASK_ID of
# SUBMISSION/studies.tsv (that submission's own list) through `motiontf
# process` into OUT/<label>. A study the
# program refuses (exit 2, with its summary.json saying why) completes the task.
set -uo pipefail
submission=$1 out=$2
line=$(sed -n "$((SLURM_ARRAY_TASK_ID + 1))p" "$submission/studies.tsv")
IFS=$'\t' read -r label folder name <<<"$line"
mapfile -t options <"$submission/options"
"$MOTIONTF" process "$folder" --out "$out/$label" --name="$name" "${options[@]}"
code=$?
[ $code -eq 0 ] && exit 0
[ $code -eq 2 ] && [ -f "$out/$label/summary.json" ] && exit 0
exit $code
