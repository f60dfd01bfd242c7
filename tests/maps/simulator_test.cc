// Scan simulator on synthetic maps with exact answers: a closed box room
// (walls of occupied voxels around free space), ranges against the exact
// wall distance, noise statistics, rays to nowhere, determinism, paths and
// odometry drift.
#include "percept/maps/simulator.h"

#include <gtest/gtest.h>
#include <octomap/OcTree.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "percept/maps/occupancy_map.h"
#include "test_util.h"

namespace percept::maps {
namespace {

constexpr double kRes = 0.1;
// Interior of the room: voxel faces at multiples of kRes.
const Eigen::Vector3d kRoomMin(-3.0, -2.0, 0.0);
const Eigen::Vector3d kRoomMax(5.0, 4.0, 3.0);
// Sensor position: not on a voxel boundary or centre.
const Eigen::Vector3d kSensor(0.03, 0.07, 1.23);

// A closed room: 0.2 m thick walls, floor and (unless `open_top`) ceiling
// around a free interior, built with OccupancyMap::SetBox.
OccupancyMap MakeRoom(bool open_top = false) {
  auto map = OccupancyMap::Create(kRes);
  EXPECT_TRUE(map.ok());
  const Eigen::Vector3d t = Eigen::Vector3d::Constant(0.2);
  const double h = 0.5 * kRes;
  Eigen::Vector3d outer_min = kRoomMin - t, outer_max = kRoomMax + t;
  if (open_top) outer_max.z() = kRoomMax.z();
  map->SetBox(outer_min + Eigen::Vector3d::Constant(h),
              outer_max - Eigen::Vector3d::Constant(h), Occupancy::kOccupied);
  map->SetBox(kRoomMin + Eigen::Vector3d::Constant(h),
              kRoomMax - Eigen::Vector3d::Constant(h), Occupancy::kFree);
  if (open_top) {
    // The interior reaches the top: free voxels up to z = kRoomMax.z().
    map->SetBox(
        Eigen::Vector3d(kRoomMin.x() + h, kRoomMin.y() + h, kRoomMax.z() - h),
        Eigen::Vector3d(kRoomMax.x() - h, kRoomMax.y() - h, kRoomMax.z() - h),
        Occupancy::kFree);
  }
  return std::move(map).value();
}

// Exact distance from `o` along unit `d` to the room's interior boundary;
// `plane` gets the axis * 2 + (max side ? 1 : 0) of the face hit.
double ExactRange(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                  int* plane = nullptr) {
  double best = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (d[a] > 1e-12) {
      const double t = (kRoomMax[a] - o[a]) / d[a];
      if (t < best) {
        best = t;
        if (plane) *plane = 2 * a + 1;
      }
    } else if (d[a] < -1e-12) {
      const double t = (kRoomMin[a] - o[a]) / d[a];
      if (t < best) {
        best = t;
        if (plane) *plane = 2 * a;
      }
    }
  }
  return best;
}

// Range residuals (simulated - exact) of one scan at pose `pose`.
std::vector<double> Residuals(const Scan& scan, const Rigid3& pose) {
  std::vector<double> out;
  for (size_t i = 0; i < scan.points.size(); ++i) {
    const Eigen::Vector3d p =
        scan.points.positions.col(static_cast<Eigen::Index>(i));
    const double r = p.norm();
    const Eigen::Vector3d d = pose.rotation * (p / r);
    out.push_back(r - ExactRange(pose.translation, d));
  }
  return out;
}

Rigid3 YawPose(const Eigen::Vector3d& t, double yaw_deg) {
  return Rigid3(Eigen::Quaterniond(Eigen::AngleAxisd(yaw_deg * M_PI / 180.0,
                                                     Eigen::Vector3d::UnitZ())),
                t);
}

// The room built with SetBox, seen through the OccupancyMap queries the
// simulator uses.
TEST(SimulatorRoomTest, OccupancyMapQueriesOnBoxRoom) {
  const OccupancyMap map = MakeRoom();
  EXPECT_DOUBLE_EQ(map.resolution(), kRes);
  EXPECT_GT(map.Stats().occupied_leaves, 0u);
  EXPECT_GT(map.Stats().free_leaves, 0u);
  const Eigen::AlignedBox3d b = map.Bounds();
  EXPECT_NEAR(b.min().x(), -3.2, 1e-5);
  EXPECT_NEAR(b.max().z(), 3.2, 1e-5);
  EXPECT_EQ(map.At(kSensor), Occupancy::kFree);
  EXPECT_EQ(map.At(Eigen::Vector3d(5.1, 0, 1)), Occupancy::kOccupied);
  EXPECT_EQ(map.At(Eigen::Vector3d(9, 0, 1)), Occupancy::kUnknown);
  EXPECT_TRUE(map.IsFree(kSensor));
  EXPECT_FALSE(map.IsFree(Eigen::Vector3d(5.1, 0, 1)));
  EXPECT_FALSE(map.IsFree(Eigen::Vector3d(9, 0, 1)));  // outside the bounds
  // Nearest occupied voxel centre from (4.5, 0.05, 1.05): the wall's first
  // layer, centre x 5.05.
  EXPECT_NEAR(map.DistanceToOccupied(Eigen::Vector3d(4.5, 0.05, 1.05), 1.0),
              0.55, 1e-5);
  EXPECT_TRUE(std::isinf(map.DistanceToOccupied(kSensor, 1.0)));
  EXPECT_FALSE(OccupancyMap::Create(0.0).ok());
}

TEST(SimulatorTest, RangesEqualWallDistance) {
  const OccupancyMap map = MakeRoom();
  SensorModel sensor = SensorModel::Lidar16();
  sensor.range_noise_sigma = 0.0;
  const Rigid3 pose = YawPose(kSensor, 17.0);
  SimulationReport report;
  auto scans = Simulate(map, {pose}, sensor, {}, &report);
  ASSERT_TRUE(scans.ok()) << scans.status().ToString();
  ASSERT_EQ(scans->size(), 1u);
  const Scan& scan = (*scans)[0];
  EXPECT_TRUE(scan.has_pose);
  EXPECT_EQ(scan.name, "sim_0000");
  EXPECT_TRUE(scan.world_from_sensor.translation.isApprox(pose.translation));
  // Closed room, all rays within 15 m: every ray gives a point.
  EXPECT_EQ(report.rays, 5760u);
  EXPECT_EQ(report.points, 5760u);
  EXPECT_EQ(report.misses, 0u);
  double worst = 0.0;
  for (double r : Residuals(scan, pose)) worst = std::max(worst, std::abs(r));
  std::printf(
      "[ sim ] noise-free box room: %zu points, max |range - exact| = %.2e m\n",
      scan.points.size(), worst);
  // Hit points lie on the voxel surface (float precision of OctoMap), far
  // tighter than half a voxel.
  EXPECT_LT(worst, 1e-4);
}

TEST(SimulatorTest, NoiseStatistics) {
  const OccupancyMap map = MakeRoom();
  SensorModel sensor = SensorModel::Lidar16();
  sensor.range_noise_sigma = 0.01;
  sensor.seed = 42;
  std::vector<Rigid3> poses = {
      YawPose(kSensor, 0.0), YawPose(Eigen::Vector3d(2.31, 1.17, 0.8), 63.0),
      YawPose(Eigen::Vector3d(-1.5, 3.0, 2.2), -120.0)};
  auto scans = Simulate(map, poses, sensor);
  ASSERT_TRUE(scans.ok()) << scans.status().ToString();
  double sum = 0.0, sum2 = 0.0, worst = 0.0;
  size_t n = 0;
  for (size_t s = 0; s < poses.size(); ++s) {
    for (double r : Residuals((*scans)[s], poses[s])) {
      sum += r;
      sum2 += r * r;
      worst = std::max(worst, std::abs(r));
      ++n;
    }
  }
  const double mean = sum / n;
  const double sd = std::sqrt(sum2 / n - mean * mean);
  std::printf(
      "[ sim ] noise sigma 0.01: n %zu, mean %.2e m, sd %.5f m, max |r| %.4f "
      "m\n",
      n, mean, sd, worst);
  EXPECT_EQ(n, 3u * 5760u);
  EXPECT_LT(std::abs(mean), 4.0 * 0.01 / std::sqrt(static_cast<double>(n)));
  EXPECT_NEAR(sd, 0.01, 0.0005);
  EXPECT_LT(worst,
            5.5 * 0.01 + 1e-4);  // 17280 draws: beyond 5.5 sigma has p ~ 1e-3
}

TEST(SimulatorTest, RaysToNowhereGiveNoPoint) {
  const OccupancyMap map = MakeRoom(/*open_top=*/true);
  SensorModel sensor;
  sensor.horizontal_beams = 90;
  sensor.vertical_angles_deg = SensorModel::UniformAngles(-60.0, 60.0, 25);
  sensor.range_noise_sigma = 0.0;
  sensor.max_range = 4.0;
  const Rigid3 pose = YawPose(kSensor, 0.0);
  SimulationReport report;
  auto scans = Simulate(map, {pose}, sensor, {}, &report);
  ASSERT_TRUE(scans.ok()) << scans.status().ToString();
  size_t expect_points = 0, expect_misses = 0;
  for (int r = 0; r < sensor.RaysPerScan(); ++r) {
    int plane = -1;
    const double t = ExactRange(kSensor, sensor.RayDirection(r), &plane);
    if (plane == 5 || t > 4.0) {
      ++expect_misses;  // out through the open top, or beyond max range
    } else {
      ++expect_points;
    }
  }
  std::printf(
      "[ sim ] open room, max range 4 m: %zu rays, %zu points, %zu misses\n",
      report.rays, report.points, report.misses);
  EXPECT_EQ(report.points, expect_points);
  EXPECT_EQ(report.misses, expect_misses);
  EXPECT_GT(report.misses, 0u);
  EXPECT_EQ((*scans)[0].points.size(), report.points);
  for (double r : Residuals((*scans)[0], pose)) EXPECT_LT(std::abs(r), 1e-4);
}

TEST(SimulatorTest, MinRangeAndSensorInsideWall) {
  const OccupancyMap map = MakeRoom();
  SensorModel sensor = SensorModel::Lidar16();
  sensor.range_noise_sigma = 0.0;
  sensor.min_range = 3.0;
  SimulationReport report;
  const std::vector<Rigid3> poses = {YawPose(kSensor, 0.0),
                                     YawPose(Eigen::Vector3d(5.1, 0, 1), 0)};
  auto scans = Simulate(map, poses, sensor, {}, &report);
  ASSERT_TRUE(scans.ok());
  EXPECT_EQ((*scans)[1].points.size(), 0u);  // inside the wall: nothing
  for (size_t i = 0; i < (*scans)[0].points.size(); ++i) {
    EXPECT_GE((*scans)[0].points.positions.col(i).norm(), 3.0 - 1e-6);
  }
  EXPECT_EQ(report.points + report.too_close + report.misses, report.rays);
  EXPECT_GE(report.too_close, 5760u);
}

TEST(SimulatorTest, DeterministicWithSeedAndThreadCount) {
  const OccupancyMap map = MakeRoom();
  SensorModel sensor = SensorModel::Tilting2d(11);
  sensor.seed = 7;
  const std::vector<Rigid3> poses = {YawPose(kSensor, 0.0),
                                     YawPose(Eigen::Vector3d(1, 1, 1), 90)};
  SimulateOptions one, two;
  one.threads = 1;
  two.threads = 2;
  auto a = Simulate(map, poses, sensor, one);
  auto b = Simulate(map, poses, sensor, two);
  sensor.seed = 8;
  auto c = Simulate(map, poses, sensor, two);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  for (size_t s = 0; s < poses.size(); ++s) {
    ASSERT_EQ((*a)[s].points.size(), (*b)[s].points.size());
    EXPECT_EQ((*a)[s].points.positions, (*b)[s].points.positions);
    EXPECT_NE((*a)[s].points.positions, (*c)[s].points.positions);
  }
  EXPECT_EQ((*a)[0].points.size(), 181u * 11u);
}

TEST(SimulatorTest, TiltingPatternGeometry) {
  SensorModel sensor = SensorModel::Tilting2d(3, -20.0, 20.0);
  EXPECT_TRUE(sensor.Check().ok());
  EXPECT_EQ(sensor.RaysPerScan(), 181 * 3);
  // Sweep 2 (tilt +20 deg), centre beam (azimuth 0): forward and down.
  const Eigen::Vector3d d = sensor.RayDirection(2 * 181 + 90);
  EXPECT_NEAR(d.x(), std::cos(20.0 * M_PI / 180.0), 1e-12);
  EXPECT_NEAR(d.z(), -std::sin(20.0 * M_PI / 180.0), 1e-12);
  // Side beam (azimuth +90) stays horizontal whatever the tilt.
  EXPECT_NEAR(sensor.RayDirection(2 * 181 + 180).z(), 0.0, 1e-12);
  SensorModel bad;
  bad.horizontal_beams = 0;
  EXPECT_FALSE(bad.Check().ok());
  bad = SensorModel();
  bad.max_range = -1;
  EXPECT_FALSE(bad.Check().ok());
  bad = SensorModel();
  bad.vertical_angles_deg.clear();
  EXPECT_FALSE(bad.Check().ok());
}

// A room built with OctoMap's own updateNode, written as .bt and .ot, read
// back through OccupancyMap::Read.
TEST(SimulatorTest, SimulatesInTreesBuiltWithOctoMap) {
  test::TempDir dir;
  octomap::OcTree tree(kRes);
  for (double x = -3.15; x < 5.2; x += kRes) {
    for (double y = -2.15; y < 4.2; y += kRes) {
      for (double z = -0.15; z < 3.2; z += kRes) {
        const bool inside = x > kRoomMin.x() && x < kRoomMax.x() &&
                            y > kRoomMin.y() && y < kRoomMax.y() &&
                            z > kRoomMin.z() && z < kRoomMax.z();
        tree.updateNode(octomap::point3d(x, y, z), !inside);
      }
    }
  }
  const std::string bt = dir.Sub("room.bt"), ot = dir.Sub("room.ot");
  ASSERT_TRUE(tree.writeBinary(bt));
  ASSERT_TRUE(tree.write(ot));
  SensorModel sensor = SensorModel::Lidar16();
  sensor.range_noise_sigma = 0.0;
  const Rigid3 pose = YawPose(kSensor, -40.0);
  for (const std::string& path : {bt, ot}) {
    auto map = OccupancyMap::Read(path);
    ASSERT_TRUE(map.ok()) << map.status().ToString();
    EXPECT_EQ(map->At(Eigen::Vector3d(5.05, 0.05, 1.05)), Occupancy::kOccupied);
    EXPECT_EQ(map->At(kSensor), Occupancy::kFree);
    SimulationReport report;
    auto scans = Simulate(path, {pose}, sensor, {}, &report);
    ASSERT_TRUE(scans.ok()) << scans.status().ToString();
    EXPECT_EQ(report.points, 5760u) << path;
    double worst = 0.0;
    for (double r : Residuals((*scans)[0], pose))
      worst = std::max(worst, std::abs(r));
    EXPECT_LT(worst, 1e-4) << path;
  }
  // WriteBt round trip.
  OccupancyMap room = MakeRoom();
  ASSERT_TRUE(room.WriteBt(dir.Sub("saved.bt")).ok());
  auto saved = OccupancyMap::Read(dir.Sub("saved.bt"));
  ASSERT_TRUE(saved.ok()) << saved.status().ToString();
  EXPECT_EQ(saved->At(Eigen::Vector3d(5.05, 0.05, 1.05)), Occupancy::kOccupied);
  EXPECT_TRUE(saved->SameTree(room, /*compare_log_odds=*/true));
  EXPECT_TRUE(saved->Bounds().isApprox(room.Bounds()));
}

TEST(SimulatorTest, EmptyMapIsRefused) {
  auto empty = OccupancyMap::Create(kRes);
  ASSERT_TRUE(empty.ok());
  auto scans = Simulate(*empty, {YawPose(kSensor, 0.0)}, SensorModel::Lidar16());
  EXPECT_EQ(scans.status().code(), StatusCode::kFailedPrecondition);
  empty->SetBox(kRoomMin, kRoomMax, Occupancy::kFree);  // known, but nothing to hit
  scans = Simulate(*empty, {YawPose(kSensor, 0.0)}, SensorModel::Lidar16());
  EXPECT_EQ(scans.status().code(), StatusCode::kFailedPrecondition);
}

TEST(SimulatorPathTest, InterpolateAndCheck) {
  const std::vector<Eigen::Vector3d> square = {
      {0, 0, 1}, {2, 0, 1}, {2, 2, 1}, {0, 2, 1}, {0, 0, 1}};
  PathOptions options;
  options.step = 0.5;
  options.max_turn_deg = 30.0;
  auto path = InterpolatePath(square, options);
  ASSERT_TRUE(path.ok()) << path.status().ToString();
  // 4 segments x 4 steps + 3 corners x 3 turn poses + the start.
  EXPECT_EQ(path->size(), 1u + 16u + 9u);
  EXPECT_NEAR(PathLength(*path), 8.0, 1e-12);
  EXPECT_TRUE(path->front().translation.isApprox(square.front()));
  EXPECT_TRUE(path->back().translation.isApprox(square.back()));
  // Heading follows the path: the second pose faces +x, the last -y.
  EXPECT_NEAR(((*path)[1].rotation * Eigen::Vector3d::UnitX() -
               Eigen::Vector3d::UnitX())
                  .norm(),
              0, 1e-12);
  EXPECT_NEAR((path->back().rotation * Eigen::Vector3d::UnitX() +
               Eigen::Vector3d::UnitY())
                  .norm(),
              0, 1e-12);
  EXPECT_FALSE(InterpolatePath({{0, 0, 0}}).ok());
  EXPECT_FALSE(InterpolatePath({{0, 0, 0}, {0, 0, 0}}).ok());

  const OccupancyMap map = MakeRoom();
  auto inside = InterpolatePath(
      {{-2, -1, 1}, {4, -1, 1}, {4, 3, 1}, {-2, 3, 1}, {-2, -1, 1}});
  ASSERT_TRUE(inside.ok());
  PathCheck ok = CheckPath(map, *inside, 0.5);
  EXPECT_TRUE(ok.collision_free) << ok.message;
  EXPECT_GE(ok.min_clearance, 0.5);
  auto through_wall = InterpolatePath({{0, 0, 1}, {7, 0, 1}});
  ASSERT_TRUE(through_wall.ok());
  PathCheck bad = CheckPath(map, *through_wall, 0.3);
  EXPECT_FALSE(bad.collision_free);
  EXPECT_FALSE(bad.message.empty());
  std::printf("[ sim ] path through the wall: %s\n", bad.message.c_str());
  // Close to a wall: free, but not with 0.5 m clearance.
  PathCheck near =
      CheckPath(map, {YawPose(Eigen::Vector3d(4.7, 0, 1), 0)}, 0.5);
  EXPECT_FALSE(near.collision_free);
}

TEST(SimulatorOdometryTest, ZeroNoiseReproducesGroundTruth) {
  auto path = InterpolatePath(
      {{0, 0, 1}, {10, 0, 1}, {10, 5, 1.5}, {0, 5, 1}, {0, 0, 1}});
  ASSERT_TRUE(path.ok());
  OdometryNoise noise;
  noise.translation_fraction = 0.0;
  noise.yaw_deg_per_metre = 0.0;
  noise.yaw_fraction = 0.0;
  const Odometry odo = SimulateOdometry(*path, noise);
  ASSERT_EQ(odo.poses.size(), path->size());
  for (size_t i = 0; i < path->size(); ++i) {
    EXPECT_LT((odo.poses[i].translation - (*path)[i].translation).norm(),
              1e-12);
    EXPECT_LT(odo.poses[i].rotation.angularDistance((*path)[i].rotation),
              1e-12);
  }
  EXPECT_LT(odo.end_position_error, 1e-12);
  EXPECT_NEAR(odo.path_length, 15.0 + std::sqrt(25.25) + std::sqrt(100.25),
              1e-9);
  EXPECT_TRUE(SimulateOdometry({}, noise).poses.empty());
}

// With translation noise only (sigma = f * step per axis x, y), the end error
// is a sum of independent isotropic 2D steps: E|e|^2 = 2 f^2 sum(step^2).
TEST(SimulatorOdometryTest, DriftMagnitudeMatchesTheModel) {
  auto path = InterpolatePath({{0, 0, 1}, {25, 0, 1}, {25, 10, 1}, {0, 10, 1}},
                              {0.5, 30.0});
  ASSERT_TRUE(path.ok());
  double sum_step2 = 0.0;
  for (size_t i = 1; i < path->size(); ++i) {
    sum_step2 +=
        ((*path)[i].translation - (*path)[i - 1].translation).squaredNorm();
  }
  OdometryNoise noise;
  noise.translation_fraction = 0.02;
  noise.yaw_deg_per_metre = 0.0;
  noise.yaw_fraction = 0.0;
  const double expected = 2.0 * 0.02 * 0.02 * sum_step2;
  double mean_sq = 0.0;
  const int trials = 400;
  for (int s = 0; s < trials; ++s) {
    noise.seed = static_cast<uint64_t>(s);
    const Odometry odo = SimulateOdometry(*path, noise);
    mean_sq += odo.end_position_error * odo.end_position_error / trials;
    EXPECT_LT(odo.end_yaw_error_deg, 1e-9);
    EXPECT_LT(std::abs(odo.poses.back().translation.z() - 1.0),
              1e-12);  // planar
  }
  std::printf(
      "[ sim ] 2%% translation drift over %.0f m: RMS end error %.3f m (model "
      "%.3f m)\n",
      PathLength(*path), std::sqrt(mean_sq), std::sqrt(expected));
  // |e|^2 is exponential with mean `expected`: the mean of 400 has a relative
  // standard deviation of 5 %.
  EXPECT_NEAR(mean_sq / expected, 1.0, 0.2);

  // Deterministic for a seed; yaw drift makes the error grow.
  noise.seed = 3;
  EXPECT_EQ(SimulateOdometry(*path, noise).poses.back().translation,
            SimulateOdometry(*path, noise).poses.back().translation);
  noise.yaw_deg_per_metre = 1.0;
  double mean_sq_yaw = 0.0;
  for (int s = 0; s < 100; ++s) {
    noise.seed = static_cast<uint64_t>(s);
    const Odometry odo = SimulateOdometry(*path, noise);
    mean_sq_yaw += odo.end_position_error * odo.end_position_error / 100;
  }
  std::printf("[ sim ] + 1 deg/m yaw drift: RMS end error %.3f m\n",
              std::sqrt(mean_sq_yaw));
  EXPECT_GT(mean_sq_yaw, 2.0 * expected);
}

}  // namespace
}  // namespace percept::maps
