#!/usr/bin/env bash
# Real-series renders of the paper's designs at end-systole and end-diastole
# (the phases the expert contours mark), beside plain intensity, as one grid
# per patient: docs/render/real-<patient>-designs.png.
# Usage: bench/real_series_figures.sh [BUILD_DIR [FINAL_DATA [PATIENT:ES:ED ...]]]
#   FINAL_DATA: a Sunnybrook final_data folder (default: the shared one);
#   PATIENT:ES:ED: a patient folder under FINAL_DATA/dicoms with its
#   end-systolic and end-diastolic phase indices (default: the shared two,
#   phases from their SOURCE.md; contour_bench prints them for any patient).
set -euo pipefail
BUILD=${1:-build}
DATA=${2:-${MOTIONTF_SHARED_DATA:-$(dirname "$0")/../../shared/data}/sunnybrook_scd_sax/final_data}
shift $(($# < 2 ? $# : 2))
SPECS=("$@")
[ ${#SPECS[@]} -gt 0 ] || SPECS=(SCD0000101:7:18 SCD0000301:6:19)
OUT=docs/render
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
DESIGNS=(fig3a-intensity fig3c-motion fig10-motion-red-green fig8c-motion-times-intensity)
for spec in "${SPECS[@]}"; do
  IFS=: read -r p es ed <<<"$spec"
  [[ -n "$p" && "$es" =~ ^[0-9]+$ && "$ed" =~ ^[0-9]+$ ]] || { echo "$spec: expected PATIENT:ES:ED, e.g. SCD0000101:7:18" >&2; exit 2; }
  d="$DATA/dicoms/$p"
  [ -d "$d" ] || { echo "($p not found under $DATA/dicoms)"; continue; }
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
