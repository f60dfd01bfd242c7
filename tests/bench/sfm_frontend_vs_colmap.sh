#!/usr/bin/env bash
# SfM front end, percept vs COLMAP 3.8 (CPU), in one go on the same images with
# the same max features (8192) and intrinsics:
#   percept: import_images + features + matching + verification (percept run)
#   COLMAP:  feature_extractor + exhaustive_matcher (which also verifies)
# Prints wall time, peak memory, verified pairs and median inliers per pair.
# Usage: tests/bench/sfm_frontend_vs_colmap.sh [DATASET...]   (needs colmap, sqlite3, time)
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
SHARED="$ROOT/../shared/datasets/sfm"
PERCEPT="$ROOT/build/apps/percept/percept"
THREADS="${THREADS:-2}"
for tool in colmap sqlite3 /usr/bin/time; do
  command -v "$tool" >/dev/null || { echo "missing $tool (apt-get install colmap sqlite3 time)"; exit 1; }
done
[ -x "$PERCEPT" ] || { echo "build percept first (scripts/build)"; exit 1; }
export QT_QPA_PLATFORM=offscreen
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT

# name images-folder camera-params (PINHOLE fx fy cx cy)
DATASETS=("herz-jesus-p8 $SHARED/herz-jesus-p8/images 2759.48,2764.16,1520.69,1006.81"
          "sceaux-castle $SHARED/sceaux-castle/images 2905.88,2905.88,1416,1064")
want=("$@")

peak_mb() { awk '/Maximum resident set size/ {printf "%.0f", $NF/1024}' "$1"; }
elapsed() { awk '/Elapsed \(wall clock\)/ {n=split($NF,a,":"); s=0; for(i=1;i<=n;i++) s=s*60+a[i]; printf "%.1f", s}' "$1"; }

for entry in "${DATASETS[@]}"; do
  read -r name images params <<< "$entry"
  if [ ${#want[@]} -gt 0 ] && [[ ! " ${want[*]} " == *" $name "* ]]; then continue; fi
  [ -d "$images" ] || { echo "$name: images not found at $images, skipped"; continue; }
  list="$TMP/$name-list"
  mkdir -p "$TMP/$name-imgs"
  for f in "$images"/*; do
    case "${f,,}" in *.jpg|*.jpeg|*.png) ln -s "$f" "$TMP/$name-imgs/$(basename "$f")";; esac
  done

  /usr/bin/time -v "$PERCEPT" --log-level warn run "$ROOT/tests/bench/sfm-frontend.yaml" \
    --workspace "$TMP/$name-ws" --threads "$THREADS" --force \
    --set import_images.path="$TMP/$name-imgs" \
    --set "import_images.camera.params=[${params}]" > "$TMP/p.out" 2> "$TMP/p.time"
  p_time=$(elapsed "$TMP/p.time")
  # The runner resets the kernel's peak-RSS counter before each stage (for per-stage peaks),
  # which also lowers what /usr/bin/time sees: take the largest of both.
  p_mem=$(/usr/bin/python3 -c "import json,sys; r=json.load(open(sys.argv[1])); print('%.0f' % max([float(sys.argv[2])] + [s.get('peak_rss_mb', 0) for s in r['stages']]))" "$TMP/$name-ws/report.json" "$(peak_mb "$TMP/p.time")")
  read -r p_pairs p_inl p_feat < <(/usr/bin/python3 - "$TMP/$name-ws/report.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
m = [s for s in r["stages"] if s["id"] == "verification"][0]["metrics"]
f = [s for s in r["stages"] if s["id"] == "features"][0]["metrics"]
print(m["pairs_verified"], m["inliers_median"], f["keypoints_median"])
PY
)
  p_stages=$(/usr/bin/python3 -c "import json,sys; r=json.load(open(sys.argv[1])); print(' '.join('%s=%.1fs' % (s['id'], s['wall_s']) for s in r['stages']))" "$TMP/$name-ws/report.json")

  db="$TMP/$name.db"
  /usr/bin/time -v sh -c "colmap feature_extractor --database_path '$db' --image_path '$TMP/$name-imgs' \
      --ImageReader.camera_model PINHOLE --ImageReader.single_camera 1 \
      --ImageReader.camera_params '$params' --SiftExtraction.use_gpu 0 \
      --SiftExtraction.max_num_features 8192 --SiftExtraction.num_threads $THREADS > '$TMP/c1.log' 2>&1 && \
    colmap exhaustive_matcher --database_path '$db' --SiftMatching.use_gpu 0 \
      --SiftMatching.num_threads $THREADS > '$TMP/c2.log' 2>&1" 2> "$TMP/c.time"
  c_time=$(elapsed "$TMP/c.time"); c_mem=$(peak_mb "$TMP/c.time")
  c_pairs=$(sqlite3 "$db" "SELECT COUNT(*) FROM two_view_geometries WHERE config >= 2 AND rows >= 15;")
  c_feat=$(sqlite3 "$db" "SELECT rows FROM keypoints ORDER BY rows;" \
          | awk '{a[NR]=$1} END {print (NR==0)?0:a[int((NR+1)/2)]}')
  c_inl=$(sqlite3 "$db" "SELECT rows FROM two_view_geometries WHERE config >= 2 AND rows >= 15 ORDER BY rows;" \
          | awk '{a[NR]=$1} END {print (NR==0)?0:a[int((NR+1)/2)]}')

  ratio=$(echo "$p_time / $c_time" | bc -l)
  printf '%s: percept %.1f s, peak %s MB, median %s features/image, %s verified pairs, median %s inliers  [%s]\n' \
    "$name" "$p_time" "$p_mem" "$p_feat" "$p_pairs" "$p_inl" "$p_stages"
  printf '%s: colmap  %.1f s, peak %s MB, median %s features/image, %s verified pairs, median %s inliers\n' \
    "$name" "$c_time" "$c_mem" "$c_feat" "$c_pairs" "$c_inl"
  printf '%s: time ratio percept/colmap %.2f\n' "$name" "$ratio"
done
