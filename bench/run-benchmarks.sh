#!/usr/bin/env bash
# Runs every benchmark and prints Markdown for docs/BENCHMARKS.md, with the
# machine it ran on. Usage: bench/run-benchmarks.sh [BUILD_DIR]
set -euo pipefail
BUILD=${1:-build}
DATA=${MOTIONTF_SHARED_DATA:-$(dirname "$0")/../../shared/data}
echo "Machine: $(lscpu | sed -n 's/^Model name:[[:space:]]*//p') ($(nproc) cores), $(free -g | awk '/Mem:/{print $2}') GiB RAM, $(uname -sr)"
echo "Date: $(date -u +%Y-%m-%d)"
echo
echo "## DICOM import vs dcm2niix ($(dcm2niix -v 2>/dev/null | head -1 | tr -d '\n'))"
echo
SERIES=()
for s in SCD0000101 SCD0000301; do
  d="$DATA/sunnybrook_scd_sax/final_data/dicoms/$s"
  [ -d "$d" ] && SERIES+=("$d")
done
if [ ${#SERIES[@]} -eq 0 ]; then echo "(real data not found under $DATA)"; else "$BUILD/bench/bench_import" --repeat 9 "${SERIES[@]}"; fi
echo
echo "## Phantom generation (256 x 256 x 12 x 25)"
echo
"$BUILD/bench/bench_phantom" 3
echo
echo "## Flow accuracy vs time (OpenCL: $("$BUILD/gui/motiontf" info --device | head -1))"
echo
"$BUILD/bench/flow_accuracy" --csv docs/flow/flow_accuracy.csv
/usr/bin/python3 bench/plot_flow_accuracy.py docs/flow/flow_accuracy.csv docs/flow/flow_accuracy.png
echo
echo "## Motion on real hearts: expert contours carried through the fields"
echo
"$BUILD/bench/contour_bench" --csv docs/flow/contour_propagation.csv
bench/real_series_figures.sh "$BUILD"
echo
echo "## Ray casting vs VTK and heart visibility"
echo
xvfb-run -a "$BUILD/bench/render_bench" --out docs/render
echo
echo "## Temporal coherence (chain of flow)"
echo
"$BUILD/bench/compose_bench" --out docs/compose
"$BUILD/bench/compose_bench" --scene distractors --out docs/compose
/usr/bin/python3 bench/plot_flicker.py docs/compose/flicker.csv docs/compose/flicker.png
echo
echo "## Viewer: TF edit to updated frame (512 x 512 viewport)"
echo
xvfb-run -a -s "-screen 0 1600x1000x24" "$BUILD/bench/viewer_latency" --edits 24
