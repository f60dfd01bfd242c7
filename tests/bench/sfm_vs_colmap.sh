#!/usr/bin/env bash
# Whole SfM pipeline, percept vs COLMAP 3.8 (CPU), in one go on the same images with
# the same max features (8192), known intrinsics (PINHOLE, one camera, held fixed) and threads:
#   percept: percept reconstruct (features, matching, verification, sfm, bundle_adjustment,
#            export, evaluate)
#   COLMAP:  feature_extractor + exhaustive_matcher + mapper (ba_refine_* 0)
# Prints wall time, peak memory, registered images, points, mean reprojection error, mean track
# length and, where there is ground truth, the median camera centre / rotation errors. COLMAP's
# model is imported and evaluated by percept itself (import_model + evaluate), so both models
# are measured by the same code; where there is ground truth, it also compares the two models'
# centre residuals against it (same direction = the ground truth's own error) and prints how
# well the centres fix the alignment's rotation. Then bundle adjustment alone: COLMAP's bundle_adjuster against
# percept's bundle_adjustment stage on COLMAP's Herz-Jesu model, as it is (converged) and
# perturbed (seeded noise on points, centres and rotations), and
# `percept ba` on the BAL Ladybug problem-49-7776.
# Usage: tests/bench/sfm_vs_colmap.sh [DATASET...]   (DATASET: herz-jesus-p8, sceaux-castle; default
# both; needs colmap, time, bc, python3; THREADS=2 by default; KEEP=1 keeps the temporary folder)
# Run it under the machine's lock: flock /tmp/percept-build.lock tests/bench/sfm_vs_colmap.sh
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
SHARED="$ROOT/../shared/datasets/sfm"
PERCEPT="$ROOT/build/apps/percept/percept"
THREADS="${THREADS:-2}"
for tool in colmap /usr/bin/time bc python3; do
  command -v "$tool" >/dev/null || { echo "missing $tool (apt-get install colmap time bc python3)"; exit 1; }
done
[ -x "$PERCEPT" ] || { echo "build percept first (scripts/build)"; exit 1; }
export QT_QPA_PLATFORM=offscreen
TMP="$(mktemp -d)"
if [ -n "${KEEP:-}" ]; then echo "keeping $TMP"; else trap 'rm -rf "$TMP"' EXIT; fi

# name images-folder camera-params (PINHOLE fx fy cx cy) ground-truth (- = none)
DATASETS=("herz-jesus-p8 $SHARED/herz-jesus-p8/images 2759.48,2764.16,1520.69,1006.81 $SHARED/herz-jesus-p8/gt_dense_cameras"
          "sceaux-castle $SHARED/sceaux-castle/images 2905.88,2905.88,1416,1064 -")
want=("$@")

peak_mb() { awk '/Maximum resident set size/ {printf "%.0f", $NF/1024}' "$1"; }
# percept's runner resets the kernel's peak-RSS counter before each stage (clear_refs 5), which
# also lowers what wait4() and so /usr/bin/time report; the true peak of a `percept run` is the
# largest of the stages' peak_rss_mb in report.json (and of /usr/bin/time's figure).
percept_peak_mb() {
  python3 - "$1" "$2" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
print("%.0f" % max([float(sys.argv[2])] + [s.get("peak_rss_mb", 0) for s in r["stages"]]))
PY
}
elapsed() { awk '/Elapsed \(wall clock\)/ {n=split($NF,a,":"); s=0; for(i=1;i<=n;i++) s=s*60+a[i]; printf "%.2f", s}' "$1"; }
ratio() { echo "scale=8; $1 / $2" | bc -l; }

# Prints "images_registered images_total points mean_track_length mean_reprojection_error_px
# center_error_median rotation_error_deg_median shared_rotation_deg relative_rotation_error_median"
# from a report.json (- where absent). For
# percept reconstruct the model figures come from the sfm stage (reprojection error after the
# final bundle_adjustment stage), for an imported model from import_model.
model_figures() {
  python3 - "$1" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
st = {s["id"]: s.get("metrics", {}) for s in r["stages"]}
out = {}
if "sfm" in st:
    m = st["sfm"]
    out = dict(reg=m["images_registered"], total=m["images_total"], points=m["points"],
               track=m["mean_track_length"], reproj=m["mean_reprojection_error_px"])
    ba = st.get("bundle_adjustment", {})
    if "mean_reprojection_error_px" in ba:
        out["reproj"] = ba["mean_reprojection_error_px"]
else:
    m = st["import_model"]
    out = dict(reg=m["images"], total="-", points=m["points"], track=m["mean_track_length"],
               reproj=m["mean_reprojection_error_px"])
ev = st.get("evaluate")
out["cerr"] = "%.2f" % (1000 * ev["center_error"]["median"]) if ev else "-"
out["rerr"] = "%.3f" % ev["rotation_error_deg"]["median"] if ev else "-"
out["shared"] = "%.3f" % ev["shared_rotation_deg"] if ev else "-"
out["rel"] = "%.3f" % ev["relative_rotation_error_deg"]["median"] if ev else "-"
print(out["reg"], out["total"], out["points"], "%.2f" % out["track"], "%.3f" % out["reproj"],
      out["cerr"], out["rerr"], out["shared"], out["rel"])
PY
}

ba_model=""   # COLMAP's Herz-Jesu model from part 1, for part 2
echo "== part 1: whole pipeline, $THREADS threads"
for entry in "${DATASETS[@]}"; do
  read -r name images params gt <<< "$entry"
  if [ ${#want[@]} -gt 0 ] && [[ ! " ${want[*]} " == *" $name "* ]]; then continue; fi
  [ -d "$images" ] || { echo "$name: images not found at $images, skipped"; continue; }
  mkdir -p "$TMP/$name-imgs"
  for f in "$images"/*; do
    case "${f,,}" in *.jpg|*.jpeg|*.png) ln -s "$f" "$TMP/$name-imgs/$(basename "$f")";; esac
  done
  gt_args=(); [ "$gt" = "-" ] || gt_args=(--ground-truth "$gt")

  # percept reads the dataset folder itself (it skips K.txt and README files): through the
  # symlinks, import_images names each image by the link target's path relative to the folder
  # (fs::relative follows links), and then no name matches the ground truth's.
  ws="$TMP/$name-ws"
  if ! /usr/bin/time -v "$PERCEPT" --log-level warn reconstruct --images "$images" \
      --workspace "$ws" --intrinsics "$params" --single-camera "${gt_args[@]}" \
      --threads "$THREADS" > "$TMP/p.out" 2> "$TMP/p.time"; then
    echo "$name: percept reconstruct failed:"; grep -v '^\s' "$TMP/p.time" | tail -5 || true; continue
  fi
  p_time=$(elapsed "$TMP/p.time"); p_mem_time=$(peak_mb "$TMP/p.time")
  p_mem=$(percept_peak_mb "$ws/report.json" "$p_mem_time")
  read -r p_reg p_total p_pts p_track p_reproj p_cerr p_rerr p_shared p_rel < <(model_figures "$ws/report.json")
  p_stages=$(python3 -c "import json,sys; r=json.load(open(sys.argv[1])); print(' '.join('%s=%.1fs' % (s['id'], s['wall_s']) for s in r['stages']))" "$ws/report.json")

  # COLMAP
  db="$TMP/$name.db"; sparse="$TMP/$name-sparse"; mkdir -p "$sparse"
  if ! /usr/bin/time -v sh -c "colmap feature_extractor --database_path '$db' --image_path '$TMP/$name-imgs' \
      --ImageReader.camera_model PINHOLE --ImageReader.single_camera 1 \
      --ImageReader.camera_params '$params' --SiftExtraction.use_gpu 0 \
      --SiftExtraction.max_num_features 8192 --SiftExtraction.num_threads $THREADS > '$TMP/c1.log' 2>&1 && \
    colmap exhaustive_matcher --database_path '$db' --SiftMatching.use_gpu 0 \
      --SiftMatching.num_threads $THREADS > '$TMP/c2.log' 2>&1 && \
    colmap mapper --database_path '$db' --image_path '$TMP/$name-imgs' --output_path '$sparse' \
      --Mapper.num_threads $THREADS --Mapper.ba_refine_focal_length 0 \
      --Mapper.ba_refine_extra_params 0 --Mapper.ba_refine_principal_point 0 > '$TMP/c3.log' 2>&1" \
      2> "$TMP/c.time"; then
    echo "$name: colmap failed:"; tail -n 5 "$TMP"/c[123].log || true; continue
  fi
  c_time=$(elapsed "$TMP/c.time"); c_mem=$(peak_mb "$TMP/c.time")
  # The largest model: images.bin starts with the number of registered images (uint64).
  best=""; best_n=-1; models=0
  for m in "$sparse"/*/; do
    [ -f "$m/images.bin" ] || continue
    n=$(python3 -c "import struct,sys; print(struct.unpack('<Q', open(sys.argv[1],'rb').read(8))[0])" "$m/images.bin")
    models=$((models + 1))
    if [ "$n" -gt "$best_n" ]; then best="${m%/}"; best_n=$n; fi
  done
  [ -n "$best" ] || { echo "$name: colmap mapper wrote no model"; continue; }
  {
    echo "version: 1"
    echo "stages:"
    echo "  - import_model: {path: \"$best\"}"
    [ "$gt" = "-" ] || echo "  - evaluate: {ground_truth: \"$gt\", format: strecha}"
  } > "$TMP/$name-colmap-eval.yaml"
  "$PERCEPT" --log-level warn run "$TMP/$name-colmap-eval.yaml" --workspace "$TMP/$name-colmap-eval" \
    --threads "$THREADS" --force > /dev/null
  read -r c_reg _ c_pts c_track c_reproj c_cerr c_rerr c_shared c_rel < <(model_figures "$TMP/$name-colmap-eval/report.json")
  [ "$name" = herz-jesus-p8 ] && ba_model="$best"

  printf '%s: percept %.1f s, peak %s MB (time -v: %s), %s/%s images, %s points, reproj %s px, track %s' \
    "$name" "$p_time" "$p_mem" "$p_mem_time" "$p_reg" "$p_total" "$p_pts" "$p_reproj" "$p_track"
  [ "$gt" = "-" ] || printf ', median centre error %s mm, rotation %s deg (shared %s, relative %s)' \
    "$p_cerr" "$p_rerr" "$p_shared" "$p_rel"
  printf '  [%s]\n' "$p_stages"
  printf '%s: colmap  %.1f s, peak %s MB, %s/%s images, %s points, reproj %s px, track %s' \
    "$name" "$c_time" "$c_mem" "$c_reg" "$p_total" "$c_pts" "$c_reproj" "$c_track"
  [ "$gt" = "-" ] || printf ', median centre error %s mm, rotation %s deg (shared %s, relative %s)' \
    "$c_cerr" "$c_rerr" "$c_shared" "$c_rel"
  printf '  [%s model(s), took %s]\n' "$models" "$(basename "$best")"
  printf '%s: time ratio percept/colmap %.2f, memory ratio %.2f\n' \
    "$name" "$(ratio "$p_time" "$c_time")" "$(ratio "$p_mem" "$c_mem")"
  # Where the two models' centres differ from the ground truth: the same way (the ground
  # truth's own error, which also sets the alignment's rotation) or each its own way.
  [ "$gt" = "-" ] || python3 - "$name" "$ws/evaluate/evaluation.json" \
      "$TMP/$name-colmap-eval/evaluate/evaluation.json" <<'PY'
import json, math, statistics, sys
name, a, b = sys.argv[1], json.load(open(sys.argv[2])), json.load(open(sys.argv[3]))
ra = {i["name"]: i["center_residual"] for i in a["images"]}
rb = {i["name"]: i["center_residual"] for i in b["images"]}
common = sorted(set(ra) & set(rb))
norm = lambda v: math.sqrt(sum(x * x for x in v))
cos = [sum(x * y for x, y in zip(ra[n], rb[n])) / (norm(ra[n]) * norm(rb[n])) for n in common]
diff = [1000 * norm([x - y for x, y in zip(ra[n], rb[n])]) for n in common]
print(f"{name}: centre residuals against the ground truth, percept vs colmap over {len(common)} images: "
      f"cosine median {statistics.median(cos):.2f} (min {min(cos):.2f}); the two aligned centres "
      f"differ by median {statistics.median(diff):.2f} mm (max {max(diff):.2f}); the centres fix the "
      f"alignment's rotation to {a['alignment_rotation_sigma_deg']:.3f} / "
      f"{b['alignment_rotation_sigma_deg']:.3f} deg (1 sigma)")
PY
done

echo "== part 2: bundle adjustment alone"
if [ -z "$ba_model" ]; then
  ba_model="$SHARED/colmap-models/herz-jesus-p8/bin"
  echo "(COLMAP's Herz-Jesu model from part 1 is not there: using $ba_model)"
fi

# ba_compare MODEL TAG: COLMAP's bundle_adjuster and percept's bundle_adjustment stage on MODEL,
# intrinsics fixed; prints time, iterations and the initial and final costs of both.
ba_compare() {
  local model="$1" tag="$2"
  # COLMAP: the Ceres summary prints costs as sqrt(cost / residuals) [px], cost = 0.5 sum r^2.
  mkdir -p "$TMP/ba-colmap-$tag"
  /usr/bin/time -v colmap bundle_adjuster --input_path "$model" --output_path "$TMP/ba-colmap-$tag" \
    --BundleAdjustment.refine_focal_length 0 --BundleAdjustment.refine_principal_point 0 \
    --BundleAdjustment.refine_extra_params 0 > "$TMP/ba-colmap-$tag.log" 2> "$TMP/ba-c.time" \
    || { echo "colmap bundle_adjuster failed:"; tail -n 5 "$TMP/ba-colmap-$tag.log"; return 1; }
  bc_time=$(elapsed "$TMP/ba-c.time"); bc_mem=$(peak_mb "$TMP/ba-c.time")
  read -r bc_res bc_it bc_solve bc_c0 bc_c1 < <(awk -F: '
    /Residuals :/ {res=$2+0} /Iterations :/ {it=$2+0} /Time :/ {t=$2+0}
    /Initial cost :/ {c0=$2+0} /Final cost :/ {c1=$2+0}
    END {print res, it, t, c0, c1}' "$TMP/ba-colmap-$tag.log")
  bc_term=$(sed -n 's/^ *Termination : *//p' "$TMP/ba-colmap-$tag.log" | tail -1)
  # Ceres' iteration table (cost = 0.5 sum r^2): first row initial, last row final cost.
  read -r bc_cost0 bc_cost1 < <(awk '/^ *iter +cost/ {t=1; n=0; next}
    t && $1 ~ /^[0-9]+$/ && NF >= 9 {if (n++ == 0) c0=$2; c1=$2; next} t && n {t=0}
    END {print (c0 == "") ? "-" : c0, (c1 == "") ? "-" : c1}' "$TMP/ba-colmap-$tag.log")
  if [ "$bc_cost0" = "-" ]; then
    bc_cost0=$(echo "$bc_c0 * $bc_c0 * $bc_res" | bc -l); bc_cost1=$(echo "$bc_c1 * $bc_c1 * $bc_res" | bc -l)
  fi
  bc_cost0=$(printf '%.10f' "$bc_cost0"); bc_cost1=$(printf '%.10f' "$bc_cost1")

  cat > "$TMP/ba-$tag.yaml" <<EOF
version: 1
stages:
  - import_model: {path: "$model"}
  - bundle_adjustment: {refine_focal_length: false, refine_principal_point: false, refine_extra_params: false}
EOF
  /usr/bin/time -v "$PERCEPT" --log-level warn run "$TMP/ba-$tag.yaml" --workspace "$TMP/ba-ws-$tag" \
    --threads "$THREADS" --force > /dev/null 2> "$TMP/ba-p.time" \
    || { echo "percept bundle_adjustment failed:"; grep -v '^\s' "$TMP/ba-p.time" | tail -n 5; return 1; }
  bp_time=$(elapsed "$TMP/ba-p.time"); bp_mem=$(percept_peak_mb "$TMP/ba-ws-$tag/report.json" "$(peak_mb "$TMP/ba-p.time")")
  IFS=$'\t' read -r bp_stage bp_solve bp_it bp_c0 bp_c1 bp_rms0 bp_rms1 bp_obs bp_term < <(python3 - "$TMP/ba-ws-$tag/report.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
s = [s for s in r["stages"] if s["id"] == "bundle_adjustment"][0]
m = s["metrics"]
print("\t".join(str(x) for x in (s["wall_s"], m["solve_time_s"], m["iterations"], m["initial_cost"],
      m["final_cost"], m["initial_rms_px"], m["final_rms_px"], m["observations"], m["termination"])))
PY
)
  # The same measures for both: Ceres cost (0.5 sum r^2) and COLMAP's sqrt(cost / residuals).
  bp_c0=$(printf '%.10f' "$bp_c0"); bp_c1=$(printf '%.10f' "$bp_c1")
  bp_px0=$(echo "sqrt($bp_c0 / (2 * $bp_obs))" | bc -l); bp_px1=$(echo "sqrt($bp_c1 / (2 * $bp_obs))" | bc -l)
  echo "model ($tag): $model"
  printf 'colmap bundle_adjuster: %.2f s (solver %.2f s), peak %s MB, %s iterations, cost %.8g -> %.8g (printed sqrt(cost/residuals) %.6f -> %.6f px, %s residuals); %s\n' \
    "$bc_time" "$bc_solve" "$bc_mem" "$bc_it" "$bc_cost0" "$bc_cost1" "$bc_c0" "$bc_c1" "$bc_res" "$bc_term"
  printf 'percept bundle_adjustment: %.2f s (stage %.2f s, solver %.2f s), peak %s MB, %s iterations, cost %.8g -> %.8g (sqrt(cost/residuals) %.6f -> %.6f px, rms %.4f -> %.4f px, %s residuals); %s\n' \
    "$bp_time" "$bp_stage" "$bp_solve" "$bp_mem" "$bp_it" "$bp_c0" "$bp_c1" "$bp_px0" "$bp_px1" \
    "$bp_rms0" "$bp_rms1" "$((2 * bp_obs))" "$bp_term"
  printf 'bundle adjustment (%s): time ratio percept/colmap %.2f (whole process), %.2f (solver); final cost ratio %.6f\n' \
    "$tag" "$(ratio "$bp_time" "$bc_time")" "$(ratio "$bp_solve" "$bc_solve")" "$(ratio "$bp_c1" "$bc_cost1")"
}

# perturb_model IN OUT: COLMAP's model as text, with seeded Gaussian noise on every point
# (sigma 0.2% of the points' median distance to their centroid), every camera centre (the same)
# and every rotation (0.1 deg about a random axis), so that bundle adjustment has work to do.
perturb_model() {
  mkdir -p "$2"
  colmap model_converter --input_path "$1" --output_path "$2" --output_type TXT > /dev/null
  python3 - "$2" <<'PY'
import math, os, random, sys
d = sys.argv[1]
rng = random.Random(7)
pts = []
with open(os.path.join(d, "points3D.txt")) as f:
    lines = f.read().splitlines()
for ln in lines:
    if ln and not ln.startswith("#"):
        v = ln.split()
        pts.append([float(x) for x in v[1:4]])
c = [sum(p[i] for p in pts) / len(pts) for i in range(3)]
dist = sorted(math.dist(p, c) for p in pts)
sigma = 0.002 * dist[len(dist) // 2]
out = []
for ln in lines:
    if ln and not ln.startswith("#"):
        v = ln.split()
        for i in (1, 2, 3):
            v[i] = repr(float(v[i]) + rng.gauss(0, sigma))
        ln = " ".join(v)
    out.append(ln)
open(os.path.join(d, "points3D.txt"), "w").write("\n".join(out) + "\n")

def qmul(a, b):
    w1, x1, y1, z1 = a; w2, x2, y2, z2 = b
    return (w1*w2 - x1*x2 - y1*y2 - z1*z2, w1*x2 + x1*w2 + y1*z2 - z1*y2,
            w1*y2 - x1*z2 + y1*w2 + z1*x2, w1*z2 + x1*y2 - y1*x2 + z1*w2)
def rotate(q, p):
    w, x, y, z = qmul(qmul(q, (0.0, *p)), (q[0], -q[1], -q[2], -q[3]))
    return (x, y, z)
with open(os.path.join(d, "images.txt")) as f:
    lines = f.read().splitlines()
out, k = [], 0
for ln in lines:
    if ln.startswith("#"):
        out.append(ln); continue
    if k % 2 == 0:  # IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME
        v = ln.split()
        q = tuple(float(x) for x in v[1:5]); t = tuple(float(x) for x in v[5:8])
        qi = (q[0], -q[1], -q[2], -q[3])
        centre = tuple(-x for x in rotate(qi, t))
        centre = tuple(x + rng.gauss(0, sigma) for x in centre)
        axis = [rng.gauss(0, 1) for _ in range(3)]; n = math.sqrt(sum(a * a for a in axis))
        half = math.radians(0.1) / 2
        dq = (math.cos(half), *(math.sin(half) * a / n for a in axis))
        q = qmul(dq, q)
        t = tuple(-x for x in rotate(q, centre))
        v[1:8] = [repr(x) for x in (*q, *t)]
        ln = " ".join(v)
    out.append(ln); k += 1
open(os.path.join(d, "images.txt"), "w").write("\n".join(out) + "\n")
PY
}

if [ -d "$ba_model" ]; then
  ba_compare "$ba_model" converged
  perturb_model "$ba_model" "$TMP/perturbed"
  ba_compare "$TMP/perturbed" perturbed
else
  echo "no Herz-Jesu model at $ba_model: COLMAP/percept bundle adjustment skipped"
fi

bal="$SHARED/bal/problem-49-7776-pre.txt"
if [ -f "$bal" ]; then
  /usr/bin/time -v "$PERCEPT" --log-level warn ba --bal "$bal" --threads "$THREADS" \
    > "$TMP/bal.out" 2> "$TMP/bal.time" || { echo "percept ba failed:"; cat "$TMP/bal.out"; tail -3 "$TMP/bal.time"; }
  printf 'percept ba %s: %.2f s, peak %s MB; %s\n' "$(basename "$bal")" "$(elapsed "$TMP/bal.time")" \
    "$(peak_mb "$TMP/bal.time")" \
    "$(awk '/^  (cost|rms|iterations|time|solver|termination) / {sub(/^  +/, ""); gsub(/  +/, " "); printf "%s%s", sep, $0; sep="; "}' "$TMP/bal.out")"
else
  echo "no BAL problem at $bal: percept ba skipped"
fi
