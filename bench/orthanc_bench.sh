#!/usr/bin/env bash
# Time to the first loop through the Orthanc plugin: SCD0000101 stored in a
# fresh Orthanc (loopback, a scratch folder), then the loop requested cold
# (the plugin has neither the instances nor the motion), again (both
# cached), and four requests at once. Markdown for docs/BENCHMARKS.md.
#   bench/orthanc_bench.sh [BUILD_DIR]
set -euo pipefail
BUILD=$(realpath "${1:-build}")
DATA=${MOTIONTF_SHARED_DATA:-$(dirname "$0")/../../shared/data}
real="$DATA/sunnybrook_scd_sax/final_data/dicoms/SCD0000101"
scratch=$(mktemp -d)
pid=0
trap '[ "$pid" != 0 ] && kill "$pid" && wait "$pid"; rm -rf "$scratch"' EXIT
port() { /usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
http=$(port) dicom=$(port)
url="http://127.0.0.1:$http"
mkdir -p "$scratch/db"
cat > "$scratch/orthanc.json" <<CONF
{ "Name": "motiontf-bench", "StorageDirectory": "$scratch/db", "IndexDirectory": "$scratch/db", "HttpPort": $http, "DicomPort": $dicom,
  "RemoteAccessAllowed": false, "AuthenticationEnabled": false, "DicomAlwaysAllowStore": true,
  "Plugins": ["$BUILD/plugins/libmotiontf_orthanc.so"],
  "MotionTF": { "Executable": "$BUILD/gui/motiontf", "WorkDirectory": "$scratch/work", "Workers": 2 } }
CONF
/usr/sbin/Orthanc --logfile="$scratch/orthanc.log" "$scratch/orthanc.json" > /dev/null 2>&1 &
pid=$!
for _ in $(seq 150); do curl -sf "$url/system" > /dev/null && break; sleep 0.2; done
storescu --scan-directories -aec ORTHANC 127.0.0.1 "$dicom" "$real" > /dev/null 2>&1
series=$(curl -sf "$url/series" | /usr/bin/python3 -c 'import json, sys; print(json.load(sys.stdin)[0])')
loop="$url/motiontf/series/$series/loop?format=mp4&size=512x512&design=fig8c-motion-times-intensity"
t() { curl -sf -o /dev/null -w "%{time_total}" "$1"; }
cold=$(t "$loop")
cached=$(t "$loop")
start=$(date +%s.%N)
for k in 1 2 3 4; do curl -sf -o /dev/null "$loop&beats=$k" & done
wait $(jobs -p | grep -v "^$pid$") 2> /dev/null || true
four=$(/usr/bin/python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.2f}')" "$start" "$(date +%s.%N)")
ws() { /usr/bin/time -f "%e" -o "$scratch/ws.time" env MOTIONTF_CACHE_DIR="$scratch/ws-cache" "$BUILD/gui/motiontf" export "$real" \
  --design fig8c-motion-times-intensity --size 512 512 --out "$scratch/ws-$1.mp4" > /dev/null 2>&1; tail -n 1 "$scratch/ws.time"; }
ws_cold=$(ws cold)
ws_cached=$(ws cached)
computed=$(curl -sf "$url/motiontf/jobs" | /usr/bin/python3 -c 'import json, sys; print(json.load(sys.stdin)["motionComputed"])')
echo "Machine: $(lscpu | sed -n 's/^Model name:[[:space:]]*//p') ($(nproc) cores); $("$BUILD/gui/motiontf" info --device 2> /dev/null | head -n 1); Orthanc $(dpkg-query -W -f='${Version}' orthanc)"
echo
echo "| SCD0000101 through the Orthanc plugin, MP4 512², \`fig8c-motion-times-intensity\`, 1 beat (20 frames) | wall time |"
echo "|---|---|"
printf '| first loop, cold: 240 instances read de-identified through the REST API, motion computed, loop exported | %.2f s |\n' "$cold"
printf '| the same loop again: instances and motion cached | %.2f s |\n' "$cached"
printf '| beside it, the workstation: `motiontf export` of the same loop, motion not cached | %s s |\n' "$ws_cold"
printf '| the workstation, motion cached | %s s |\n' "$ws_cached"
printf '| four requests at once (1 to 4 beats), one series: served one after the other | %s s (motion computed %s time in all) |\n' "$four" "$computed"
