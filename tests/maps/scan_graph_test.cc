// scan_graph on synthetic data with exact answers: the ICP matcher (known
// motions, the odometry prior in a degenerate direction, the information
// matrix), and the graph on scans simulated in a furnished box room.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "percept/maps/occupancy_map.h"
#include "percept/maps/scan_graph.h"
#include "percept/maps/simulator.h"
#include "percept/maps/trajectory.h"

namespace percept::maps {
namespace {

Rigid3 Motion(double yaw_deg, const Eigen::Vector3d& t) {
  return Rigid3(Eigen::Quaterniond(Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d(0.2, 0.1, 1).normalized())), t);
}

// A smooth non-symmetric surface patch (every motion observable), 1 cm
// sampling, with normals from the analytic gradient.
PointSet Surface(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  PointSet p;
  p.Resize(n);
  p.normals.resize(3, n);
  for (int i = 0; i < n; ++i) {
    const double x = u(rng), y = u(rng);
    const double z = 0.3 * std::sin(2.5 * x) * std::cos(1.7 * y) + 0.2 * x * y;
    const double dzdx = 0.75 * std::cos(2.5 * x) * std::cos(1.7 * y) + 0.2 * y;
    const double dzdy = -0.51 * std::sin(2.5 * x) * std::sin(1.7 * y) + 0.2 * x;
    p.positions.col(i) << x, y, z;
    p.normals.col(i) = Eigen::Vector3d(-dzdx, -dzdy, 1).normalized().cast<float>();
  }
  return p;
}

PointSet Moved(const PointSet& p, const Rigid3& t) {
  PointSet out = p;
  for (Eigen::Index i = 0; i < p.positions.cols(); ++i) out.positions.col(i) = t * p.positions.col(i);
  return out;
}

TEST(MatchScans, RecoversAKnownMotion) {
  const PointSet target = Surface(20000, 1);
  const Rigid3 truth = Motion(4, {0.05, -0.03, 0.02});  // target_from_source
  const PointSet source = Moved(Surface(8000, 2), truth.Inverse());
  ScanMatchOptions o;
  o.max_correspondence_distance = 0.2;
  const ScanMatch m = MatchScans(source, target, Rigid3(), o);
  EXPECT_TRUE(m.converged);
  EXPECT_GT(m.fitness, 0.95);
  EXPECT_LT((m.target_from_source.translation - truth.translation).norm(), 2e-3);
  EXPECT_LT(RotationAngleDeg(m.target_from_source.rotation * truth.rotation.conjugate()), 0.1);
  // The information is symmetric positive definite.
  EXPECT_LT((m.information - m.information.transpose()).norm(), 1e-6 * m.information.norm());
  EXPECT_GT(m.information.ldlt().vectorD().minCoeff(), 0);
}

// A floor and two walls along x: nothing fixes the translation along x.
PointSet Corridor(uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  PointSet p;
  const int n = 9000;
  p.Resize(n);
  p.normals.resize(3, n);
  for (int i = 0; i < n; ++i) {
    const double x = -5 + 10 * u(rng);
    switch (i % 3) {
      case 0: p.positions.col(i) << x, -1 + 2 * u(rng), 0; p.normals.col(i) << 0, 0, 1; break;
      case 1: p.positions.col(i) << x, -1, 2 * u(rng); p.normals.col(i) << 0, 1, 0; break;
      default: p.positions.col(i) << x, 1, 2 * u(rng); p.normals.col(i) << 0, -1, 0; break;
    }
  }
  return p;
}

TEST(MatchScans, TheOdometryPriorDecidesWhatTheGeometryCannot) {
  const PointSet target = Corridor(3);
  const PointSet source = Corridor(4);  // the same corridor, truly at the identity
  ScanMatchOptions o;
  o.max_correspondence_distance = 0.3;
  // The geometry says nothing about x: the information's x,x entry is
  // negligible against y,y and z,z.
  const ScanMatch free = MatchScans(source, target, Rigid3(), o);
  EXPECT_LT(free.information(0, 0), 1e-6 * free.information(1, 1));
  EXPECT_GT(free.information(2, 2), 0.1 * free.information(1, 1));
  // With a prior at x = 0.3 m (an odometry that moved 0.3 m), the match takes
  // it along x and keeps the geometry's y, z.
  optim::Matrix6d info = optim::Matrix6d::Identity() * 1e4;
  const std::pair<Rigid3, optim::Matrix6d> prior(Rigid3(Eigen::Quaterniond::Identity(), {0.3, 0.05, 0}), info);
  const ScanMatch m = MatchScans(source, target, Rigid3(), o, &prior);
  EXPECT_NEAR(m.target_from_source.translation.x(), 0.3, 1e-3);
  EXPECT_NEAR(m.target_from_source.translation.y(), 0.0, 5e-3) << "the walls fix y";
  EXPECT_NEAR(m.target_from_source.translation.z(), 0.0, 5e-3) << "the floor fixes z";
}

// A 10 x 8 x 3 m room with furniture, simulated scans along a loop.
struct Room {
  OccupancyMap map;
  std::vector<Rigid3> truth;
  std::vector<Scan> scans;
};

Room MakeRoom() {
  Room r;
  r.map = OccupancyMap::Create(0.05).value();
  r.map.SetBox({-5.2, -4.2, -0.2}, {5.2, 4.2, 3.2}, Occupancy::kOccupied);
  r.map.SetBox({-5, -4, 0}, {5, 4, 3}, Occupancy::kFree);
  r.map.SetBox({-3, -3, 0}, {-2, -2.2, 1.2}, Occupancy::kOccupied);
  r.map.SetBox({1.5, 2.0, 0}, {3.2, 2.6, 0.8}, Occupancy::kOccupied);
  r.map.SetBox({3.5, -3.0, 0}, {4.0, -1.0, 2.0}, Occupancy::kOccupied);
  r.map.SetBox({-0.4, 0.5, 0}, {0.1, 1.0, 2.5}, Occupancy::kOccupied);
  r.truth = InterpolatePath({{-3.5, -1, 1}, {2.5, -1.5, 1}, {2.5, 1.2, 1}, {-3.5, 1.5, 1}, {-3.5, -1, 1}},
                            PathOptions{0.7, 30}).value();
  SensorModel sensor;
  sensor.horizontal_beams = 180;
  sensor.vertical_angles_deg = SensorModel::UniformAngles(-20, 20, 8);
  sensor.range_noise_sigma = 0.005;
  r.scans = Simulate(r.map, r.truth, sensor).value();
  return r;
}

TEST(ScanGraph, LoopClosureBeatsDriftingOdometryInAFurnishedRoom) {
  Room room = MakeRoom();
  OdometryNoise noise;
  noise.translation_fraction = 0.03;
  noise.yaw_deg_per_metre = 2.0;
  noise.seed = 5;
  const Odometry odo = SimulateOdometry(room.truth, noise);
  for (size_t k = 0; k < room.scans.size(); ++k) room.scans[k].world_from_sensor = odo.poses[k];
  ScanGraphOptions o;
  o.voxel = 0.05;
  o.loop_descriptor_candidates = 0;
  StatusOr<ScanGraphResult> r = BuildScanGraph(room.scans, o);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  const double before = AbsoluteTrajectoryError(odo.poses, room.truth)->rmse_m;
  const double after = AbsoluteTrajectoryError(r->poses, room.truth)->rmse_m;
  std::printf("room: %zu scans, ATE odometry %.4f m -> %.4f m, %zu loop closures\n",
              room.scans.size(), before, after, r->loop_verified);
  EXPECT_EQ(r->components, 1u);
  EXPECT_EQ(r->sequential_failures, 0u);
  EXPECT_GT(r->loop_verified, 0u);
  EXPECT_LT(after * 3, before);
  ASSERT_EQ(r->graph.vertices.size(), room.scans.size());
  EXPECT_TRUE(r->graph.vertices[0].fixed);
}

TEST(ScanGraph, ADisconnectedSequenceIsReportedNotCrashed) {
  Room room = MakeRoom();
  // No poses; scan 3 replaced by a scan of something else entirely, far away.
  for (Scan& s : room.scans) s.has_pose = false;
  std::vector<Scan> scans(room.scans.begin(), room.scans.begin() + 6);
  scans[3].points.positions.array() += 500.0;
  ScanGraphOptions o;
  o.voxel = 0.05;
  o.loop_closure = false;
  StatusOr<ScanGraphResult> r = BuildScanGraph(scans, o);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_GE(r->components, 2u);
  EXPECT_GE(r->sequential_failures, 2u);
  ASSERT_EQ(r->poses.size(), scans.size());
  for (const Rigid3& p : r->poses) EXPECT_TRUE(p.translation.allFinite());
}

TEST(ScanGraph, BadInputIsRefused) {
  std::vector<Scan> one(1);
  one[0].points = Surface(100, 1);
  EXPECT_FALSE(BuildScanGraph(one).ok()) << "one scan";
  std::vector<Scan> with_empty(2);
  with_empty[0].points = Surface(100, 1);
  with_empty[1].name = "empty";
  StatusOr<ScanGraphResult> r = BuildScanGraph(with_empty);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("'empty'"), std::string::npos) << r.status().message();
  ScanGraphOptions o;
  o.min_fitness = 2;
  EXPECT_FALSE(o.Check().ok());
}

}  // namespace
}  // namespace percept::maps
