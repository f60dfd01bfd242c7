#!/usr/bin/env bash
# percept's local 3D recognition against PCL 1.13's correspondence-grouping
# tutorial recipe (uniform sampling, SHOT, KdTreeFLANN matching at squared
# distance 0.25, GeometricConsistencyGrouping; recognition3d_pcl_bench), in
# one go on the same scenes and models, REPEATS runs each:
#   - milk: PCL's milk carton in its Kinect scene (exact ground truth);
#   - bunny: two real bunny scans on a plane, model bun_zipper.ply.
# percept runs three times on the milk: with its defaults, with the
# tutorial's lengths (--keypoint-radius 0.01 --scene-keypoint-radius 0.03
# --descriptor-radius 0.02), and with its own spin images instead of PCL's
# SHOT (--descriptor spin); PCL runs its recipe each time, at the tutorial's
# lengths. Then, on both scenes, percept's defaults against PCL's recipe at
# percept's default lengths (keypoint cells and consensus D/20, SHOT radius
# D/5, D the model diameter percept reports), so that both tools sample and
# describe alike. Last, the synthetic scenes of recognition3d_data_tests
# (recognition3d_synthetic_bench writes them to files): recall, precision and
# time per scene of percept's defaults and of the recipe at both lengths.
# Prints per run the time (load excluded for PCL; the recognize_3d stage's
# time for percept), the instances found, and how many are correct (5 deg,
# 10% of the diameter at the model centroid); then medians and the ratio.
# Usage: tests/bench/recognition3d.sh   env: REPEATS (3)
# Run it under the machine's lock: flock /tmp/percept-build.lock tests/bench/recognition3d.sh
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
BUILD="$ROOT/build"
DATA="$ROOT/../shared/datasets/3d"
REPEATS="${REPEATS:-3}"
MILK="$DATA/recognition/pcl-correspondence-grouping"
if [ ! -f "$MILK/milk.pcd" ]; then echo "recognition3d: $MILK not found; skipped"; exit 0; fi
cmake --build "$BUILD" --target percept recognition3d_pcl_bench -j2 >/dev/null
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
PY=/usr/bin/python3

score() {  # score TOOL JSON GT_KIND GT  -> "time found correct"
  "$PY" - "$@" <<'PYEOF'
import json, os, sys, numpy as np
tool, path, kind, gt = sys.argv[1:5]
d = json.load(open(path))
if kind == "txt":
    truths = [np.loadtxt(gt, comments="#")]
else:
    truths = [np.array(o["M_model_to_scene"]) for o in json.load(open(gt))["objects"]]
dets = d["detections"]
poses = [np.array(x["pose"]).reshape(4, 4) for x in dets]
t = d["time_s"]["total"]
# Both tools are judged at the model centroid (milk's frame origin is 0.75 m
# from the carton) with the diameter percept measured (its detections.json).
m = json.load(open(os.environ["OURS_JSON"]))["models"][0]
c = np.array(m["centroid"] + [1.0])
diam = m["diameter"]
def right(P, T):
    R = P[:3, :3] @ T[:3, :3].T
    ang = np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))
    return ang < 5 and np.linalg.norm((P @ c - T @ c)[:3]) < 0.1 * diam
correct = sum(any(right(P, T) for P in poses) for T in truths)     # instances found
right_dets = sum(any(right(P, T) for T in truths) for P in poses)  # detections that are right
print(f"{t:.3f} {len(poses)} {correct} {len(truths)} {right_dets}")
PYEOF
}

median() { "$PY" -c "import sys,statistics;print(f'{statistics.median(map(float,sys.argv[1:])):.3f}')" "$@"; }

# PCL_ARGS: extra arguments of recognition3d_pcl_bench (none: the tutorial's).
PCL_ARGS=()
run_case() {  # NAME SCENE MODEL GT_KIND GT [percept extra args...]
  local name=$1 scene=$2 model=$3 kind=$4 gt=$5
  export OURS_JSON="$TMP/ours/detections.json"
  shift 5
  local ours=() ref=()
  for i in $(seq "$REPEATS"); do
    "$BUILD/apps/percept/percept" recognize --scene "$scene" --models "$model" --out "$TMP/ours" \
      "$@" >/dev/null 2>&1
    read -r t n c _ <<<"$(score ours "$TMP/ours/detections.json" "$kind" "$gt")"
    echo "$name run $i: percept ${t} s, $n found, $c correct"; ours+=("$t")
    "$BUILD/tests/bench/recognition3d_pcl_bench" --model "$model" --scene "$scene" \
      --out "$TMP/pcl.json" ${PCL_ARGS[@]+"${PCL_ARGS[@]}"} >/dev/null 2>&1
    read -r t n c _ <<<"$(score pcl "$TMP/pcl.json" "$kind" "$gt")"
    echo "$name run $i: PCL     ${t} s, $n found, $c correct"; ref+=("$t")
  done
  local mr mo
  mr=$(median "${ref[@]}"); mo=$(median "${ours[@]}")
  [ ${#PCL_ARGS[@]} -eq 0 ] || echo "$name: PCL run with ${PCL_ARGS[*]}"
  echo "$name: median PCL ${mr} s, percept ${mo} s, ratio PCL/percept $("$PY" -c "print(f'{$mr/$mo:.2f}')")"
}

run_case milk "$MILK/milk_cartoon_all_small_clorox.pcd" "$MILK/milk.pcd" txt \
  "$MILK/gt_milk_to_scene.txt"
run_case milk-tutorial-lengths "$MILK/milk_cartoon_all_small_clorox.pcd" "$MILK/milk.pcd" txt \
  "$MILK/gt_milk_to_scene.txt" --keypoint-radius 0.01 --scene-keypoint-radius 0.03 \
  --descriptor-radius 0.02
run_case milk-spin-images "$MILK/milk_cartoon_all_small_clorox.pcd" "$MILK/milk.pcd" txt \
  "$MILK/gt_milk_to_scene.txt" --descriptor spin
BUN="$DATA/recognition/composed-bunny-scene"
if [ -f "$BUN/scene_bunny_x2.pcd" ]; then
  run_case bunny "$BUN/scene_bunny_x2.pcd" "$DATA/bunny/bun_zipper.ply" json \
    "$BUN/ground_truth.json" --viewpoint outward
fi

# PCL's recipe at percept's default lengths, from the diameter percept
# measured on the same model.
percept_lengths() {  # MODEL -> PCL_ARGS
  "$BUILD/apps/percept/percept" recognize --scene "$1" --models "$1" --out "$TMP/lengths" \
    >/dev/null 2>&1
  read -r -a PCL_ARGS <<<"$("$PY" -c "
import json, sys
d = json.load(open(sys.argv[1]))['models'][0]['diameter']
print(f'--model-ss {d/20:.5f} --scene-ss {d/20:.5f} --descr-rad {d/5:.5f} --cg-size {d/20:.5f} --cg-thresh 5')
" "$TMP/lengths/detections.json")"
}
percept_lengths "$MILK/milk.pcd"
run_case milk-percept-lengths "$MILK/milk_cartoon_all_small_clorox.pcd" "$MILK/milk.pcd" txt \
  "$MILK/gt_milk_to_scene.txt"
if [ -f "$BUN/scene_bunny_x2.pcd" ]; then
  percept_lengths "$DATA/bunny/bun_zipper.ply"
  PCL_ARGS+=(--model-normals-outward)  # a complete model, as on the synthetic scenes below
  run_case bunny-percept-lengths "$BUN/scene_bunny_x2.pcd" "$DATA/bunny/bun_zipper.ply" json \
    "$BUN/ground_truth.json" --viewpoint outward
fi

# The synthetic scenes of recognition3d_data_tests (8 scenes of 1-5 bunnies
# on a table, 30% occluded, noise 0.5% of D; model: 60000 points sampled on
# bun_zipper.ply), written to files: percept's defaults, PCL's recipe at the
# tutorial's lengths, and at percept's lengths with the model's normals turned
# outward (--model-normals-outward: PCL orients normals toward the origin,
# which flips about half of a complete model's). One run per scene; recall
# over the 26 instances, precision over the detections, median time per scene.
cmake --build "$BUILD" --target recognition3d_synthetic_bench -j2 >/dev/null
SYN="$TMP/synthetic"
mkdir -p "$SYN"
"$BUILD/tests/bench/recognition3d_synthetic_bench" "$DATA/bunny/bun_zipper.ply" "$SYN" 8 >/dev/null
percept_lengths "$SYN/model.pcd"
SYN_PCL_ARGS=("${PCL_ARGS[@]}" --model-normals-outward)
export OURS_JSON="$TMP/syn_ours/detections.json"
declare -A times found dets objects right
for tool in percept pcl-tutorial pcl-percept-lengths; do
  times[$tool]=""; found[$tool]=0; dets[$tool]=0; objects[$tool]=0; right[$tool]=0
done
for s in $(seq 0 7); do
  "$BUILD/apps/percept/percept" recognize --scene "$SYN/scene_$s.pcd" --models "$SYN/model.pcd" \
    --out "$TMP/syn_ours" >/dev/null 2>&1
  for tool in percept pcl-tutorial pcl-percept-lengths; do
    json="$TMP/syn_ours/detections.json"
    if [ "$tool" != percept ]; then
      args=()
      [ "$tool" = pcl-percept-lengths ] && args=("${SYN_PCL_ARGS[@]}")
      "$BUILD/tests/bench/recognition3d_pcl_bench" --model "$SYN/model.pcd" --scene "$SYN/scene_$s.pcd" \
        --out "$TMP/syn_pcl.json" ${args[@]+"${args[@]}"} >/dev/null 2>&1
      json="$TMP/syn_pcl.json"
    fi
    read -r t n c k r <<<"$(score "$tool" "$json" json "$SYN/scene_$s.json")"
    echo "synthetic scene $s: $tool ${t} s, $k instances, $c found, $n detections ($r right)"
    times[$tool]="${times[$tool]} $t"; found[$tool]=$((found[$tool] + c)); dets[$tool]=$((dets[$tool] + n))
    objects[$tool]=$((objects[$tool] + k)); right[$tool]=$((right[$tool] + r))
  done
done
echo "synthetic: PCL at percept's lengths is run with ${SYN_PCL_ARGS[*]}"
for tool in percept pcl-tutorial pcl-percept-lengths; do
  # shellcheck disable=SC2086
  echo "synthetic: $tool median $(median ${times[$tool]}) s per scene, recall ${found[$tool]}/${objects[$tool]}, precision ${right[$tool]}/${dets[$tool]}"
done
