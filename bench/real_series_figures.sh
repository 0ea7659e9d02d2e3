#!/usr/bin/env bash
# Real-series renders of the paper's designs at end-systole and end-diastole
# (the phases the expert contours mark), beside plain intensity, as one grid
# per patient: docs/render/real-<patient>-designs.png.
# Usage: bench/real_series_figures.sh [BUILD_DIR]
set -euo pipefail
BUILD=${1:-build}
DATA=${MOTIONTF_SHARED_DATA:-$(dirname "$0")/../../shared/data}
OUT=docs/render
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
DESIGNS=(fig3a-intensity fig3c-motion fig10-motion-red-green fig8c-motion-times-intensity)
# patient, end-systolic phase, end-diastolic phase (SOURCE.md of the data)
for spec in "SCD0000101 7 18" "SCD0000301 6 19"; do
  read -r p es ed <<<"$spec"
  d="$DATA/sunnybrook_scd_sax/final_data/dicoms/$p"
  [ -d "$d" ] || { echo "($p not found under $DATA)"; continue; }
  for phase in "$es" "$ed"; do
    for design in "${DESIGNS[@]}"; do
      "$BUILD/gui/motiontf" render "$d" --design "$design" --phase "$phase" --size 320 320 --out "$TMP/$p-$phase-$design.png" >/dev/null 2>&1
    done
  done
  /usr/bin/python3 - "$TMP" "$p" "$es" "$ed" "$OUT/real-$p-designs.png" "${DESIGNS[@]}" <<'PY'
import sys, cv2, numpy as np
tmp, p, es, ed, out, designs = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5], sys.argv[6:]
rows = []
for label, phase in (("end-systole", es), ("end-diastole", ed)):
    tiles = []
    for d in designs:
        im = cv2.imread(f"{tmp}/{p}-{phase}-{d}.png")
        cv2.putText(im, d, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        cv2.putText(im, f"{label} (phase {phase})", (6, 310), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(im)
    rows.append(np.hstack(tiles))
cv2.imwrite(out, np.vstack(rows))
PY
  echo "$OUT/real-$p-designs.png"
done
