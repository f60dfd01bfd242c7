#!/usr/bin/env bash
# percept's occupancy mapping against OctoMap 1.9's graph2tree (Debian
# octomap-tools), in one go, on the same input with the same settings:
#   - a scan graph simulated in ../shared/datasets/3d/mapping/octomap/geb079.bt
#     (the corridor loop: 170 VLP-16-like scans, 947k points; maps_bench
#     simulate), written in OctoMap's .graph format;
#   - graph2tree -i sim.graph -o ref.bt -res RES (REPEATS runs): its printed
#     "time to insert scans", and the wall time of the whole command;
#   - ours (REPEATS runs): maps_bench insert (OccupancyMap::Insert, THREADS
#     threads: its insertion time), and `percept map --graph sim.graph
#     --no-optimize --maps occupancy` for the wall time of the whole command
#     (it also writes occupied.ply and top.png);
#   - the trees compared: our .bt and .ot byte for byte against graph2tree's,
#     node counts and file sizes;
#   - scan_graph (ICP + loop closure) on the odometry-posed scans (2% drift):
#     time per matched scan pair (one run).
# Prints every run, then medians and ratios graph2tree/percept.
# Usage: tests/bench/maps.sh    env: RES (0.08) REPEATS (3) THREADS (2) KEEP=1
# Skips (exit 0) with a message when the data or graph2tree are absent.
# Run it under the machine's lock: flock /tmp/percept-build.lock tests/bench/maps.sh
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
MAP="$ROOT/../shared/datasets/3d/mapping/octomap/geb079.bt"
BUILD="$ROOT/build"
RES="${RES:-0.08}"
REPEATS="${REPEATS:-3}"
THREADS="${THREADS:-2}"
if [ ! -f "$MAP" ]; then echo "maps: $MAP not found; skipped"; exit 0; fi
if ! command -v graph2tree >/dev/null; then
  echo "maps: graph2tree not found (Debian package octomap-tools); skipped"; exit 0
fi
cmake --build "$BUILD" --target maps_bench percept >/dev/null
BENCH="$BUILD/tests/bench/maps_bench"
PERCEPT="$BUILD/apps/percept/percept"
TMP="$(mktemp -d /tmp/percept-maps-bench-XXXXXX)"
if [ -z "${KEEP:-}" ]; then trap 'rm -rf "$TMP"' EXIT; else echo "keeping $TMP"; fi

"$BENCH" simulate "$MAP" "$TMP/sim.graph" 2>/dev/null
now() { date +%s.%N; }
median() { sort -g | awk '{a[NR]=$1} END {print (NR%2) ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2}'; }

: >"$TMP/ref_insert"; : >"$TMP/ref_wall"; : >"$TMP/our_insert"; : >"$TMP/our_wall"
for i in $(seq "$REPEATS"); do
  t0=$(now)
  graph2tree -i "$TMP/sim.graph" -o "$TMP/ref.bt" -res "$RES" >"$TMP/g2t.log" 2>&1
  t1=$(now)
  ins=$(awk '/time to insert scans/ {print $5}' "$TMP/g2t.log")
  wall=$(echo "$t1 - $t0" | bc -l)
  echo "graph2tree run $i: insert $ins s, wall $wall s"
  echo "$ins" >>"$TMP/ref_insert"; echo "$wall" >>"$TMP/ref_wall"

  ours=$(taskset -c 0-$((THREADS - 1)) "$BENCH" insert "$TMP/sim.graph" "$RES" "$TMP/ours" 2>/dev/null)
  ins=$(echo "$ours" | awk '{print $2}')
  rm -rf "$TMP/out"
  t0=$(now)
  "$PERCEPT" map --graph "$TMP/sim.graph" --no-optimize --maps occupancy --resolution "$RES" \
    --threads "$THREADS" --out "$TMP/out" >"$TMP/percept.log" 2>&1
  t1=$(now)
  wall=$(echo "$t1 - $t0" | bc -l)
  echo "percept    run $i: insert $ins s, wall $wall s ($ours)"
  echo "$ins" >>"$TMP/our_insert"; echo "$wall" >>"$TMP/our_wall"
done

same_bt=no; same_ot=no
cmp -s "$TMP/ours.bt" "$TMP/ref.bt" && same_bt=yes
cmp -s "$TMP/ours.ot" "$TMP/ref.bt.ot" && same_ot=yes
cmp -s "$TMP/out/occupancy_map/map.bt" "$TMP/ref.bt" || same_bt="$same_bt (percept map: differs)"
"$BENCH" same "$TMP/ours.bt" "$TMP/ref.bt" 2>/dev/null || true
ref_nodes=$(awk '/Tree size:/ {print $3; exit}' "$TMP/g2t.log")
echo "nodes: graph2tree $ref_nodes (full tree), ours $(awk '{print $4}' <<<"$ours")"
echo "files: graph2tree .bt $(stat -c %s "$TMP/ref.bt") B, .ot $(stat -c %s "$TMP/ref.bt.ot") B;" \
     "ours .bt $(stat -c %s "$TMP/ours.bt") B, .ot $(stat -c %s "$TMP/ours.ot") B"
echo "identical .bt: $same_bt; identical .ot: $same_ot"

ri=$(median <"$TMP/ref_insert"); oi=$(median <"$TMP/our_insert")
rw=$(median <"$TMP/ref_wall"); ow=$(median <"$TMP/our_wall")
printf 'median insertion: graph2tree %.3f s, percept %.3f s -> %.2fx faster\n' "$ri" "$oi" "$(echo "$ri / $oi" | bc -l)"
printf 'median wall:      graph2tree %.3f s, percept %.3f s -> %.2fx faster\n' "$rw" "$ow" "$(echo "$rw / $ow" | bc -l)"

echo "scan_graph on the odometry-posed scans:"
taskset -c 0-$((THREADS - 1)) "$BENCH" scan_graph "$TMP/sim.odo.graph" 2>/dev/null
