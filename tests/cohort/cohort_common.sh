# Shared by the cohort tests: small phantom studies (and a broken one) in a
# folder, and the checks both tests make of a cohort's summary.csv.
scene() {  # scene NAME SEED EJECTION_FRACTION NOISE_SNR
  local effects='[]'
  [ "$4" != 0 ] && effects="[ { \"type\": \"ricianNoise\", \"snr\": $4 } ]"
  cat <<SCENE
{ "version": 1, "name": "$1", "seed": $2,
  "grid": { "size": [64, 64, 6], "spacingMm": [3.0, 3.0, 8.0], "phases": 10, "rrIntervalMs": 900 },
  "anatomy": { "leftVentricle": { "ejectionFraction": $3, "twistDeg": 8 }, "rightVentricle": {} }, "effects": $effects }
SCENE
}

# make_phantoms BIN FOLDER NAME...: phantom studies FOLDER/NAME/dicom (with truth beside it).
make_phantoms() {
  local bin=$1 folder=$2 seed=3
  shift 2
  for name in "$@"; do
    seed=$((seed + 1))
    scene "$name" "$seed" "0.$((50 + seed))" "$([ $((seed % 2)) = 0 ] && echo 25 || echo 0)" > "$folder/$name.json"
    "$bin" phantom "$folder/$name.json" --out "$folder/$name" > /dev/null 2>&1 || fail "the phantom $name was not written"
    rm "$folder/$name.json"
  done
}

# make_broken DICOM_SOURCE FOLDER: DICOM files cut short, which no reader can use.
make_broken() {
  mkdir -p "$2"
  local k=0
  for f in "$1"/*.dcm; do
    head -c 900 "$f" > "$2/cut-$k.dcm"
    k=$((k + 1))
    [ $k -ge 3 ] && break
  done
}

fail() { echo "FAIL: $*" >&2; exit 1; }

# csv_field CSV STUDY COLUMN: one cell of summary.csv.
csv_field() {
  /usr/bin/python3 - "$@" <<'PY'
import csv, sys
rows = {r["study"]: r for r in csv.DictReader(open(sys.argv[1]))}
print(rows.get(sys.argv[2], {}).get(sys.argv[3], "(no row)"))
PY
}

# The columns that must agree between two runs over the same studies (not
# the timings, nor whether the motion came from the cache).
comparable_csv() {
  /usr/bin/python3 - "$1" <<'PY'
import csv, sys
for r in csv.DictReader(open(sys.argv[1])):
    print(",".join(v for k, v in r.items() if not k.startswith("seconds_") and k != "motion_from_cache"))
PY
}
