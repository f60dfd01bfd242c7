#!/usr/bin/env bash
# Global registration (no initial guess), percept vs Open3D 0.16, in one go on
# the 3DMatch redkitchen fragment pair (../shared/datasets/3d/3dmatch-redkitchen-pair,
# p_ref = T p_src), the source moved by the same seeded random rigid poses
# (uniform rotation, translation up to 1 m per axis) for both, same voxel:
#   percept: cloud::GlobalRegistration (VoxelDownsample, PCL normals + FPFH,
#            mutual FPFH matches, our RANSAC with edge-length prerejection,
#            point-to-plane polish on the downsampled clouds)
#   Open3D:  voxel_down_sample + estimate_normals + compute_fpfh_feature +
#            registration_ransac_based_on_feature_matching (tutorial settings,
#            same radii: normals 2 VOXEL, FPFH 5 VOXEL, distance 1.5 VOXEL)
# Times cover everything after reading the files, for both. Errors are against
# T * P^-1 (angle and translation of estimate * truth^-1). Note that T itself is
# 1.5 degrees from the ICP optimum of these downsampled fragments (see
# tests/cloud/global_registration_data_test.cc), so errors near that are as
# good as the data allow. Prints every run, then per tool the medians and the
# median of the per-seed time ratios open3d/percept.
# Usage: tests/bench/global_vs_open3d.sh      env: VOXEL (0.05) SEEDS ("1 2 3 4 5")
# Needs python3-open3d for /usr/bin/python3; without it the Open3D side is
# skipped with a message. Run it under the machine's lock:
#   flock /tmp/percept-build.lock tests/bench/global_vs_open3d.sh
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
DATA="$ROOT/../shared/datasets/3d/3dmatch-redkitchen-pair"
BUILD="$ROOT/build"
VOXEL="${VOXEL:-0.05}"
SEEDS="${SEEDS:-1 2 3 4 5}"
[ -f "$DATA/src.pcd" ] || { echo "3DMatch pair not found in $DATA"; exit 1; }
[ -f "$BUILD/build.ninja" ] || { echo "configure the build first (cmake -S . -B build -G Ninja)"; exit 1; }
# The caller normally holds the machine's build lock already (see above).
cmake --build "$BUILD" --target global_registration_bench -- -j2 >/dev/null ||
  { echo "building global_registration_bench failed"; exit 1; }
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
echo "machine: $(nproc) cores, $(date -u +%Y-%m-%d); voxel $VOXEL m; seeds $SEEDS"
# shellcheck disable=SC2086
"$BUILD/tests/bench/global_registration_bench" "$DATA/src.pcd" "$DATA/ref.pcd" \
  "$DATA/gt_src_to_ref.txt" "$VOXEL" "$TMP/poses.txt" $SEEDS | tee "$TMP/results.txt"
if /usr/bin/python3 -c "import open3d" 2>/dev/null; then
  /usr/bin/python3 "$ROOT/tests/bench/global_open3d.py" "$DATA/src.pcd" "$DATA/ref.pcd" \
    "$DATA/gt_src_to_ref.txt" "$VOXEL" "$TMP/poses.txt" | tee -a "$TMP/results.txt"
else
  echo "open3d: not available for /usr/bin/python3 (python3-open3d is not installed); Open3D skipped"
fi
python3 - "$TMP/results.txt" <<'PY'
import statistics
import sys

runs = {}
for line in open(sys.argv[1]):
    fields = line.split()
    if not fields or fields[0] not in ("percept", "open3d"):
        continue
    kv = dict(f.split("=", 1) for f in fields[1:])
    runs.setdefault(fields[0], {})[kv["seed"]] = kv
for tool, by_seed in runs.items():
    med = lambda key: statistics.median(float(r[key]) for r in by_seed.values())
    ok = sum(1 for r in by_seed.values() if float(r["rot_err_deg"]) < 5)
    print("%-8s median time %.3f s, rotation error %.2f deg, translation error %.3f m, "
          "fitness %.3f; %d/%d runs within 5 deg" %
          (tool, med("time_s"), med("rot_err_deg"), med("trans_err_m"), med("fitness"), ok,
           len(by_seed)))
if "percept" in runs and "open3d" in runs:
    ratios = [float(runs["open3d"][s]["time_s"]) / float(runs["percept"][s]["time_s"])
              for s in runs["percept"] if s in runs["open3d"]]
    print("median time ratio open3d/percept: %.2f" % statistics.median(ratios))
PY
