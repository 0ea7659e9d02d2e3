#!/bin/bash
# Seed corpora of the import fuzz targets, from the real series in the shared
# data and from the phantom's DICOM:
#   tools/fuzz/seeds.sh MOTIONTF_BINARY SHARED_DATA OUT
# OUT/dicom_file: single files (pydicom's test files, Sunnybrook frames, phantom frames).
# OUT/cine_folder: 2-8 files joined by the file separator of tests/fuzz/FuzzSupport.h.
set -euo pipefail
motiontf=$1 shared=$2 out=$3
here=$(cd "$(dirname "$0")" && pwd)
separator=$'\n--motiontf-file--\n'
mkdir -p "$out/dicom_file" "$out/cine_folder"
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT

join() {  # join FILE... > OUT
  local first=1
  for f in "$@"; do
    [ $first = 1 ] || printf '%s' "$separator"
    cat "$f"; first=0
  done
}

# The phantom: 2 slices x 4 phases of 32 x 32.
"$motiontf" phantom "$here/tiny-cine.json" --out "$scratch/phantom" > /dev/null 2>&1
phantom=("$scratch"/phantom/dicom/*.dcm)
cp "${phantom[0]}" "$out/dicom_file/phantom-first.dcm"
join "${phantom[@]}" > "$out/cine_folder/phantom-2x4"
join "${phantom[@]:0:4}" > "$out/cine_folder/phantom-1x4"
join "${phantom[0]}" "${phantom[4]}" > "$out/cine_folder/phantom-2x1"

# pydicom's test files: many transfer syntaxes, odd encodings, DICOMDIRs.
if [ -d "$shared/pydicom_testfiles" ]; then
  n=0
  while IFS= read -r -d '' f; do
    n=$((n + 1))
    cp "$f" "$out/dicom_file/pydicom-$n-$(basename "$f")"
  done < <(find "$shared/pydicom_testfiles" -type f ! -name '*.md' ! -name '*.txt' -size -600k -print0 | sort -z)
fi

# Sunnybrook: instance i is slice (i-1)/20, phase (i-1)%20. Two slices x four phases,
# and one slice x two phases, of each patient.
for patient in "$shared"/sunnybrook_scd_sax/final_data/dicoms/*/; do
  [ -d "$patient" ] || continue
  name=$(basename "$patient")
  cp "$patient/1.dcm" "$out/dicom_file/$name-1.dcm"
  join "$patient"/{101,106,111,116,121,126,131,136}.dcm > "$out/cine_folder/$name-2x4"
  join "$patient"/{1,10}.dcm > "$out/cine_folder/$name-1x2"
done
echo "seeds: $(ls "$out/dicom_file" | wc -l) single files, $(ls "$out/cine_folder" | wc -l) folders in $out"
