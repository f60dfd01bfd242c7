// Helper of tests/bench/maps.sh.
//   maps_bench simulate MAP.bt OUT.graph [YAW_DEG_PER_M]
//       simulates the geb079 corridor loop (VLP-16-like, 1 cm noise) and
//       writes the scans with their true poses as an OctoMap .graph, and the
//       odometry-posed scans as OUT.odo.graph (2% drift).
//   maps_bench insert IN.graph RES OUT_PREFIX
//       our insertion (OccupancyMap::Insert, all cores); prints the insertion
//       time and nodes, writes OUT_PREFIX.ot and OUT_PREFIX.bt.
//   maps_bench same A.bt B.bt
//       exit 0 when both trees are identical (structure and states).
//   maps_bench scan_graph IN.odo.graph
//       scan_graph (ICP + loop closure) on the odometry-posed scans: time per
//       matched pair.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "percept/maps/occupancy_map.h"
#include "percept/maps/scan_graph.h"
#include "percept/maps/scans.h"
#include "percept/maps/simulator.h"

using namespace percept;
using namespace percept::maps;

namespace {

int Fail(const Status& s) {
  std::fprintf(stderr, "maps_bench: %s\n", s.message().c_str());
  return 1;
}

int Simulate(const std::string& map_path, const std::string& out, double yaw) {
  StatusOr<OccupancyMap> map = OccupancyMap::Read(map_path);
  if (!map.ok()) return Fail(map.status());
  StatusOr<std::vector<Rigid3>> path = InterpolatePath(Geb079CorridorLoop());
  if (!path.ok()) return Fail(path.status());
  SensorModel sensor = SensorModel::Lidar16();
  sensor.seed = 7;
  StatusOr<std::vector<Scan>> scans = maps::Simulate(*map, *path, sensor);
  if (!scans.ok()) return Fail(scans.status());
  Status s = WriteScanGraph(out, *scans);
  if (!s.ok()) return Fail(s);
  OdometryNoise noise;
  noise.translation_fraction = 0.02;
  noise.yaw_deg_per_metre = yaw;
  noise.seed = 11;
  const Odometry odo = SimulateOdometry(*path, noise);
  for (size_t k = 0; k < scans->size(); ++k) (*scans)[k].world_from_sensor = odo.poses[k];
  s = WriteScanGraph(out.substr(0, out.size() - 6) + ".odo.graph", *scans);
  if (!s.ok()) return Fail(s);
  size_t points = 0;
  for (const Scan& sc : *scans) points += sc.points.size();
  std::printf("simulated %zu scans, %zu points, odometry end error %.3f m\n", scans->size(),
              points, odo.end_position_error);
  return 0;
}

int Insert(const std::string& graph, double res, const std::string& prefix) {
  StatusOr<std::vector<Scan>> scans = ReadScanGraph(graph);
  if (!scans.ok()) return Fail(scans.status());
  OccupancyOptions o;
  o.resolution = res;
  OccupancyMap map(o);
  StatusOr<InsertStats> stats = map.Insert(*scans);
  if (!stats.ok()) return Fail(stats.status());
  const size_t nodes = map.Stats().nodes;
  Status s = map.WriteOt(prefix + ".ot");
  if (s.ok()) s = map.WriteBt(prefix + ".bt");
  if (!s.ok()) return Fail(s);
  std::printf("insert_s %.4f nodes %zu points %zu\n", stats->time_s, nodes, stats->points);
  return 0;
}

int Same(const std::string& a, const std::string& b) {
  StatusOr<OccupancyMap> ma = OccupancyMap::Read(a), mb = OccupancyMap::Read(b);
  if (!ma.ok()) return Fail(ma.status());
  if (!mb.ok()) return Fail(mb.status());
  const bool same = ma->SameTree(*mb, false);
  std::printf("%s: %zu vs %zu nodes\n", same ? "identical" : "DIFFERENT", ma->Stats().nodes,
              mb->Stats().nodes);
  return same ? 0 : 3;
}

int Graph(const std::string& graph) {
  StatusOr<std::vector<Scan>> scans = ReadScanGraph(graph);
  if (!scans.ok()) return Fail(scans.status());
  ScanGraphOptions o;
  o.voxel = 0.1;
  StatusOr<ScanGraphResult> r = BuildScanGraph(*scans, o);
  if (!r.ok()) return Fail(r.status());
  std::printf("scan_graph_s %.3f matching_s %.3f pairs %zu ms_per_pair %.2f loop_closures %zu\n",
              r->time_s, r->matching_time_s, r->matched_pairs,
              1000 * r->matching_time_s / r->matched_pairs, r->loop_verified);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string mode = argc > 1 ? argv[1] : "";
  if (mode == "simulate" && argc >= 4) return Simulate(argv[2], argv[3], argc > 4 ? std::atof(argv[4]) : 1.5);
  if (mode == "insert" && argc == 5) return Insert(argv[2], std::atof(argv[3]), argv[4]);
  if (mode == "same" && argc == 4) return Same(argv[2], argv[3]);
  if (mode == "scan_graph" && argc == 3) return Graph(argv[2]);
  std::fprintf(stderr,
               "usage: maps_bench simulate MAP.bt OUT.graph [YAW] | insert IN.graph RES PREFIX | "
               "same A.bt B.bt | scan_graph IN.odo.graph\n");
  return 2;
}
