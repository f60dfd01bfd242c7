#!/usr/bin/env bash
# Multi-scan alignment of the ten Stanford bunny scans (issue 8's bunny
# test), percept's scan_graph against Open3D 0.16's multiway registration
# (python3-open3d: the tutorial's pose graph of pairwise point-to-plane ICP
# edges with the information of their correspondences, bun000 fixed), in one
# go from the same start: bun.conf with every other scan turned 5 degrees
# about a random axis through its centroid and moved 5 mm (seeded). Both at
# the same matching voxel V and correspondence distance 2V, pairs kept at ICP
# fitness >= 0.3. Prints, per tool and voxel, the time and each scan's
# rotation and centroid error against bun.conf; also Open3D started from
# bun.conf itself, which shows how far the data's own ICP optimum lies from it,
# and how well bun.conf's, percept's and Open3D's poses fit the overlaps.
# Usage: tests/bench/bunny_multiway.sh   env: VOXELS ("0.001 0.0005")
# Run it under the machine's lock: flock /tmp/percept-build.lock tests/bench/bunny_multiway.sh
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
BUILD="$ROOT/build"
DATA="$ROOT/../shared/datasets/3d/bunny"
VOXELS="${VOXELS:-0.001 0.0005}"
PY=/usr/bin/python3
HELPER="$ROOT/tests/bench/bunny_multiway.py"
if [ ! -f "$DATA/bun.conf" ]; then echo "bunny_multiway: $DATA not found; skipped"; exit 0; fi
if ! "$PY" -c "import open3d" 2>/dev/null; then
  echo "bunny_multiway: python3-open3d is not installed (apt-get install python3-open3d); skipped"
  exit 0
fi
cmake --build "$BUILD" --target percept -j2 >/dev/null
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
"$PY" "$HELPER" start "$DATA" "$TMP"
for v in $VOXELS; do
  d=$("$PY" -c "print(2 * $v)")
  cat >"$TMP/scan_graph.yaml" <<YAML
version: 1
stages:
  - scan_graph: {scans: "$TMP/scans", poses: "$TMP/start.txt", pose_role: initial_guess, voxel: $v, max_distance: $d, loop_min_separation: 1, loop_proximity_candidates: 9, loop_descriptor_candidates: 0, loop_min_fitness: 0.3}
YAML
  rm -rf "$TMP/ws"
  start=$(date +%s.%N)
  "$BUILD/apps/percept/percept" run "$TMP/scan_graph.yaml" --workspace "$TMP/ws" >"$TMP/percept.log" 2>&1
  end=$(date +%s.%N)
  echo "voxel $v m: percept scan_graph, $("$PY" -c "print(f'{$end - $start:.2f}')") s whole run"
  "$PY" "$HELPER" score "$DATA" "$TMP/ws/scan_graph/scan_graph/poses.txt"
  "$PY" "$HELPER" open3d "$DATA" "$TMP/start.txt" "$TMP/open3d.txt" "$v" 2>/dev/null | grep -v DEBUG |
    sed "s/^/voxel $v m: /"
  "$PY" "$HELPER" score "$DATA" "$TMP/open3d.txt"
  "$PY" "$HELPER" open3d "$DATA" "$TMP/exact.txt" "$TMP/open3d_exact.txt" "$v" 2>/dev/null |
    grep -v DEBUG | sed "s/^/voxel $v m, started from bun.conf itself: /"
  "$PY" "$HELPER" score "$DATA" "$TMP/open3d_exact.txt" | tail -1
  cp "$TMP/ws/scan_graph/scan_graph/poses.txt" "$TMP/percept.txt"
  echo "voxel $v m: how well each fits the overlaps (bun.conf, percept, Open3D):"
  "$PY" "$HELPER" fit "$DATA" bun.conf "$TMP/percept.txt" "$TMP/open3d.txt" 2>/dev/null | grep -v DEBUG
done
