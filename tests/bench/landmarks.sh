#!/usr/bin/env bash
# percept's 68-point facial landmark locator against dlib 19.24, in one go:
#   train:  `percept train-landmarks` on the 870 HELEN training crops
#           (faces-helen-train-crops) in its four configurations, method
#           sdm (supervised-descent regression stages, the default), ccsm
#           (cascade of combined shape models), psm (one MRF level, no shape
#           model) and asm (independent best matches projected onto the shape
#           model); wall time of each training (TRAIN_THREADS threads).
#   locate: `percept landmarks` of each model on the 337 AFW test crops
#           (faces-afw-crops, same 256x256 crop protocol), THREADS threads,
#           ms/face = wall time of the whole command (model loading and face
#           detection included) / number of faces; and dlib's frontal face
#           detector + shape_predictor_68_face_landmarks.dat (Debian
#           libdlib-data) through tests/bench/landmarks_bench (one thread,
#           detection + prediction per face, decoding excluded; faces where
#           dlib's detector finds nothing get the crop protocol's landmark box,
#           centred with side 256/1.4 px, and are counted).
#   eval:   m_e = mean point error / ground-truth distance of points 36 and 45
#           (outer eye corners): median, mean, share > 0.1 (failures) per
#           method, and a cumulative error distribution PNG (m_e 0..0.2).
# Prints every step, then a block for docs/benchmarks.md (date, medians,
# failure shares, ms/face, ratios to dlib).
# Usage: tests/bench/landmarks.sh
#   env: CED (PNG path; default: the temporary folder, whose path is printed and
#        which is then kept) THREADS (1) TRAIN_THREADS (0 = all cores)
#        KEEP=1 keeps the temporary folder
# Needs libdlib-dev and libdlib-data (benchmark only: apt-get install -y
# libdlib-dev libdlib-data). Skips (exit 0) with a message when
# ../shared/datasets/2d/faces-helen-train-crops or faces-afw-crops is absent.
# Run it under the machine's lock: flock /tmp/percept-build.lock tests/bench/landmarks.sh
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
DATA="$ROOT/../shared/datasets/2d"
BUILD="$ROOT/build"
THREADS="${THREADS:-1}"
TRAIN_THREADS="${TRAIN_THREADS:-0}"
TRAIN="$DATA/faces-helen-train-crops"
TEST="$DATA/faces-afw-crops"
DLIB_MODEL="${DLIB_MODEL:-/usr/share/dlib/shape_predictor_68_face_landmarks.dat}"
if [ ! -d "$TRAIN" ] || [ ! -d "$TEST" ]; then
  echo "landmarks: shared face data not found in $DATA (needs faces-helen-train-crops/, faces-afw-crops/); skipped"
  exit 0
fi
NFACES="$(ls "$TEST"/*.jpg 2>/dev/null | wc -l)"
[ "$NFACES" -gt 0 ] || { echo "landmarks: no images in $TEST; skipped"; exit 0; }
[ -f "$BUILD/build.ninja" ] || { echo "configure the build first (cmake -S . -B build -G Ninja)"; exit 1; }
TMP="$(mktemp -d)"
if [ -n "${KEEP:-}" ] || [ -z "${CED:-}" ]; then echo "keeping $TMP"; else trap 'rm -rf "$TMP"' EXIT; fi
CED="${CED:-$TMP/landmarks_ced.png}"
if [ ! -f "$DLIB_MODEL" ] && [ -f "$DLIB_MODEL.bz2" ]; then
  bzip2 -dc "$DLIB_MODEL.bz2" > "$TMP/shape_predictor_68_face_landmarks.dat"
  DLIB_MODEL="$TMP/shape_predictor_68_face_landmarks.dat"
fi
[ -f "$DLIB_MODEL" ] || { echo "landmarks: $DLIB_MODEL not found (apt-get install -y libdlib-dev libdlib-data)"; exit 1; }
# The caller normally holds the machine's build lock already (see above).
cmake --build "$BUILD" --target percept landmarks_bench -- -j2 >"$TMP/build.log" 2>&1 || {
  tail -20 "$TMP/build.log"
  echo "building percept / landmarks_bench failed (landmarks_bench needs dlib: apt-get install -y libdlib-dev)"; exit 1; }
PERCEPT="$BUILD/apps/percept/percept"
BENCH="$BUILD/tests/bench/landmarks_bench"
now() { date +%s.%N; }

echo "== landmarks: $(date -u +%F), $(nproc) cores, train $(ls "$TRAIN"/*.jpg | wc -l) HELEN crops" \
     "(train threads $TRAIN_THREADS), test $NFACES AFW crops (threads $THREADS)"
: > "$TMP/times.txt"
for m in sdm ccsm psm asm; do
  printf 'method: %s\n' "$m" > "$TMP/$m.yaml"
  t0=$(now)
  "$PERCEPT" train-landmarks --images "$TRAIN" --out "$TMP/$m.model" --config "$TMP/$m.yaml" \
    --threads "$TRAIN_THREADS" > "$TMP/train_$m.log" 2>&1 || { cat "$TMP/train_$m.log"; echo "training $m failed"; exit 1; }
  t1=$(now)
  tail -3 "$TMP/train_$m.log" | sed "s/^/  [train $m] /"
  mkdir -p "$TMP/pred_$m"
  "$PERCEPT" landmarks --model "$TMP/$m.model" --images "$TEST" --out "$TMP/pred_$m" \
    --threads "$THREADS" > "$TMP/run_$m.log" 2>&1 || { cat "$TMP/run_$m.log"; echo "landmarks $m failed"; exit 1; }
  t2=$(now)
  tail -2 "$TMP/run_$m.log" | sed "s/^/  [landmarks $m] /"
  python3 -c "
import json, sys
a, b, c, n = map(float, sys.argv[1:5])
imgs = json.load(open(sys.argv[5]))['images']
nodet = sum(1 for i in imgs if not i.get('face_found', True))
print('time method=$m train_s=%.1f run_s=%.2f ms_per_face=%.2f no_detection=%d' % (b - a, c - b, 1000 * (c - b) / n, nodet))" \
    "$t0" "$t1" "$t2" "$NFACES" "$TMP/pred_$m/summary.json" | tee -a "$TMP/times.txt"
done
"$BENCH" dlib "$TEST" "$TMP/pred_dlib" --model "$DLIB_MODEL" | tee -a "$TMP/times.txt"
"$BENCH" eval "$TEST" "$TMP/pred_sdm" "$TMP/pred_ccsm" "$TMP/pred_psm" "$TMP/pred_asm" "$TMP/pred_dlib" \
  --names percept-sdm,percept-ccsm,percept-psm,percept-asm,dlib --ced "$CED" | tee "$TMP/eval.txt"

python3 - "$TMP/times.txt" "$TMP/eval.txt" "$(date -u +%F)" "$(nproc)" \
  "$(lscpu 2>/dev/null | sed -n 's/^Model name: *//p' | head -1)" "$THREADS" "$CED" <<'PY'
import sys
times, evals, day, cores, cpu, threads, ced = sys.argv[1:8]
t, d = {}, None
for line in open(times):
    f = line.split()
    if line.startswith("time "):
        r = dict(kv.split("=", 1) for kv in f[1:]); t[r["method"]] = r
    elif line.startswith("result dlib "):
        d = dict(kv.split("=", 1) for kv in f[2:])
e = {}
for line in open(evals):
    if line.startswith("result "):
        r = dict(kv.split("=", 1) for kv in line.split()[1:]); e[r["name"]] = r
dl = e["dlib"]
rows = [("percept sdm", "percept-sdm", t["sdm"]), ("percept ccsm", "percept-ccsm", t["ccsm"]),
        ("percept psm", "percept-psm", t["psm"]),
        ("percept asm", "percept-asm", t["asm"])]
print()
print("---- for docs/benchmarks.md ----")
print("### 2D facial landmarks (68 iBUG points) vs dlib 19.24 (%s)" % day)
print()
print("Machine: %s, %s cores. Trained on the 870 HELEN training crops, tested on the %s AFW crops "
      "(256x256, crop protocol of the datasets' README); m_e = mean point error / ground-truth outer "
      "eye-corner distance (points 36-45), failure = m_e > 0.1 (`tests/bench/landmarks.sh`). "
      "percept: %s thread(s), ms/face = wall time of `percept landmarks` / faces (model loading and "
      "detection included); dlib: frontal face detector + shape_predictor_68_face_landmarks.dat, one "
      "thread, detection + prediction per face (%s of %s faces without a dlib detection got the crop box). "
      "Faces without a detection (percept's Haar cascade: started from a face assumed at the image centre): "
      "sdm %s, ccsm %s, psm %s, asm %s."
      % (cpu or "?", cores, dl["count"], threads, d["no_detection"], d["faces"], t["sdm"]["no_detection"],
         t["ccsm"]["no_detection"], t["psm"]["no_detection"], t["asm"]["no_detection"]))
print()
print("| method | median m_e | mean m_e | failures (> 0.1) | ms/face | training s | median / dlib | failures / dlib | ms / dlib |")
print("|---|---|---|---|---|---|---|---|---|")
dms = float(d["mean_ms"])
for label, key, tr in rows:
    r = e[key]
    print("| %s | %.4f | %.4f | %.1f%% | %.2f | %.1f | %.2f | %s | %.2f |" % (
        label, float(r["median"]), float(r["mean"]), 100 * float(r["fail"]), float(tr["ms_per_face"]),
        float(tr["train_s"]), float(r["median"]) / float(dl["median"]),
        ("%.2f" % (float(r["fail"]) / float(dl["fail"]))) if float(dl["fail"]) > 0 else "-",
        float(tr["ms_per_face"]) / dms))
print("| dlib | %.4f | %.4f | %.1f%% | %.2f (median %.2f) | - | 1 | 1 | 1 |" % (
    float(dl["median"]), float(dl["mean"]), 100 * float(dl["fail"]), dms, float(d["median_ms"])))
print()
print("CED plot: %s" % ced)
PY
