#!/usr/bin/env bash
# percept_recognition2d against OpenCV 4.6, in one go:
#   gdt:    Euclidean distance transform of a seeded random 0.5% point mask,
#           percept EuclideanDistanceTransform (THREADS threads) vs
#           cv::distanceTransform(DIST_L2, DIST_MASK_PRECISE, CV_32F)
#           (cv::setNumThreads(THREADS)), on 640x480 and 1920x1080, with the
#           max abs difference of the results; the weighted generalized
#           transform DistanceTransform2D (QuadraticCost{0.05,0.01} along x,
#           {0.07,-0.02} along y) on a random cost map, with and without
#           minimisers (no reference tool exists; ms per megapixel); and the
#           O(n^2) brute force on a 40x30 grid against ours (mismatch counts).
#   detect: the INRIA person part model (opencv-contrib-dpm-inriaperson/
#           inriaperson.xml) on ../shared/datasets/2d/voc-dpm-demo/*.jpg and
#           mmpose-coco-samples/*.jpg: percept DetectParts (threads =
#           THREADS, pyramid included) with our star cascade and with exact
#           inference, and our pyramid alone, vs cv::dpm::DPMDetector::detect
#           (OpenCV's cascade; created once, fed a fresh clone each run). Decoding is
#           excluded for both; threshold is the model's (-0.5) for both. Per
#           image the detection counts and each OpenCV detection's best IoU
#           with ours (cascade, exact); overall the share matched at IoU >= 0.8
#           and >= 0.5.
# Prints every run, then medians and ratios opencv/percept, then a block for
# docs/benchmarks.md.
# Usage: tests/bench/parts2d.sh
#   env: THREADS (2) GDT_REPEATS (15) DETECT_REPEATS (5) KEEP=1 keeps the temporary folder
# Skips (exit 0) with a message when ../shared/datasets/2d is absent.
# Run it under the machine's lock: flock /tmp/percept-build.lock tests/bench/parts2d.sh
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
DATA="$ROOT/../shared/datasets/2d"
BUILD="$ROOT/build"
THREADS="${THREADS:-2}"
GDT_REPEATS="${GDT_REPEATS:-15}"
DETECT_REPEATS="${DETECT_REPEATS:-5}"
MODEL="$DATA/opencv-contrib-dpm-inriaperson/inriaperson.xml"
if [ ! -f "$MODEL" ] || [ ! -d "$DATA/voc-dpm-demo" ] || [ ! -d "$DATA/mmpose-coco-samples" ]; then
  echo "parts2d: shared 2D data not found in $DATA (needs opencv-contrib-dpm-inriaperson/inriaperson.xml," \
       "voc-dpm-demo/, mmpose-coco-samples/); skipped"
  exit 0
fi
shopt -s nullglob
IMAGES=("$DATA"/voc-dpm-demo/*.jpg "$DATA"/mmpose-coco-samples/*.jpg)
shopt -u nullglob
[ "${#IMAGES[@]}" -gt 0 ] || { echo "parts2d: no images in $DATA; skipped"; exit 0; }
[ -f "$BUILD/build.ninja" ] || { echo "configure the build first (cmake -S . -B build -G Ninja)"; exit 1; }
# The caller normally holds the machine's build lock already (see above).
cmake --build "$BUILD" --target parts2d_bench -- -j2 >/dev/null || { echo "building parts2d_bench failed"; exit 1; }
TMP="$(mktemp -d)"
if [ -n "${KEEP:-}" ]; then echo "keeping $TMP"; else trap 'rm -rf "$TMP"' EXIT; fi

echo "== parts2d: $THREADS threads, $(nproc) cores, $(date -u +%F), gdt repeats $GDT_REPEATS," \
     "detect repeats $DETECT_REPEATS, ${#IMAGES[@]} images"
"$BUILD/tests/bench/parts2d_bench" gdt "$THREADS" "$GDT_REPEATS" | tee "$TMP/results.txt"
"$BUILD/tests/bench/parts2d_bench" detect "$MODEL" "$THREADS" "$DETECT_REPEATS" "${IMAGES[@]}" \
  | tee -a "$TMP/results.txt"

python3 - "$TMP/results.txt" "$THREADS" "$(nproc)" "$(date -u +%F)" \
  "$(lscpu 2>/dev/null | sed -n 's/^Model name: *//p' | head -1)" <<'PY'
import sys
path, threads, cores, day, cpu = sys.argv[1:6]
rows = []
for line in open(path):
    if line.startswith("result "):
        rows.append(dict(kv.split("=", 1) for kv in line.split()[1:]))
by = lambda kind: [r for r in rows if r["kind"] == kind]
print()
print("%-10s %12s %12s %8s %14s" % ("EDT size", "percept_ms", "opencv_ms", "cv/ours", "max_abs_diff"))
for r in by("edt"):
    print("%-10s %12s %12s %8s %14s" % (r["size"], r["percept_ms"], r["opencv_ms"], r["ratio"], r["max_abs_diff"]))
print("%-10s %14s %14s %16s %16s" % ("GDT size", "with_arg_ms", "values_ms", "with_arg_ms/MP", "values_ms/MP"))
for r in by("gdt"):
    print("%-10s %14s %14s %16s %16s" % (r["size"], r["with_minimisers_ms"], r["values_only_ms"],
          r["with_minimisers_ms_per_mpix"], r["values_only_ms_per_mpix"]))
for r in by("brute"):
    print("brute force 40x30: %s ms vs ours %s ms (x%s); mismatches gdt=%s gdt+arg=%s argmin=%s edt=%s of %s"
          % (r["brute_ms"], r["percept_ms"], r["ratio"], r["gdt_mismatches"],
             r["gdt_with_minimisers_mismatches"], r["minimiser_mismatches"], r["edt_mismatches"], r["cells"]))
print()
print("%-30s %9s %9s %9s %9s %9s %8s %8s %5s %5s %5s %s" % ("image", "size", "cascade", "exact",
      "pyramid", "opencv", "cv/casc", "cv/exact", "casc", "exact", "cv", "best IoU per OpenCV det (cascade | exact)"))
for r in by("detect"):
    print("%-30s %9s %9s %9s %9s %9s %8s %8s %5s %5s %5s %s | %s" % (r["image"], r["size"], r["percept_ms"],
          r["exact_ms"], r["pyramid_ms"], r["opencv_ms"], r["ratio"], r["exact_ratio"], r["percept_dets"],
          r["exact_dets"], r["opencv_dets"], r["best_iou"], r["exact_best_iou"]))
t = by("detect_total")[0]
print("(ms per image, medians of the runs)")
print("mean over %s images: percept cascade %s ms, percept exact %s ms (pyramid alone %s ms), opencv %s ms"
      % (t["images"], t["percept_mean_ms"], t["exact_mean_ms"], t["pyramid_mean_ms"], t["opencv_mean_ms"]))
print("opencv/cascade: ratio of sums %s, median ratio %s; opencv/exact: ratio of sums %s, median ratio %s"
      % (t["ratio_of_sums"], t["median_ratio"], t["exact_ratio_of_sums"], t["exact_median_ratio"]))
print("OpenCV detections matched by our cascade: %s/%s at IoU >= 0.8 (%.0f%%), %s/%s at IoU >= 0.5 (%.0f%%)"
      % (t["iou80"], t["opencv_dets"], 100 * float(t["share80"]), t["iou50"], t["opencv_dets"],
         100 * float(t["share50"])))
print("OpenCV detections matched by our exact inference: %s/%s at IoU >= 0.8, %s/%s at IoU >= 0.5"
      % (t["exact_iou80"], t["opencv_dets"], t["exact_iou50"], t["opencv_dets"]))

print()
print("---- for docs/benchmarks.md ----")
print("### 2D parts: distance transforms and DPM detection vs OpenCV 4.6 (%s)" % day)
print()
print("Machine: %s, %s cores, %s threads for both tools; medians (`tests/bench/parts2d.sh`)." % (cpu or "?", cores, threads))
print()
print("| case | percept | OpenCV | OpenCV/percept |")
print("|---|---|---|---|")
for r in by("edt"):
    print("| EDT %s, 0.5%% points (max abs diff %s) | %.2f ms | %.2f ms | %.2f |"
          % (r["size"], r["max_abs_diff"], float(r["percept_ms"]), float(r["opencv_ms"]), float(r["ratio"])))
for r in by("gdt"):
    print("| weighted GDT %s, with / without minimisers | %.1f / %.1f ms (%.1f / %.1f ms/MP) | - | - |"
          % (r["size"], float(r["with_minimisers_ms"]), float(r["values_only_ms"]),
             float(r["with_minimisers_ms_per_mpix"]), float(r["values_only_ms_per_mpix"])))
print("| DPM inriaperson, star cascade, mean of %s per-image medians | %.1f ms | %.1f ms | %.2f (sums), %.2f (median) |"
      % (t["images"], float(t["percept_mean_ms"]), float(t["opencv_mean_ms"]),
         float(t["ratio_of_sums"]), float(t["median_ratio"])))
print("| DPM inriaperson, exact inference, mean of %s per-image medians | %.1f ms | %.1f ms | %.2f (sums), %.2f (median) |"
      % (t["images"], float(t["exact_mean_ms"]), float(t["opencv_mean_ms"]),
         float(t["exact_ratio_of_sums"]), float(t["exact_median_ratio"])))
for r in by("brute"):
    print()
    print("Brute force 40x30: %s mismatches (GDT), %s (EDT) of %s cells." % (r["gdt_mismatches"], r["edt_mismatches"], r["cells"]))
print("OpenCV detections matched by percept's cascade: %.0f%% at IoU >= 0.8, %.0f%% at IoU >= 0.5 (%s detections);"
      " by exact inference: %s and %s of them."
      % (100 * float(t["share80"]), 100 * float(t["share50"]), t["opencv_dets"], t["exact_iou80"], t["exact_iou50"]))
PY
