#!/usr/bin/env bash
# Point-to-plane ICP, percept vs Open3D 0.16 vs PCL 1.13, in one go on the
# Stanford bunny scan pairs bun045->bun000, bun315->bun000, bun090->bun045
# (../shared/datasets/3d/bunny), from the same seeded starts (ground truth
# perturbed by ANGLE degrees about a random axis through the target centroid
# and OFFSET metres in a random direction), with the same max correspondence
# distance and iteration cap, and the same target normals (percept's, 30 NN):
#   percept: cloud::Icp point_to_plane, THREADS threads
#   Open3D:  registration_icp + TransformationEstimationPointToPlane (OpenMP, THREADS)
#   PCL:     IterativeClosestPointWithNormals (single-threaded)
# Two modes: "converged" (each tool's stopping rule, capped at ITERATIONS;
# percept and Open3D share Open3D's rule |d fitness| < 1e-6, |d rmse| < 1e-6)
# and "fixed" (exactly ITERATIONS iterations each). Times cover the
# registration call only (k-d tree building included, file reading and
# normals excluded, for all three). Prints every run, then per tool and mode
# the medians of time and errors, and the time ratios open3d/percept and
# pcl/percept.
# Usage: tests/bench/icp_vs_open3d_pcl.sh
#   env: DISTANCE (0.005 m) ITERATIONS (30) SEEDS (5) THREADS (2) ANGLE (10)
#        OFFSET (0.01 m) PAIRS ("bun045:bun000 bun315:bun000 bun090:bun045")
#        KEEP=1 keeps the temporary folder
# Needs python3-open3d for /usr/bin/python3 (apt-get install python3-open3d);
# without it the Open3D column is skipped with a message.
# Run it under the machine's lock: flock /tmp/percept-build.lock tests/bench/icp_vs_open3d_pcl.sh
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
BUNNY="$ROOT/../shared/datasets/3d/bunny"
BUILD="$ROOT/build"
DISTANCE="${DISTANCE:-0.005}"
ITERATIONS="${ITERATIONS:-30}"
SEEDS="${SEEDS:-5}"
THREADS="${THREADS:-2}"
ANGLE="${ANGLE:-10}"
OFFSET="${OFFSET:-0.01}"
PAIRS="${PAIRS:-bun045:bun000 bun315:bun000 bun090:bun045}"
[ -f "$BUNNY/bun000.ply" ] || { echo "bunny scans not found in $BUNNY"; exit 1; }
[ -f "$BUILD/build.ninja" ] || { echo "configure the build first (cmake -S . -B build -G Ninja)"; exit 1; }
# The caller normally holds the machine's build lock already (see above).
cmake --build "$BUILD" --target icp_bench -- -j2 >/dev/null || { echo "building icp_bench failed"; exit 1; }
TMP="$(mktemp -d)"
if [ -n "${KEEP:-}" ]; then echo "keeping $TMP"; else trap 'rm -rf "$TMP"' EXIT; fi

echo "== point-to-plane ICP: distance $DISTANCE m, cap $ITERATIONS iterations, $SEEDS starts of" \
     "$ANGLE deg / $OFFSET m per pair, $THREADS threads (PCL: 1), $(nproc) cores, $(date -u +%F)"
# shellcheck disable=SC2086
"$BUILD/tests/bench/icp_bench" "$BUNNY" "$TMP" "$DISTANCE" "$ITERATIONS" "$SEEDS" "$THREADS" \
  "$ANGLE" "$OFFSET" $PAIRS | tee "$TMP/results.txt"
if /usr/bin/python3 -c "import open3d" 2>/dev/null; then
  OMP_NUM_THREADS="$THREADS" /usr/bin/python3 "$ROOT/tests/bench/icp_open3d.py" "$TMP" "$DISTANCE" \
    "$ITERATIONS" | tee -a "$TMP/results.txt"
else
  echo "open3d: not available for /usr/bin/python3 (python3-open3d is not installed); Open3D skipped"
fi

python3 - "$TMP/results.txt" <<'PY'
import statistics, sys
rows = []
for line in open(sys.argv[1]):
    if not line.startswith("tool="):
        continue
    rows.append(dict(kv.split("=", 1) for kv in line.split()))
def med(xs):
    return statistics.median(xs) if xs else float("nan")
print()
print("%-8s %-9s %5s %12s %13s %13s %13s %13s %8s" % ("tool", "mode", "runs", "median_ms",
      "med_rot_deg", "max_rot_deg", "med_trans_mm", "max_trans_mm", "med_iter"))
times = {}
for mode in ("converged", "fixed"):
    for tool in ("percept", "open3d", "pcl"):
        sel = [r for r in rows if r["tool"] == tool and r["mode"] == mode]
        if not sel:
            continue
        t = [float(r["time_ms"]) for r in sel]
        rot = [float(r["rot_err_deg"]) for r in sel]
        tr = [float(r["trans_err_mm"]) for r in sel]
        it = [int(r["iterations"]) for r in sel if int(r["iterations"]) >= 0]
        times[(tool, mode)] = med(t)
        print("%-8s %-9s %5d %12.1f %13.4f %13.4f %13.4f %13.4f %8s" % (tool, mode, len(sel), med(t),
              med(rot), max(rot), med(tr), max(tr), ("%g" % med(it)) if it else "-"))
print()
for mode in ("converged", "fixed"):
    base = times.get(("percept", mode))
    for tool in ("open3d", "pcl"):
        if base and (tool, mode) in times:
            print("ratio %s/percept (%s, median times): %.2f" % (tool, mode, times[(tool, mode)] / base))
PY
