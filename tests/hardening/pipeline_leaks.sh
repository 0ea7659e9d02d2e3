#!/bin/bash
# LeakSanitizer over one phantom study's whole path in an ASan build: the
# phantom written as DICOM, imported, its motion computed, and its cycle
# rendered and composed through the chain of flow - once on the CPU
# reference (nothing but our code and the libraries under it) and once on
# the OpenCL device. Any leak fails the run; tools/lsan.supp would name leaks
# forgiven inside libraries we do not build (it names none).
#   pipeline_leaks.sh MOTIONTF_BINARY SUPPRESSIONS
set -euo pipefail
bin=$1 suppressions=$2
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
export ASAN_OPTIONS="detect_leaks=1:exitcode=23"
export LSAN_OPTIONS="suppressions=$suppressions:print_suppressions=0"
cat > "$scratch/scene.json" <<'SCENE'
{ "version": 1, "name": "leak-check", "seed": 5,
  "grid": { "size": [48, 48, 4], "spacingMm": [3.0, 3.0, 8.0], "phases": 4, "rrIntervalMs": 800 },
  "anatomy": { "leftVentricle": { "ejectionFraction": 0.6, "twistDeg": 8 } }, "effects": [] }
SCENE
run() {
  echo "== $*"
  "$@" > "$scratch/last.log" 2>&1 || { status=$?; cat "$scratch/last.log"; echo "pipeline_leaks: '$*' exited $status"; exit 1; }
}
run "$bin" phantom "$scratch/scene.json" --out "$scratch/phantom"
for device in none auto; do
  export MOTIONTF_OPENCL_DEVICE=$device MOTIONTF_CACHE_DIR="$scratch/cache-$device"  # each pass computes its own motion
  run "$bin" info --load "$scratch/phantom/dicom"
  run "$bin" flow "$scratch/phantom/dicom" --out "$scratch/flow-$device"
  run "$bin" render "$scratch/phantom/dicom" --design fig8c-motion-times-intensity --size 96 96 --cine "$scratch/cine-$device"
  run "$bin" render "$scratch/phantom/dicom" --design fig3c-motion --phase 2 --size 96 96 --out "$scratch/frame-$device.png"
done
echo "pipeline_leaks: no leaks"
