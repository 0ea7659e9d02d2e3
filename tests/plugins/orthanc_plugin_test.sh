#!/bin/bash
# The Orthanc plugin in a real Orthanc (loopback, a scratch folder): a shared
# real series stored with storescu, the plugin's routes called with curl,
# the loop checked with ffprobe and against the workstation's own export of
# the same series, the work folder's copy of it checked for the patient's
# identity, the secondary capture with dciodvfy and found in
# Orthanc's listing of the study; bad requests and a killed render job leave
# Orthanc answering; a deleted study's copy leaves the work folder.
#   orthanc_plugin_test.sh MOTIONTF_BINARY PLUGIN SHARED_DATA
set -uo pipefail
bin=$(realpath "$1") plugin=$(realpath "$2") data=$3
real="$data/sunnybrook_scd_sax/final_data/dicoms/SCD0000101"
single="$data/pydicom_testfiles/src/pydicom/data/test_files/MR_small.dcm"
[ -d "$real" ] || { echo "SKIP: $real is not here"; exit 77; }
fail() { echo "FAIL: $*" >&2; [ -n "${scratch:-}" ] && tail -n 20 "$scratch/orthanc.log" >&2; exit 1; }
for tool in /usr/sbin/Orthanc storescu curl ffprobe ffmpeg dciodvfy; do command -v "$tool" > /dev/null || fail "$tool is not installed"; done
scratch=$(mktemp -d)
orthanc_pid=0
trap '[ "$orthanc_pid" != 0 ] && kill "$orthanc_pid" 2> /dev/null && wait "$orthanc_pid" 2> /dev/null; rm -rf "$scratch"' EXIT
port() { /usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
http=$(port) dicom=$(port)
url="http://127.0.0.1:$http"
mkdir -p "$scratch/db"
cat > "$scratch/orthanc.json" <<CONF
{ "Name": "motiontf-plugin-test", "StorageDirectory": "$scratch/db", "IndexDirectory": "$scratch/db",
  "HttpPort": $http, "DicomPort": $dicom, "DicomAet": "ORTHANC", "RemoteAccessAllowed": false,
  "AuthenticationEnabled": false, "HttpDescribeErrors": true, "DicomAlwaysAllowStore": true,
  "Plugins": ["$plugin"],
  "MotionTF": { "Executable": "$bin", "WorkDirectory": "$scratch/work", "Workers": 2 } }
CONF
# A series copy left by a plugin that stored instances as they came: removed at start.
mkdir -p "$scratch/work/series/an-old-series/0000000000000000"
cp "$(ls "$real"/*.dcm | head -n 1)" "$scratch/work/series/an-old-series/0000000000000000/"
touch "$scratch/work/series/an-old-series/0000000000000000/.complete"
/usr/sbin/Orthanc --logfile="$scratch/orthanc.log" "$scratch/orthanc.json" > /dev/null 2>&1 &
orthanc_pid=$!
for _ in $(seq 150); do curl -sf "$url/system" > /dev/null && break; sleep 0.2; done
curl -sf "$url/plugins/motiontf" > /dev/null || fail "Orthanc did not load the plugin"
[ -e "$scratch/work/series/an-old-series/0000000000000000" ] && fail "the plugin kept a series copy not known to be de-identified"

echo "== store the real series with storescu"
storescu --scan-directories -aec ORTHANC 127.0.0.1 "$dicom" "$real" > "$scratch/storescu.log" 2>&1 || fail "storescu failed: $(tail -n 3 "$scratch/storescu.log")"
series=$(curl -sf "$url/series" | /usr/bin/python3 -c 'import json, sys; print(json.load(sys.stdin)[0])')
study=$(curl -sf "$url/series/$series" | /usr/bin/python3 -c 'import json, sys; print(json.load(sys.stdin)["ParentStudy"])')

echo "== info"
curl -sf "$url/motiontf/series/$series/info" -o "$scratch/info.json" || fail "info did not answer 200"
/usr/bin/python3 - "$scratch/info.json" <<'PY' || fail "info does not describe the cine: $(head -c 400 "$scratch/info.json")"
import json, sys
j = json.load(open(sys.argv[1]))["motiontf"]
s = j["loaded"]["size"]
assert (s["columns"], s["rows"], s["slicePositions"], s["phases"]) == (256, 256, 12, 20), s
assert j["loaded"]["studyLabel"].startswith("ST-"), j["loaded"]
assert "SCD0000101" not in json.dumps(j), "the patient ID is in the answer"
PY

echo "== four loops at once: one motion, the workstation's frames"
curls=()
for k in 1 2 3 4; do
  curl -s -o "$scratch/loop-$k.apng" -w "%{http_code}" "$url/motiontf/series/$series/loop?format=apng&size=128x128&design=fig8c-motion-times-intensity" > "$scratch/code-$k" &
  curls+=($!)
done
wait "${curls[@]}"
for k in 1 2 3 4; do [ "$(cat "$scratch/code-$k")" = 200 ] || fail "loop request $k answered $(cat "$scratch/code-$k")"; done
jobs=$(curl -sf "$url/motiontf/jobs")
computed=$(echo "$jobs" | /usr/bin/python3 -c 'import json, sys; print(json.load(sys.stdin)["motionComputed"])')
[ "$computed" = 1 ] || fail "four concurrent requests computed the motion $computed times: $jobs"
MOTIONTF_CACHE_DIR="$scratch/local-cache" "$bin" export "$real" --design fig8c-motion-times-intensity --size 128 128 \
  --out "$scratch/workstation.apng" > /dev/null 2>&1 || fail "the workstation's export failed"
ffmpeg -v error -i "$scratch/workstation.apng" -f framemd5 - > "$scratch/workstation.md5"
[ "$(grep -vc '^#' "$scratch/workstation.md5")" = 20 ] || fail "the workstation's loop does not have 20 frames"
for k in 1 2 3 4; do
  ffmpeg -v error -i "$scratch/loop-$k.apng" -f framemd5 - > "$scratch/loop-$k.md5"
  diff -q <(grep -v '^#' "$scratch/workstation.md5") <(grep -v '^#' "$scratch/loop-$k.md5") > /dev/null \
    || fail "the plugin's frames (request $k) differ from the workstation's"
done

echo "== the plugin's work folder holds the series without the patient's identity"
cached=$(find "$scratch/work" -name '*.dcm' | wc -l)
[ "$cached" = 240 ] || fail "the work folder holds $cached instances, not the series' 240"
for f in $(find "$scratch/work" -name '*.dcm' | sort | sed -n '1p;120p;240p'); do
  dcmdump +P PatientName +P PatientID +P PatientBirthDate "$f" 2> /dev/null | grep -q "SCD0000101" && fail "$f still names the patient: $(dcmdump +P PatientName +P PatientID "$f")"
  dcmdump +P SeriesInstanceUID "$f" | grep -q "$(dcmdump +P SeriesInstanceUID "$(ls "$real"/*.dcm | head -n 1)" | sed 's/.*\[\(.*\)\].*/\1/')" \
    || fail "$f lost the series' UID"
done

echo "== an MP4 loop, checked by ffprobe"
curl -sf -o "$scratch/loop.mp4" "$url/motiontf/series/$series/loop?format=mp4&size=256x256&beats=2" || fail "the mp4 loop failed"
codec=$(ffprobe -v error -select_streams v:0 -show_entries stream=codec_name,width,height -of csv=p=0 "$scratch/loop.mp4")
frames=$(ffprobe -v error -count_frames -select_streams v:0 -show_entries stream=nb_read_frames -of csv=p=0 "$scratch/loop.mp4")
[ "$codec" = "h264,256,256" ] || fail "the mp4 is $codec"
[ "$frames" = 40 ] || fail "two beats of 20 phases gave $frames frames"

echo "== the secondary capture, stored back into the study"
curl -sf -X POST -o "$scratch/sc.json" --data '{"size": "128x96", "design": "fig3a-intensity"}' "$url/motiontf/series/$series/secondary-capture" \
  || fail "the secondary capture failed"
new_series=$(/usr/bin/python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["series"])' "$scratch/sc.json")
curl -sf "$url/studies/$study" | /usr/bin/python3 -c 'import json, sys; s = json.load(sys.stdin)["Series"]; sys.exit(0 if sys.argv[1] in s and len(s) == 2 else 1)' "$new_series" \
  || fail "the new series $new_series is not in the study's listing"
[ "$(curl -sf "$url/patients" | /usr/bin/python3 -c 'import json, sys; print(len(json.load(sys.stdin)))')" = 1 ] || fail "the upload left a second patient behind"
instance=$(curl -sf "$url/series/$new_series" | /usr/bin/python3 -c 'import json, sys; print(json.load(sys.stdin)["Instances"][0])')
curl -sf -o "$scratch/sc.dcm" "$url/instances/$instance/file"
dciodvfy "$scratch/sc.dcm" > "$scratch/sc.dciodvfy" 2>&1
# The source series' own Study Instance UID has a leading zero in a component,
# which dciodvfy flags in the originals too; the copy must add nothing else.
dciodvfy "$(ls "$real"/*.dcm | head -n 1)" > "$scratch/source.dciodvfy" 2>&1
grep -q "Study Instance UID.*Leading zeroes" "$scratch/source.dciodvfy" || fail "the source no longer shows the UID dciodvfy flags"
errors=$(grep '^Error' "$scratch/sc.dciodvfy" | grep -v 'Study Instance UID.*Leading zeroes' | grep -v 'Dicom dataset contains invalid data values')
[ -z "$errors" ] || fail "dciodvfy: $errors"
dcmdump "$scratch/sc.dcm" > "$scratch/sc.dump" 2>&1
grep -q 'MultiframeTrueColorSecondaryCaptureImageStorage' "$scratch/sc.dump" || fail "the stored object is not a multi-frame secondary capture"
grep -q '\[NO\].*PatientIdentityRemoved' "$scratch/sc.dump" || fail "the copy in the study still says its identity was removed"
# The body's parameters, not the defaults (512x512, fig8c).
grep -q '(0028,0010) US 96 ' "$scratch/sc.dump" && grep -q '(0028,0011) US 128 ' "$scratch/sc.dump" \
  || fail "the capture is not the 128 x 96 asked for: $(grep -e '(0028,0010)' -e '(0028,0011)' "$scratch/sc.dump")"
grep -q 'fig3a-intensity\].*SeriesDescription' "$scratch/sc.dump" || fail "the capture is not of the design asked for: $(grep SeriesDescription "$scratch/sc.dump")"

echo "== the browser: the button in Orthanc Explorer and the player page"
curl -sf "$url/plugins/explorer.js" -o "$scratch/explorer.js" || fail "Orthanc serves no plugin extension of its explorer"
grep -q "motiontf-loop" "$scratch/explorer.js" || fail "the explorer has no motiontf button"
curl -sf "$url/motiontf/series/$series/player" -o "$scratch/player.html" || fail "the player page did not answer"
grep -q "<video" "$scratch/player.html" && grep -q "$series" "$scratch/player.html" || fail "the player page has no video for the series"
curl -sf -o "$scratch/loop.webm" "$url/motiontf/series/$series/loop?format=webm&size=128x128" || fail "the player's WebM loop failed"
[ "$(ffprobe -v error -select_streams v:0 -show_entries stream=codec_name -of csv=p=0 "$scratch/loop.webm")" = vp9 ] || fail "the player's loop is not VP9"

echo "== bad requests get a status and a sentence"
expect() {  # expect STATUS METHOD PATH [BODY]
  local body code
  code=$(curl -s -X "$2" -o "$scratch/answer" -w "%{http_code}" ${4:+--data "$4"} "$url$3")
  body=$(cat "$scratch/answer")
  [ "$code" = "$1" ] || fail "$2 $3 answered $code, not $1: $body"
  echo "$body" | grep -q '"error"' || fail "$2 $3 gave no sentence: $body"
  echo "  $code $3: $(echo "$body" | /usr/bin/python3 -c 'import json, sys; print(json.load(sys.stdin)["error"])')"
}
expect 404 GET "/motiontf/series/0000-no-such-series/loop"
expect 400 GET "/motiontf/series/$series/loop?design=..%2F..%2Fetc%2Fpasswd"
expect 400 GET "/motiontf/series/$series/loop?design=no-such-design&size=64x64"
expect 400 GET "/motiontf/series/$series/loop?size=99999x2"
expect 400 GET "/motiontf/series/$series/loop?format=gif"
expect 400 GET "/motiontf/series/$series/loop?sise=64x64"
expect 400 POST "/motiontf/series/$series/secondary-capture" 'size=64x64'
expect 400 POST "/motiontf/series/$series/secondary-capture" '{"size": "1x1"}'
expect 400 POST "/motiontf/series/$series/secondary-capture" '{"format": "mp4"}'
storescu -aec ORTHANC 127.0.0.1 "$dicom" "$single" > /dev/null 2>&1 || fail "storescu of one MR image failed"
single_series=$(curl -sf "$url/series" | /usr/bin/python3 -c 'import json, sys; print("\n".join(json.load(sys.stdin)))' | grep -v -e "$series" -e "$new_series" | head -n 1)
expect 400 GET "/motiontf/series/$single_series/loop?size=64x64"
grep -q "refused\.\"" "$scratch/answer" && fail "the refusal of a single image does not say why: $(cat "$scratch/answer")"
grep -q "$scratch" "$scratch/answer" && fail "an answer names the plugin's work folder: $(cat "$scratch/answer")"

echo "== a render job killed halfway"
curl -s -o "$scratch/killed" -w "%{http_code}" "$url/motiontf/series/$series/loop?format=mp4&size=1024x1024&beats=4&design=fig3a-intensity" > "$scratch/killed-code" &
curl_pid=$!
pid=""
for _ in $(seq 300); do
  pid=$(curl -sf "$url/motiontf/jobs" | /usr/bin/python3 -c 'import json, sys; j = [x["pid"] for x in json.load(sys.stdin)["jobs"] if x["pid"]]; print(j[0] if j else "")')
  [ -n "$pid" ] && break
  sleep 0.1
done
[ -n "$pid" ] || fail "the long render never showed as a job"
sleep 0.5
kill -KILL "$pid"
wait $curl_pid
[ "$(cat "$scratch/killed-code")" = 500 ] || fail "the killed job answered $(cat "$scratch/killed-code")"
grep -q "killed" "$scratch/killed" || fail "the killed job's answer does not say so: $(cat "$scratch/killed")"
curl -sf "$url/system" > /dev/null || fail "Orthanc stopped answering /system after the killed job"
kill -0 "$orthanc_pid" || fail "Orthanc died"
curl -sf -o /dev/null "$url/motiontf/series/$series/loop?format=apng&size=64x64" || fail "a request after the killed job failed"
[ -z "$(ls "$scratch/work/tmp")" ] || fail "requests left temporaries: $(ls "$scratch/work/tmp")"
echo "== a series that changes is read again"
before=$(ls "$scratch/work/series/$series")
victim=$(curl -sf "$url/series/$series" | /usr/bin/python3 -c 'import json, sys; print(json.load(sys.stdin)["Instances"][0])')
curl -sf -X DELETE "$url/instances/$victim" > /dev/null || fail "the instance could not be deleted"
curl -s -o /dev/null "$url/motiontf/series/$series/info"
after=$(ls "$scratch/work/series/$series")
[ "$(echo "$after" | wc -l)" = 1 ] && [ "$after" != "$before" ] || fail "the changed series was not read again (before $before, after $after)"
[ "$(ls "$scratch/work/series/$series/$after" | wc -l)" = 239 ] || fail "the new version does not hold the 239 remaining instances"
echo "== a study deleted from Orthanc leaves the work folder"
[ -d "$scratch/work/series/$series" ] || fail "the series' copy is not in the work folder"
curl -sf -X DELETE "$url/studies/$study" > /dev/null || fail "the study could not be deleted"
for _ in $(seq 100); do [ -d "$scratch/work/series/$series" ] || break; sleep 0.1; done
[ -d "$scratch/work/series/$series" ] && fail "the deleted study's series is still copied in the work folder"
[ -d "$scratch/work/series/$single_series" ] || fail "a series still in Orthanc lost its copy"
echo "orthanc_plugin_test: passed"
