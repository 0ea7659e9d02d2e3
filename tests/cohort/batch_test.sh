#!/bin/bash
# Cohort runs on one machine: `motiontf process` is idempotent, `motiontf
# batch` runs a folder of studies (phantoms, a broken study, a copy of a
# real series) and survives being killed halfway, and Snakemake over the
# same folder gives the same summaries.
#   batch_test.sh MOTIONTF_BINARY SOURCE_DIR SHARED_DATA
set -uo pipefail
bin=$(realpath "$1") source=$(realpath "$2") data=$3
. "$source/tests/cohort/cohort_common.sh"
real="$data/sunnybrook_scd_sax/final_data/dicoms/SCD0000101"
[ -d "$real" ] || { echo "SKIP: $real is not here"; exit 77; }
command -v snakemake > /dev/null || fail "snakemake is not installed (tools/install-deps.sh installs it)"
command -v ffprobe > /dev/null || fail "ffprobe is not installed"
scratch=$(mktemp -d)
trap '[ "$batch_pid" != 0 ] && kill -KILL -- -$batch_pid 2> /dev/null; rm -rf "$scratch"' EXIT
batch_pid=0
export MOTIONTF_CACHE_DIR="$scratch/cache" HOME="$scratch/home"
studies="$scratch/studies" out="$scratch/out"
mkdir -p "$studies" "$HOME"
make_phantoms "$bin" "$studies" heart-a heart-b heart-c
make_broken "$real" "$studies/broken"
cp -r "$real" "$studies/SCD0000101"   # named as it came: the folder name is the patient ID
real_label=$("$bin" batch "$studies" --list | /usr/bin/python3 -c 'import json, sys; print(next(s["label"] for s in json.load(sys.stdin) if s["name"] == "SCD0000101"))')
options=(--design fig8c-motion-times-intensity --design fig3a-intensity --size 128 128)

echo "== process: done, then up to date, then redone when a parameter changes"
"$bin" process "$studies/heart-a/dicom" "${options[@]}" --out "$scratch/one" > "$scratch/p1.log" 2>&1 || fail "process exited $?: $(tail -n 3 "$scratch/p1.log")"
[ -f "$scratch/one/.motiontf-done.json" ] || fail "no done-marker after process"
first=$(stat -c %Y.%y "$scratch/one/.motiontf-done.json")
"$bin" process "$studies/heart-a/dicom" "${options[@]}" --out "$scratch/one" > "$scratch/p2.log" 2>&1 || fail "the rerun exited $?"
grep -q "up to date" "$scratch/p2.log" || fail "the rerun did not find the study up to date: $(cat "$scratch/p2.log")"
[ "$(stat -c %Y.%y "$scratch/one/.motiontf-done.json")" = "$first" ] || fail "the rerun rewrote the done-marker"
"$bin" process "$studies/heart-a/dicom" --design fig8c-motion-times-intensity --size 96 96 --out "$scratch/one" > "$scratch/p3.log" 2>&1 || fail "the changed run exited $?"
grep -q "up to date" "$scratch/p3.log" && fail "a changed size was taken as up to date"
[ "$(ls "$scratch/one" | grep -c '^loop-')" = 1 ] || fail "the redone study kept the old loops: $(ls "$scratch/one")"
"$bin" process "$studies/broken" "${options[@]}" --out "$scratch/bad" > "$scratch/p4.log" 2>&1
code=$?
[ $code = 2 ] || fail "a broken study exited $code, not 2 (bad input)"
grep -q '"failed: bad input"' "$scratch/bad/summary.json" || fail "the broken study's summary does not say bad input"
[ -f "$scratch/bad/.motiontf-done.json" ] && fail "a failed study got a done-marker"
"$bin" process "$studies/heart-a/dicom" --design no-such-design --out "$scratch/bad-design" > /dev/null 2>&1
[ $? = 2 ] || fail "an unknown design did not exit 2"
# A mistyped request over a finished result is refused and leaves it as it was.
"$bin" process "$studies/heart-a/dicom" --design fig8c-motion-times-intnsity --size 96 96 --out "$scratch/one" > "$scratch/p6.log" 2>&1
[ $? = 2 ] || fail "a mistyped design over a finished result did not exit 2"
[ -f "$scratch/one/.motiontf-done.json" ] && [ "$(ls "$scratch/one" | grep -c '^loop-')" = 1 ] || fail "a mistyped design removed a finished result: $(ls -a "$scratch/one")"
grep -q "was left as it was" "$scratch/p6.log" || fail "the refusal did not say the result was kept: $(cat "$scratch/p6.log")"
touch "$scratch/a-file"
"$bin" process "$studies/heart-a/dicom" "${options[@]}" --out "$scratch/a-file/out" > "$scratch/p5.log" 2>&1
code=$?
[ $code = 2 ] || fail "an output folder that cannot be made exited $code, not 2 (refused before any work): $(cat "$scratch/p5.log")"
grep -q "a-file is a file, not a folder" "$scratch/p5.log" || fail "the refusal did not say why: $(cat "$scratch/p5.log")"
mkdir -p "$scratch/foreign" && touch "$scratch/foreign/keep.txt"
"$bin" process "$studies/heart-a/dicom" "${options[@]}" --out "$scratch/foreign" > /dev/null 2>&1
[ $? = 2 ] && [ -f "$scratch/foreign/keep.txt" ] || fail "process replaced a folder it did not write"

echo "== batch, killed halfway"
setsid "$bin" batch "$studies" "${options[@]}" --out "$out" --jobs 2 > "$scratch/b1.log" 2>&1 &
batch_pid=$!
# Halfway: some studies finished, the real series (the longest) not yet.
for _ in $(seq 600); do
  done_now=$(ls "$out"/*/.motiontf-done.json 2> /dev/null | wc -l)
  real_done=$(ls "$out/$real_label/summary.json" 2> /dev/null | wc -l)
  [ "$done_now" -ge 1 ] && [ "$real_done" = 0 ] && break
  [ "$real_done" != 0 ] && break
  sleep 0.1
done
[ "$real_done" = 0 ] || { cat "$scratch/b1.log"; fail "the real series finished before the batch could be killed halfway"; }
kill -KILL -- -$batch_pid
wait $batch_pid 2> /dev/null
batch_pid=0
before=()
for m in "$out"/*/.motiontf-done.json; do before+=("$m $(stat -c %Y.%y "$m")"); done
echo "killed with ${#before[@]} of 5 studies done"
[ ${#before[@]} -ge 1 ] && [ ${#before[@]} -lt 4 ] || fail "the kill was not halfway (${#before[@]} studies done)"

echo "== batch, rerun"
"$bin" batch "$studies" "${options[@]}" --out "$out" --jobs 2 > "$scratch/b2.log" 2>&1
code=$?
cat "$scratch/b2.log"
[ $code = 1 ] || fail "the batch with a broken study exited $code, not 1"
for entry in "${before[@]}"; do
  m=${entry%% *}
  [ "$(stat -c %Y.%y "$m")" = "${entry#* }" ] || fail "the rerun redid a study that was done: $m"
  grep -q "$(basename "$(dirname "$m")"): up to date" "$scratch/b2.log" || fail "the rerun did not report $(basename "$(dirname "$m")") up to date"
done
csv="$out/summary.csv"
[ "$(($(wc -l < "$csv") - 1))" = 5 ] || fail "summary.csv has $(($(wc -l < "$csv") - 1)) rows, not 5: $(cat "$csv")"
[ "$(grep -c ',done,' "$csv")" = 4 ] || fail "not 4 studies done: $(cat "$csv")"
broken_row=$(grep ',failed: bad input,' "$csv") || fail "the broken study is not listed as bad input"
echo "$broken_row" | grep -q "cut-" || fail "the broken study's reason does not name its files: $broken_row"
leftovers=$(find "$out" -name '.*partial*')
[ -z "$leftovers" ] || fail "hidden temporaries left behind: $leftovers"
grep -rl "SCD0000101" "$out" && fail "the patient ID (the real series' folder name) was written into the results"
for d in "$out"/ST-*; do
  phases=$(csv_field "$csv" "$(basename "$d")" phases)
  for loop in "$d"/loop-*.mp4; do
    frames=$(ffprobe -v error -count_frames -select_streams v:0 -show_entries stream=nb_read_frames -of csv=p=0 "$loop")
    [ "$frames" = "$phases" ] || fail "$loop has $frames frames, not the study's $phases phases"
  done
  [ "$(ls "$d"/loop-*.mp4 | wc -l)" = 2 ] || fail "$d does not hold one loop per design"
done
for column in motion_mean_mm motion_peak_mm closure_mean_mm heart_rate_bpm; do
  for d in "$out"/ST-*; do
    v=$(csv_field "$csv" "$(basename "$d")" $column)
    /usr/bin/python3 -c "import sys, math; v = float(sys.argv[1]); sys.exit(0 if math.isfinite(v) and v >= 0 else 1)" "$v" 2> /dev/null \
      || fail "$(basename "$d"): $column is '$v'"
  done
done
# The real series moves: its peak motion is millimetres, not zero.
[ "$(csv_field "$csv" "$real_label" name)" = "(withheld)" ] || fail "the real series' name was not withheld"
grep -q ',heart-a/dicom,done,' "$csv" || fail "a phantom's name is not its folder: $(cat "$csv")"
/usr/bin/python3 -c "import sys; sys.exit(0 if 1 < float(sys.argv[1]) < 20 else 1)" "$(csv_field "$csv" "$real_label" motion_peak_mm)" \
  || fail "the real series' peak motion is $(csv_field "$csv" "$real_label" motion_peak_mm) mm"

# A batch with a mistyped design is refused once, and every finished study stays.
"$bin" batch "$studies" --design fig8c-motion-times-intnsity --out "$out" > "$scratch/b3.log" 2>&1
[ $? = 2 ] || fail "a batch with a mistyped design did not exit 2: $(cat "$scratch/b3.log")"
[ "$(ls "$out"/*/.motiontf-done.json | wc -l)" = 4 ] || fail "a batch with a mistyped design removed finished studies"

echo "== series folders of one study keep their names when another is added"
mkdir -p "$scratch/two"
for k in a b 0; do
  cp -r "$studies/heart-a/dicom" "$scratch/two-$k"
  dcmodify -nb -m "SeriesInstanceUID=2.25.$RANDOM$RANDOM$k" "$scratch/two-$k"/*.dcm > /dev/null 2>&1 || fail "dcmodify failed"
done
mv "$scratch/two-a" "$scratch/two/series-300"
labels() { "$bin" batch "$scratch/two" --list | /usr/bin/python3 -c 'import json, sys; print(" ".join(s["name"] + "=" + s["label"] for s in json.load(sys.stdin)))'; }
before=$(labels)  # the study's one series so far
mv "$scratch/two-b" "$scratch/two/series-7" && mv "$scratch/two-0" "$scratch/two/series-1"  # its next series, one found first
after=$(labels)
for entry in $before; do
  case " $after " in *" $entry "*) ;; *) fail "adding a series renamed $entry: $before -> $after" ;; esac
done
[ "$(echo "$after" | tr ' ' '\n' | cut -d= -f2 | sort -u | wc -l)" = 3 ] || fail "three series of one study share labels: $after"

echo "== a stack stored one series per slice, in a folder each, is one study"
# SCD0000101's files 1-20 are its first slice, 21-40 its second, and so on (SOURCE.md).
for k in $(seq 0 11); do
  folder="$scratch/stack/P/se$((100 + k))"
  mkdir -p "$folder"
  for n in $(seq $((k * 20 + 1)) $((k * 20 + 20))); do cp "$real/$n.dcm" "$folder/"; done
  dcmodify -nb -m "SeriesInstanceUID=2.25.$RANDOM$RANDOM$k" -m "SeriesNumber=$((100 + k))" "$folder"/*.dcm > /dev/null 2>&1 || fail "dcmodify failed"
done
# A localiser of the same study in another plane, in the folder that sorts
# first: it stays a study of its own, as every series folder of a store does.
mkdir -p "$scratch/stack/P/se001"
cp "$real/1.dcm" "$scratch/stack/P/se001/1.dcm"
dcmodify -nb -m "SeriesInstanceUID=2.25.$RANDOM$RANDOM" -m "SOPInstanceUID=2.25.$RANDOM$RANDOM$RANDOM" -m "SeriesNumber=1" \
  -m "ImageOrientationPatient=1\\0\\0\\0\\1\\0" "$scratch/stack/P/se001/1.dcm" > /dev/null 2>&1 || fail "dcmodify failed"
stack_list=$("$bin" batch "$scratch/stack" --list | /usr/bin/python3 -c 'import json, sys; print(" ".join(sorted(s["name"] for s in json.load(sys.stdin))))')
[ "$stack_list" = "P P/se001" ] || fail "the stack's twelve folders are not one study beside the localiser's: $stack_list"
"$bin" process "$scratch/stack/P" --design fig3a-intensity --size 64 64 --out "$scratch/stack-out" > "$scratch/stack.log" 2>&1 || fail "process of the stack exited $?: $(tail -n 3 "$scratch/stack.log")"
slices=$(/usr/bin/python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["geometry"]["slices"])' "$scratch/stack-out/summary.json")
[ "$slices" = 12 ] || fail "the stack was processed as $slices slices, not 12"
"$bin" batch "$scratch/stack/P" --out "$scratch/stack/P/results" --list > "$scratch/stack-in.log" 2>&1
rc=$?
[ $rc = 2 ] || fail "--out inside a stack's study exited $rc, not 2: $(cat "$scratch/stack-in.log")"
grep -q "put --out outside the study" "$scratch/stack-in.log" || fail "--out inside a stack's study was not refused in words: $(cat "$scratch/stack-in.log")"
echo "== Snakemake over the same folder"
snakemake -s "$source/workflow/Snakefile" --cores 2 --directory "$scratch/snake-work" \
  --config motiontf="$bin" studies="$studies" out="$scratch/out-snake" designs=fig8c-motion-times-intensity,fig3a-intensity size="128 128" \
  > "$scratch/snake.log" 2>&1 || { tail -n 30 "$scratch/snake.log"; fail "snakemake failed"; }
diff <(comparable_csv "$csv") <(comparable_csv "$scratch/out-snake/summary.csv") || fail "Snakemake's summaries differ from the batch's"
snake() { snakemake -s "$source/workflow/Snakefile" --cores 2 --directory "$scratch/snake-work" --config motiontf="$bin" studies="$studies" out="$scratch/out-snake" size="128 128" "$@"; }
snake designs=fig8c-motion-times-intensity,fig3a-intensity > "$scratch/snake2.log" 2>&1 || fail "snakemake failed the second time"
grep -q "Nothing to be done" "$scratch/snake2.log" || fail "Snakemake ran again with nothing changed: $(grep -c '^rule study:' "$scratch/snake2.log") study jobs"
# Other options make every study again; a study file touched makes that study again.
snake designs=fig3a-intensity > "$scratch/snake3.log" 2>&1 || { tail -n 30 "$scratch/snake3.log"; fail "snakemake failed with other designs"; }
[ "$(grep -c '^rule study:' "$scratch/snake3.log")" = "$(ls -d "$scratch/out-snake"/*/ | wc -l)" ] || fail "Snakemake did not make every study again for other designs: $(grep -c '^rule study:' "$scratch/snake3.log") jobs"
# A study file damaged, then restored: that study is made again each time
# (Snakemake compares the content of a newer input with what it recorded).
sleep 1.1  # and file times to the second
victim=$(find "$studies/heart-a" -type f -name '*.dcm' | head -n 1)
cp "$victim" "$scratch/victim.dcm"
head -c 1000 "$scratch/victim.dcm" > "$victim"
snake designs=fig3a-intensity > "$scratch/snake4.log" 2>&1 || { tail -n 30 "$scratch/snake4.log"; fail "snakemake failed after a study file was damaged"; }
[ "$(grep -c '^rule study:' "$scratch/snake4.log")" = 1 ] || fail "a damaged study file made $(grep -c '^rule study:' "$scratch/snake4.log") study jobs, not 1"
sleep 1.1
cp "$scratch/victim.dcm" "$victim"
snake designs=fig3a-intensity > "$scratch/snake5.log" 2>&1 || { tail -n 30 "$scratch/snake5.log"; fail "snakemake failed after a study file was restored"; }
[ "$(grep -c '^rule study:' "$scratch/snake5.log")" = 1 ] || fail "a restored study file made $(grep -c '^rule study:' "$scratch/snake5.log") study jobs, not 1"
echo "== summarise: a damaged summary is listed, a folder of studies is refused"
mkdir -p "$scratch/sum" && cp -r "$out"/ST-* "$scratch/sum/" && mkdir "$scratch/sum/broken" && echo '{' > "$scratch/sum/broken/summary.json"
"$bin" summarise "$scratch/sum" > /dev/null 2>&1 || fail "summarise failed on a damaged summary"
grep -q '^broken,,,unreadable,' "$scratch/sum/summary.csv" || fail "the damaged summary is not listed: $(cat "$scratch/sum/summary.csv")"
"$bin" summarise "$studies" > /dev/null 2>&1
[ $? = 2 ] || fail "summarise did not refuse a folder that holds no study's results"
[ -f "$studies/summary.csv" ] && fail "summarise wrote into a folder of studies"
echo "batch_test: passed"
