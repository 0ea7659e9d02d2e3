#!/usr/bin/env bash
# motiontf --demo, both ways: without a display (one line, an image whose
# path it prints) and in a window under Xvfb (a screenshot of the playing
# 2 x 2 comparison). Images are checked by OpenCV (Debian's python3-opencv).
set -euo pipefail
BIN=$1
OUT=$2
mkdir -p "$OUT"
export MOTIONTF_CACHE_DIR="$OUT/cache"
line=$(env -u DISPLAY -u WAYLAND_DISPLAY "$BIN" --demo --demo-image "$OUT/demo-headless.png")
echo "$line"
[ "$(printf '%s\n' "$line" | wc -l)" -eq 1 ] || { echo "expected one line"; exit 1; }
case "$line" in "No display: rendered the demo comparison"*"$OUT/demo-headless.png") ;; *) echo "unexpected: $line"; exit 1 ;; esac
xvfb-run -a -s "-screen 0 1600x1000x24" "$BIN" --demo --quit-after-ms 20000 --screenshot "$OUT/demo-window.png"
/usr/bin/python3 - "$OUT/demo-headless.png" "$OUT/demo-window.png" <<'PY'
import sys, cv2
for path, viewport in ((sys.argv[1], None), (sys.argv[2], (355, 30, 1270, 770))):
    img = cv2.imread(path)
    assert img is not None, path
    if viewport:
        x0, y0, x1, y1 = viewport
        img = img[y0:y1, x0:x1]
    h, w = img.shape[:2]
    for qy in range(2):
        for qx in range(2):
            q = cv2.cvtColor(img[qy * h // 2:(qy + 1) * h // 2, qx * w // 2:(qx + 1) * w // 2], cv2.COLOR_BGR2GRAY)
            lit = int((q > 40).sum())
            assert lit > 500, f"{path}: quadrant {qy},{qx} has only {lit} lit pixels"
    print(path, "ok: all four tiles drawn")
PY
