// Graph SLAM and occupancy mapping on scans simulated in OctoMap's real map of
// Freiburg building 079 (../shared/datasets/3d/mapping/octomap/geb079.bt): a
// 67 m loop along its corridor (Geb079CorridorLoop), a VLP-16-like sensor,
// odometry drifting by 2% of the distance travelled. Skipped, saying so, without the data.
#include <gtest/gtest.h>

#include <filesystem>

#include "percept/maps/occupancy_map.h"
#include "percept/maps/scan_graph.h"
#include "percept/maps/simulator.h"
#include "percept/maps/trajectory.h"

namespace percept::maps {
namespace {

const std::string kGeb079 = std::string(PERCEPT_SHARED_DATASETS) + "/3d/mapping/octomap/geb079.bt";

struct Corridor {
  OccupancyMap source;
  std::vector<Rigid3> truth;
  std::vector<Scan> scans;  // poses: odometry
  Odometry odometry;
};

// Built once for the tests of this file.
const Corridor& SimulatedCorridor() {
  static Corridor* corridor = [] {
    auto* c = new Corridor;
    StatusOr<OccupancyMap> map = OccupancyMap::Read(kGeb079);
    EXPECT_TRUE(map.ok()) << map.status().ToString();
    if (!map.ok()) return c;
    c->source = std::move(map).value();
    StatusOr<std::vector<Rigid3>> path = InterpolatePath(Geb079CorridorLoop());
    EXPECT_TRUE(path.ok()) << path.status().ToString();
    if (!path.ok()) return c;
    c->truth = *path;
    SensorModel sensor = SensorModel::Lidar16();
    sensor.seed = 7;
    SimulationReport report;
    StatusOr<std::vector<Scan>> scans = Simulate(c->source, c->truth, sensor, {}, &report);
    EXPECT_TRUE(scans.ok()) << scans.status().ToString();
    if (!scans.ok()) return c;
    c->scans = std::move(scans).value();
    OdometryNoise noise;
    // 2% drift: per step a translation error of 2% of the step (per axis)
    // and a heading error of 1.5 degrees per metre; the odometry ends 1.42 m
    // (2.1% of the 66.7 m) from the truth.
    noise.translation_fraction = 0.02;
    noise.yaw_deg_per_metre = 1.5;
    noise.seed = 11;
    c->odometry = SimulateOdometry(c->truth, noise);
    for (size_t k = 0; k < c->scans.size(); ++k) c->scans[k].world_from_sensor = c->odometry.poses[k];
    std::printf("corridor: %zu scans, %zu points, %.1f m, odometry end error %.3f m, %.2f s "
                "simulation\n",
                c->scans.size(), report.points, c->odometry.path_length,
                c->odometry.end_position_error, report.seconds);
    return c;
  }();
  return *corridor;
}

#define SKIP_WITHOUT_DATA()                                                  \
  if (!std::filesystem::exists(kGeb079)) {                                   \
    GTEST_SKIP() << "shared dataset not found: " << kGeb079                  \
                 << " (../shared/datasets is not available on this machine)"; \
  }

ScanGraphOptions CorridorOptions() {
  ScanGraphOptions o;
  o.voxel = 0.1;
  return o;
}

double Ate(const std::vector<Rigid3>& estimate, const std::vector<Rigid3>& truth) {
  StatusOr<AteResult> ate = AbsoluteTrajectoryError(estimate, truth);
  EXPECT_TRUE(ate.ok()) << ate.status().ToString();
  return ate.ok() ? ate->rmse_m : INFINITY;
}

// One deliberately wrong loop closure added to the graph of `r`: the ATE
// stays within 10% of the clean result. (Part of the test below: ctest runs
// each test in a process of its own, and the graph takes a minute to build.)
void ExpectOneWrongLoopClosureDoesNotBendTheMap(const Corridor& c, const ScanGraphResult& result) {
  const ScanGraphResult* r = &result;
  const double clean = Ate(r->poses, c.truth);
  // A confident loop closure between scans 10 m apart, claiming they
  // coincide: what a corridor's look-alike places can produce.
  optim::PoseGraph graph = r->graph;
  size_t far = 0;
  for (size_t k = 0; k < c.truth.size(); ++k) {
    if ((c.truth[k].translation - c.truth[5].translation).norm() > 10) {
      far = k;
      break;
    }
  }
  ASSERT_GT(far, 0u);
  optim::PoseGraphEdge wrong;
  wrong.from = 5;
  wrong.to = static_cast<int64_t>(far);
  wrong.measurement = Rigid3();
  wrong.loop_closure = true;
  // As confident as the median verified loop closure.
  std::vector<double> traces;
  for (const optim::PoseGraphEdge& e : graph.edges) {
    if (e.loop_closure) traces.push_back(e.information.trace());
  }
  ASSERT_FALSE(traces.empty());
  std::nth_element(traces.begin(), traces.begin() + traces.size() / 2, traces.end());
  wrong.information = optim::Matrix6d::Identity() * (traces[traces.size() / 2] / 6);
  graph.edges.push_back(wrong);
  optim::PoseGraphOptions po;
  po.loop_closure_robustness = optim::LoopClosureRobustness::kSwitchable;
  StatusOr<optim::PoseGraphSummary> s = optim::OptimizePoseGraph(&graph, po);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  std::vector<Rigid3> poses;
  for (const optim::PoseGraphVertex& v : graph.vertices) poses.push_back(v.world_from_node);
  const double with_wrong = Ate(poses, c.truth);
  std::printf("corridor: ATE clean %.4f m, with a wrong loop closure %.4f m; the wrong edge "
              "rejected: %d\n",
              clean, with_wrong, s->loop_closures.back().rejected);
  EXPECT_TRUE(s->loop_closures.back().rejected);
  EXPECT_LE(with_wrong, 1.1 * clean);
  // Without robustness it does bend the map: the test has teeth.
  optim::PoseGraph plain = r->graph;
  plain.edges.push_back(wrong);
  po.loop_closure_robustness = optim::LoopClosureRobustness::kNone;
  ASSERT_TRUE(optim::OptimizePoseGraph(&plain, po).ok());
  poses.clear();
  for (const optim::PoseGraphVertex& v : plain.vertices) poses.push_back(v.world_from_node);
  EXPECT_GT(Ate(poses, c.truth), 2 * clean);
}

TEST(CorridorSlam, LoopClosureCutsTheOdometryErrorFivefoldAndOneWrongClosureDoesNotBendIt) {
  SKIP_WITHOUT_DATA();
  const Corridor& c = SimulatedCorridor();
  ASSERT_FALSE(c.scans.empty());
  const StatusOr<ScanGraphResult> r = BuildScanGraph(c.scans, CorridorOptions());
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  const double odo = Ate(c.odometry.poses, c.truth);
  const double slam = Ate(r->poses, c.truth);
  std::printf("corridor: ATE odometry %.4f m, scan_graph %.4f m (%.1fx); %zu sequential edges "
              "(%zu failed), %zu loop candidates, %zu verified, %zu rejected; %.2f s matching "
              "(%zu pairs, %.1f ms per pair), %.3f s optimising\n",
              odo, slam, odo / slam, r->sequential_edges, r->sequential_failures,
              r->loop_candidates, r->loop_verified, r->loop_rejected, r->matching_time_s,
              r->matched_pairs, 1000 * r->matching_time_s / r->matched_pairs,
              r->optimisation_time_s);
  EXPECT_GT(r->loop_verified, 10u);
  // Measured 2026-12-14: 0.462 m -> 0.061 m (7.6x). The simulated world is
  // made of 8 cm voxels whose faces two viewpoints see differently, which
  // limits a single ICP match to about 1 cm and 0.2 degrees.
  EXPECT_LT(slam * 5, odo);
  ExpectOneWrongLoopClosureDoesNotBendTheMap(c, *r);
}

TEST(CorridorSlam, MlsMatchingAsTheConstraintSource) {
  SKIP_WITHOUT_DATA();
  const Corridor& c = SimulatedCorridor();
  ASSERT_FALSE(c.scans.empty());
  ScanGraphOptions o = CorridorOptions();
  o.matcher = ScanGraphOptions::Matcher::kMls;
  o.mls_cell_size = 0.2;
  o.loop_descriptor_candidates = 0;  // proximity candidates only (the ICP test covers both)
  StatusOr<ScanGraphResult> r = BuildScanGraph(c.scans, o);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  const double odo = Ate(c.odometry.poses, c.truth);
  const double slam = Ate(r->poses, c.truth);
  std::printf("corridor (MLS matching): ATE odometry %.4f m, scan_graph %.4f m (%.1fx); %zu "
              "sequential edges (%zu failed), %zu loop closures verified, %zu rejected; %.2f s "
              "matching (%.1f ms per pair)\n",
              odo, slam, odo / slam, r->sequential_edges, r->sequential_failures,
              r->loop_verified, r->loop_rejected, r->matching_time_s,
              1000 * r->matching_time_s / r->matched_pairs);
  // Measured 2026-12-14: 0.462 m -> 0.166 m (2.8x): MLS maps of a single
  // VLP-16 scan are sparse, so its constraints are weaker than ICP's.
  EXPECT_LT(slam * 2, odo);
}

TEST(CorridorSlam, OccupancyMapOfTheScansAgreesWithTheSourceMap) {
  SKIP_WITHOUT_DATA();
  const Corridor& c = SimulatedCorridor();
  ASSERT_FALSE(c.scans.empty());
  // The scans at their true poses, noise-free. The simulator puts a hit on
  // the face of the voxel the ray enters; 1 mm further along the ray puts it
  // inside that voxel (on the face, rounding would decide).
  SensorModel sensor = SensorModel::Lidar16();
  sensor.range_noise_sigma = 0;
  StatusOr<std::vector<Scan>> scans = Simulate(c.source, c.truth, sensor);
  ASSERT_TRUE(scans.ok()) << scans.status().ToString();
  for (Scan& s : *scans) {
    for (Eigen::Index i = 0; i < s.points.positions.cols(); ++i) {
      const Eigen::Vector3d p = s.points.positions.col(i);
      s.points.positions.col(i) = p + 0.001 * p.normalized();
    }
  }
  OccupancyOptions o;
  o.resolution = c.source.resolution();
  OccupancyMap map(o);
  StatusOr<InsertStats> stats = map.Insert(*scans);
  ASSERT_TRUE(stats.ok()) << stats.status().ToString();
  map.ToMaxLikelihood();
  size_t ours_occupied = 0, both_occupied = 0;
  for (const Voxel& v : map.OccupiedVoxels()) {
    ++ours_occupied;
    if (c.source.At(v.center) == Occupancy::kOccupied) ++both_occupied;
  }
  // Recall over the source's occupied voxels that our scans observed (known
  // in our map). Pruned source nodes span several leaves: each leaf centre
  // counts.
  size_t source_occupied_seen = 0, recalled = 0;
  for (const Voxel& v : c.source.OccupiedVoxels()) {
    const int n = static_cast<int>(std::lround(v.size / o.resolution));
    const Eigen::Vector3d first = v.center - 0.5 * (n - 1) * o.resolution * Eigen::Vector3d::Ones();
    for (int x = 0; x < n; ++x) {
      for (int y = 0; y < n; ++y) {
        for (int z = 0; z < n; ++z) {
          const Occupancy ours = map.At(first + o.resolution * Eigen::Vector3d(x, y, z));
          if (ours == Occupancy::kUnknown) continue;
          ++source_occupied_seen;
          if (ours == Occupancy::kOccupied) ++recalled;
        }
      }
    }
  }
  const double precision = static_cast<double>(both_occupied) / ours_occupied;
  const double recall = static_cast<double>(recalled) / source_occupied_seen;
  std::printf("corridor occupancy at %.2f m: %zu occupied leaves, precision %.4f, recall %.4f "
              "(%zu observed source voxels), insertion %.2f s\n",
              o.resolution, ours_occupied, precision, recall, source_occupied_seen, stats->time_s);
  EXPECT_GE(precision, 0.95);
  EXPECT_GE(recall, 0.95);
}

}  // namespace
}  // namespace percept::maps
