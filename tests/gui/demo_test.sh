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
# The window quits once the study, its motion and all four frames are shown
# (exit 3 if not within the deadline), and writes, beside the screenshot,
# each viewport's own frame (the pipeline's image, no overlays) and where
# each viewport sits in the window.
xvfb-run -a -s "-screen 0 1600x1000x24" "$BIN" --demo --quit-when-ready --quit-after-ms 240000 --screenshot "$OUT/demo-window.png"
/usr/bin/python3 - "$OUT/demo-headless.png" "$OUT/demo-window.png" <<'PY'
import json, sys, cv2, numpy as np
headless, window = sys.argv[1], sys.argv[2]
img = cv2.imread(headless)
assert img is not None, headless
h, w = img.shape[:2]
# Each tile's volume: within its annotations (the design and phase above, the
# scale bar, label and research mark below, the colour bar at the right).
th, tw = h // 2, w // 2
tiles = [cv2.cvtColor(img[qy * th + th // 8:(qy + 1) * th - th // 7, qx * tw:(qx + 1) * tw - tw // 8], cv2.COLOR_BGR2GRAY) > 40
         for qy in range(2) for qx in range(2)]
names = ["I", "gI", "mu", "mu*I"]
for name, lit in zip(names[:2], tiles[:2]):
    # The intensity designs show the whole scene: heart, chest wall, liver, spine.
    assert lit.sum() > 20000, f"{headless}: the {name} tile has only {int(lit.sum())} lit pixels"
for name, lit in zip(names[2:], tiles[2:]):
    # The motion designs show the heart alone: lit, much less than the whole
    # scene, and where the intensity design shows something too.
    assert lit.sum() > 2000, f"{headless}: the {name} tile has only {int(lit.sum())} lit pixels"
    assert lit.sum() < 0.3 * tiles[0].sum(), f"{headless}: the {name} tile lights {int(lit.sum())} pixels, as much as the whole scene"
    inside = (lit & tiles[0]).sum() / lit.sum()
    assert inside > 0.8, f"{headless}: only {inside:.2f} of the {name} tile's lit pixels lie where the I tile shows anything"
print(headless, "ok: all four tiles drawn, " + ", ".join(f"{n} {int(t.sum())}" for n, t in zip(names, tiles)) + " lit pixels")
base = window[:-len(".png")]
places = json.load(open(base + ".json"))
assert places["ready"], "the window was not ready"
shot = cv2.imread(window)
assert shot is not None, window
assert len(places["viewports"]) == 4, places
for i, r in enumerate(places["viewports"]):
    own = cv2.cvtColor(cv2.imread(f"{base}-viewport-{i}.png"), cv2.COLOR_BGR2GRAY)
    lit = own > 40
    # The viewport's own frame holds a volume (no overlay is drawn into it) ...
    assert lit.sum() > 500, f"viewport {i}: its own frame has only {int(lit.sum())} lit pixels"
    # ... and the window shows it where the viewport is: the screen's pixels are lit where the frame is.
    crop = cv2.cvtColor(shot[r["y"]:r["y"] + r["height"], r["x"]:r["x"] + r["width"]], cv2.COLOR_BGR2GRAY)
    if crop.shape != own.shape:
        crop = cv2.resize(crop, (own.shape[1], own.shape[0]), interpolation=cv2.INTER_NEAREST)
    shown = int(((crop > 20) & lit).sum())
    assert shown > 0.9 * lit.sum(), f"viewport {i}: {shown} of {int(lit.sum())} lit pixels of its frame are lit on screen"
    # ... and dark where the frame is dark, but for the overlays (a screenshot
    # that left the GL viewport out shows the window's grey there instead).
    dark = own < 10
    dark_shown = int(((crop < 20) & dark).sum())
    assert dark_shown > 0.8 * dark.sum(), f"viewport {i}: only {dark_shown} of {int(dark.sum())} dark pixels of its frame are dark on screen"
    # The orientation cube (the viewport's top-left corner) shows its letters:
    # light on a dark face, not one flat colour.
    w, h = r["width"], r["height"]
    corner = cv2.cvtColor(shot[r["y"]:r["y"] + int(0.22 * h), r["x"]:r["x"] + int(0.18 * w)], cv2.COLOR_BGR2GRAY)
    cube = corner[corner > 30]
    assert cube.size > 200, f"viewport {i}: no orientation cube in its top-left corner"
    spread = float(np.percentile(cube, 95) - np.percentile(cube, 5))
    assert spread > 60, f"viewport {i}: the orientation cube is one flat colour (spread {spread:.0f}): its letters do not show"
    print(f"viewport {i}: {int(lit.sum())} lit pixels in its frame, {shown} of them lit on screen; "
          f"{dark_shown} of {int(dark.sum())} dark ones dark; orientation cube spread {spread:.0f}")
print(window, "ok: all four viewports show their volumes and their orientation cubes")
PY
