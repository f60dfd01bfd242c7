// Scan simulator on the real building map geb079.bt (OctoMap's sample data,
// ../shared/datasets/3d/mapping/octomap/): the corridor loop is
// collision-free, and every simulated point lies on an occupied voxel of the
// source map. Skipped when the shared datasets are absent.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "percept/maps/simulator.h"

namespace percept::maps {
namespace {

std::string Geb079Path() {
  return std::string(PERCEPT_SHARED_DATASETS) + "/3d/mapping/octomap/geb079.bt";
}

#define SKIP_WITHOUT_GEB079()                                  \
  if (!std::filesystem::exists(Geb079Path())) {                \
    GTEST_SKIP() << "shared dataset absent: " << Geb079Path(); \
  }

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
      .count();
}

TEST(SimulatorDataTest, Geb079CorridorLoopIsCollisionFree) {
  SKIP_WITHOUT_GEB079();
  const auto t0 = std::chrono::steady_clock::now();
  auto map = OccupancyMap::Read(Geb079Path());
  ASSERT_TRUE(map.ok()) << map.status().ToString();
  const Eigen::AlignedBox3d b = map->Bounds();
  const OccupancyStats stats = map->Stats();
  std::printf(
      "[ sim ] geb079.bt: res %.2f m, %zu occupied + %zu free leaves, bounds "
      "(%.2f %.2f %.2f)..(%.2f %.2f %.2f), loaded in %.2f s\n",
      map->resolution(), stats.occupied_leaves, stats.free_leaves,
      b.min().x(), b.min().y(), b.min().z(), b.max().x(), b.max().y(),
      b.max().z(), Seconds(t0));
  EXPECT_DOUBLE_EQ(map->resolution(), 0.08);
  // Independent count of the README (143729 occupied, 284415 free leaves).
  EXPECT_EQ(stats.occupied_leaves, 143729u);
  EXPECT_EQ(stats.free_leaves, 284415u);
  // Bounds() (the known leaves' outer faces) agrees with OctoMap's metric
  // bounds in Stats().
  EXPECT_LT((b.min() - stats.min).norm(), 1e-9);
  EXPECT_LT((b.max() - stats.max).norm(), 1e-9);

  const std::vector<Eigen::Vector3d> loop = Geb079CorridorLoop();
  ASSERT_GE(loop.size(), 4u);
  EXPECT_LT((loop.front() - loop.back()).norm(), 1e-9);  // closed
  auto path = InterpolatePath(loop);
  ASSERT_TRUE(path.ok()) << path.status().ToString();
  const double length = PathLength(*path);
  const PathCheck check = CheckPath(*map, *path, /*clearance=*/0.3);
  std::printf(
      "[ sim ] corridor loop: %zu waypoints, %zu poses, %.1f m, %zu samples, "
      "min "
      "clearance %.3f m at (%.2f %.2f %.2f) %s\n",
      loop.size(), path->size(), length, check.samples, check.min_clearance,
      check.worst_position.x(), check.worst_position.y(),
      check.worst_position.z(), check.message.c_str());
  EXPECT_TRUE(check.collision_free) << check.message;
  EXPECT_GT(length, 40.0);
  // Every pose is also in known-free or unknown space inside the bounds, and
  // the start has known free space around it.
  EXPECT_EQ(map->At(loop.front()), Occupancy::kFree);
}

TEST(SimulatorDataTest, Geb079PointsLieOnOccupiedVoxels) {
  SKIP_WITHOUT_GEB079();
  auto map = OccupancyMap::Read(Geb079Path());
  ASSERT_TRUE(map.ok()) << map.status().ToString();
  auto path = InterpolatePath(Geb079CorridorLoop());
  ASSERT_TRUE(path.ok());
  SensorModel sensor = SensorModel::Lidar16();
  sensor.range_noise_sigma = 0.0;
  SimulationReport report;
  auto scans = Simulate(*map, *path, sensor, {}, &report);
  ASSERT_TRUE(scans.ok()) << scans.status().ToString();
  ASSERT_EQ(scans->size(), path->size());

  size_t min_points = SIZE_MAX, max_points = 0;
  for (const Scan& s : *scans) {
    min_points = std::min(min_points, s.points.size());
    max_points = std::max(max_points, s.points.size());
  }
  std::printf(
      "[ sim ] Lidar16 (360 x 16, 15 m) on geb079: %zu scans, %zu rays, %zu "
      "points "
      "(%.0f per scan, min %zu, max %zu), %zu misses, %zu too close; %.2f s on "
      "%d "
      "threads (%.2f Mrays/s)\n",
      report.scans, report.rays, report.points,
      static_cast<double>(report.points) / report.scans, min_points, max_points,
      report.misses, report.too_close, report.seconds, report.threads,
      report.rays / report.seconds * 1e-6);
  EXPECT_GT(report.points, report.rays / 2);

  // Distance from each world point to the nearest occupied voxel centre:
  // on the surface of the hit voxel it is at most half the voxel diagonal.
  const double bound = map->resolution() * std::sqrt(3.0) / 2.0 + 1e-3;
  size_t near = 0, total = 0;
  double worst = 0.0;
  const auto t0 = std::chrono::steady_clock::now();
  for (const Scan& s : *scans) {
    for (size_t i = 0; i < s.points.size(); ++i) {
      const Eigen::Vector3d p =
          s.world_from_sensor *
          Eigen::Vector3d(s.points.positions.col(static_cast<Eigen::Index>(i)));
      const double d = map->DistanceToOccupied(p, bound);
      if (d <= bound) ++near;
      if (std::isfinite(d)) worst = std::max(worst, d);
      ++total;
    }
  }
  const double fraction =
      static_cast<double>(near) / static_cast<double>(total);
  std::printf(
      "[ sim ] points within %.4f m of an occupied voxel centre: %zu / %zu = "
      "%.5f "
      "(worst %.4f m; checked in %.1f s)\n",
      bound, near, total, fraction, worst, Seconds(t0));
  EXPECT_GE(fraction, 0.99);

  // Odometry along the loop: 2 % translation drift, 0.5 deg/m yaw drift.
  OdometryNoise noise;
  noise.seed = 1;
  const Odometry odo = SimulateOdometry(*path, noise);
  std::printf(
      "[ sim ] odometry (2%% translation, %.1f deg/m yaw): end error %.3f m "
      "(%.2f %% of "
      "%.1f m), yaw %.2f deg\n",
      noise.yaw_deg_per_metre, odo.end_position_error,
      100.0 * odo.end_position_error / odo.path_length, odo.path_length,
      odo.end_yaw_error_deg);
  EXPECT_GT(odo.end_position_error, 0.0);
}

TEST(SimulatorDataTest, Geb079TiltingScannerAndMissingFile) {
  SKIP_WITHOUT_GEB079();
  auto path =
      InterpolatePath({{0.0, -0.6, 1.0}, {2.0, -0.6, 1.0}}, {1.0, 30.0});
  ASSERT_TRUE(path.ok());
  SimulationReport report;
  auto scans =
      Simulate(Geb079Path(), *path, SensorModel::Tilting2d(), {}, &report);
  ASSERT_TRUE(scans.ok()) << scans.status().ToString();
  std::printf(
      "[ sim ] tilting 2D scanner (181 x 31): %zu scans, %zu points, %zu "
      "misses, %.2f s\n",
      report.scans, report.points, report.misses, report.seconds);
  EXPECT_EQ(scans->size(), 3u);
  EXPECT_GT(report.points, report.rays / 2);
  auto missing =
      Simulate(Geb079Path() + ".missing", *path, SensorModel::Tilting2d());
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("geb079.bt.missing"),
            std::string::npos);
}

}  // namespace
}  // namespace percept::maps
