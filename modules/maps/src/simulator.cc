#include "percept/maps/simulator.h"

#include <octomap/OcTree.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <thread>
#include <utility>

#include "octree_access.h"

namespace percept::maps {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegToRad = kPi / 180.0;

// ---------------------------------------------------------------------------
// Counter-based random numbers: the noise of a ray depends on (seed, scan,
// ray) only.

uint64_t SplitMix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// A uniform double in (0, 1).
double UnitOpen(uint64_t bits) {
  return (static_cast<double>(bits >> 11) + 0.5) * 0x1.0p-53;
}

// A standard normal variate for the counter (a, b, c) (Box-Muller).
double Gaussian(uint64_t seed, uint64_t a, uint64_t b) {
  const uint64_t key = SplitMix64(SplitMix64(SplitMix64(seed) ^ a) ^ b);
  const double u1 = UnitOpen(SplitMix64(key));
  const double u2 = UnitOpen(SplitMix64(key ^ 0xD1B54A32D192ED03ull));
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
}

octomap::point3d ToOcto(const Eigen::Vector3d& p) {
  return octomap::point3d(static_cast<float>(p.x()), static_cast<float>(p.y()),
                          static_cast<float>(p.z()));
}
Eigen::Vector3d FromOcto(const octomap::point3d& p) {
  return Eigen::Vector3d(p.x(), p.y(), p.z());
}

bool HasOccupiedLeaf(const octomap::OcTree& tree) {
  for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
    if (tree.isNodeOccupied(*it)) return true;
  }
  return false;
}

bool FinitePose(const Rigid3& pose) {
  return pose.rotation.coeffs().allFinite() && pose.translation.allFinite() &&
         std::abs(pose.rotation.norm() - 1.0) < 1e-6;
}

double YawOf(const Eigen::Vector3d& direction) {
  return std::atan2(direction.y(), direction.x());
}

Rigid3 PoseAt(const Eigen::Vector3d& position, double yaw) {
  return Rigid3(
      Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())),
      position);
}

// Wraps to (-pi, pi].
double WrapAngle(double a) {
  a = std::fmod(a + kPi, 2.0 * kPi);
  if (a <= 0.0) a += 2.0 * kPi;
  return a - kPi;
}

}  // namespace

// ---------------------------------------------------------------------------
// SensorModel

std::vector<double> SensorModel::UniformAngles(double min_deg, double max_deg,
                                               int count) {
  std::vector<double> angles;
  if (count <= 0) return angles;
  if (count == 1) return {0.5 * (min_deg + max_deg)};
  for (int i = 0; i < count; ++i) {
    angles.push_back(min_deg + (max_deg - min_deg) * i / (count - 1));
  }
  return angles;
}

SensorModel SensorModel::Lidar16() { return SensorModel(); }

SensorModel SensorModel::Tilting2d(int sweeps, double min_tilt_deg,
                                   double max_tilt_deg) {
  SensorModel s;
  s.pattern = ScanPattern::kTilting;
  s.horizontal_beams = 181;
  s.horizontal_fov_deg = 180.0;
  s.vertical_angles_deg = UniformAngles(min_tilt_deg, max_tilt_deg, sweeps);
  return s;
}

Status SensorModel::Check() const {
  if (horizontal_beams < 1) {
    return InvalidArgument("SensorModel: horizontal_beams must be >= 1, got " +
                           std::to_string(horizontal_beams));
  }
  if (!(horizontal_fov_deg > 0.0 && horizontal_fov_deg <= 360.0)) {
    return InvalidArgument(
        "SensorModel: horizontal_fov_deg must be in (0, 360], got " +
        std::to_string(horizontal_fov_deg));
  }
  if (vertical_angles_deg.empty()) {
    return InvalidArgument(
        "SensorModel: vertical_angles_deg needs at least one angle");
  }
  for (double a : vertical_angles_deg) {
    if (!(a >= -90.0 && a <= 90.0)) {
      return InvalidArgument("SensorModel: vertical angle " +
                             std::to_string(a) + " deg is outside [-90, 90]");
    }
  }
  if (!std::isfinite(max_range) || !(min_range >= 0.0) ||
      !(min_range < max_range)) {
    return InvalidArgument(
        "SensorModel: need 0 <= min_range < max_range (finite), got " +
        std::to_string(min_range) + " and " + std::to_string(max_range));
  }
  if (!(range_noise_sigma >= 0.0) || !std::isfinite(range_noise_sigma)) {
    return InvalidArgument("SensorModel: range_noise_sigma must be >= 0, got " +
                           std::to_string(range_noise_sigma));
  }
  return Status::Ok();
}

int SensorModel::RaysPerScan() const {
  return horizontal_beams * static_cast<int>(vertical_angles_deg.size());
}

Eigen::Vector3d SensorModel::RayDirection(int ray) const {
  const int layer = ray / horizontal_beams;
  const int beam = ray % horizontal_beams;
  double azimuth_deg;
  if (horizontal_fov_deg >= 360.0) {
    azimuth_deg = -180.0 + 360.0 * beam / horizontal_beams;
  } else if (horizontal_beams == 1) {
    azimuth_deg = 0.0;
  } else {
    azimuth_deg = -0.5 * horizontal_fov_deg +
                  horizontal_fov_deg * beam / (horizontal_beams - 1);
  }
  const double a = azimuth_deg * kDegToRad;
  const double v = vertical_angles_deg[static_cast<size_t>(layer)] * kDegToRad;
  if (pattern == ScanPattern::kSpinning) {
    return Eigen::Vector3d(std::cos(v) * std::cos(a), std::cos(v) * std::sin(a),
                           std::sin(v));
  }
  // Ry(v) * (cos a, sin a, 0): a positive tilt turns the forward beam down.
  return Eigen::Vector3d(std::cos(v) * std::cos(a), std::sin(a),
                         -std::sin(v) * std::cos(a));
}

// ---------------------------------------------------------------------------
// Simulate

StatusOr<std::vector<Scan>> Simulate(
    const OccupancyMap& map, const std::vector<Rigid3>& world_from_sensor,
    const SensorModel& sensor, const SimulateOptions& options,
    SimulationReport* report) {
  PERCEPT_RETURN_IF_ERROR(sensor.Check());
  for (size_t i = 0; i < world_from_sensor.size(); ++i) {
    if (!FinitePose(world_from_sensor[i])) {
      return InvalidArgument("Simulate: pose " + std::to_string(i) +
                             " is not finite or its quaternion is not unit");
    }
  }
  const octomap::OcTree& tree = Octree(map);
  if (!HasOccupiedLeaf(tree)) {
    return FailedPrecondition("Simulate: the map has no occupied voxel");
  }
  const auto t0 = std::chrono::steady_clock::now();

  const int rays = sensor.RaysPerScan();
  const size_t num_scans = world_from_sensor.size();
  std::vector<Eigen::Vector3d> directions(static_cast<size_t>(rays));
  for (int r = 0; r < rays; ++r)
    directions[static_cast<size_t>(r)] = sensor.RayDirection(r);

  // Ranges per scan and ray; NaN: no point.
  std::vector<std::vector<float>> ranges(
      num_scans, std::vector<float>(static_cast<size_t>(rays)));
  const double res = tree.getResolution();
  // castRay compares the voxel centre with maxRange; the entry point can be
  // up to half a voxel diagonal closer.
  const double cast_range = sensor.max_range + res * std::sqrt(3.0);
  constexpr int kChunk = 1024;
  const size_t chunks_per_scan =
      static_cast<size_t>((rays + kChunk - 1) / kChunk);
  const size_t total_chunks = chunks_per_scan * num_scans;

  int threads = options.threads > 0
                    ? options.threads
                    : static_cast<int>(std::thread::hardware_concurrency());
  threads = std::max(
      1, std::min<int>(threads,
                       static_cast<int>(std::max<size_t>(total_chunks, 1))));

  struct Counts {
    size_t points = 0, misses = 0, too_close = 0;
  };
  std::vector<Counts> counts(static_cast<size_t>(threads));
  std::atomic<size_t> next_chunk{0};
  const float nan = std::numeric_limits<float>::quiet_NaN();

  auto worker = [&](int thread_index) {
    Counts& c = counts[static_cast<size_t>(thread_index)];
    while (true) {
      const size_t chunk = next_chunk.fetch_add(1);
      if (chunk >= total_chunks) break;
      const size_t scan = chunk / chunks_per_scan;
      const int first = static_cast<int>(chunk % chunks_per_scan) * kChunk;
      const int last = std::min(rays, first + kChunk);
      const Rigid3& pose = world_from_sensor[scan];
      const octomap::point3d origin = ToOcto(pose.translation);
      std::vector<float>& out = ranges[scan];
      // A sensor inside an occupied voxel sees nothing.
      octomap::OcTreeKey origin_key;
      bool inside = !tree.coordToKeyChecked(origin, origin_key);
      if (!inside) {
        const octomap::OcTreeNode* node = tree.search(origin_key);
        inside = node != nullptr && tree.isNodeOccupied(node);
      }
      for (int r = first; r < last; ++r) {
        out[static_cast<size_t>(r)] = nan;
        if (inside) {
          ++c.too_close;
          continue;
        }
        const Eigen::Vector3d d_world =
            pose.rotation * directions[static_cast<size_t>(r)];
        const octomap::point3d direction = ToOcto(d_world);
        octomap::point3d end;
        if (!tree.castRay(origin, direction, end, /*ignoreUnknownCells=*/true,
                          cast_range)) {
          ++c.misses;
          continue;
        }
        octomap::point3d hit;
        double range;
        if (tree.getRayIntersection(origin, direction.normalized(), end, hit,
                                    0.0)) {
          range = (FromOcto(hit) - pose.translation).dot(d_world);
        } else {
          range = (FromOcto(end) - pose.translation).dot(d_world);
        }
        if (range > sensor.max_range) {
          ++c.misses;
          continue;
        }
        if (range < sensor.min_range) {
          ++c.too_close;
          continue;
        }
        if (sensor.range_noise_sigma > 0.0) {
          range += sensor.range_noise_sigma *
                   Gaussian(sensor.seed, static_cast<uint64_t>(scan),
                            static_cast<uint64_t>(r));
          range = std::max(range, 0.0);
        }
        out[static_cast<size_t>(r)] = static_cast<float>(range);
        ++c.points;
      }
    }
  };
  if (threads == 1) {
    worker(0);
  } else {
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t) pool.emplace_back(worker, t);
    for (auto& t : pool) t.join();
  }

  std::vector<Scan> scans(num_scans);
  for (size_t s = 0; s < num_scans; ++s) {
    Scan& scan = scans[s];
    char name[32];
    std::snprintf(name, sizeof(name), "%04zu", s);
    scan.name = options.name_prefix + name;
    scan.world_from_sensor = world_from_sensor[s];
    scan.has_pose = true;
    size_t n = 0;
    for (float r : ranges[s]) n += std::isnan(r) ? 0 : 1;
    scan.points.Resize(n);
    size_t k = 0;
    for (int r = 0; r < rays; ++r) {
      const float range = ranges[s][static_cast<size_t>(r)];
      if (std::isnan(range)) continue;
      scan.points.positions.col(static_cast<Eigen::Index>(k++)) =
          directions[static_cast<size_t>(r)] * static_cast<double>(range);
    }
  }

  if (report != nullptr) {
    *report = SimulationReport();
    report->scans = num_scans;
    report->rays = num_scans * static_cast<size_t>(rays);
    for (const Counts& c : counts) {
      report->points += c.points;
      report->misses += c.misses;
      report->too_close += c.too_close;
    }
    report->threads = threads;
    report->seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
            .count();
  }
  return scans;
}

StatusOr<std::vector<Scan>> Simulate(
    const std::string& map_path, const std::vector<Rigid3>& world_from_sensor,
    const SensorModel& sensor, const SimulateOptions& options,
    SimulationReport* report) {
  PERCEPT_ASSIGN_OR_RETURN(const OccupancyMap map, OccupancyMap::Read(map_path));
  return Simulate(map, world_from_sensor, sensor, options, report);
}

// ---------------------------------------------------------------------------
// Paths

StatusOr<std::vector<Rigid3>> InterpolatePath(
    const std::vector<Eigen::Vector3d>& waypoints, const PathOptions& options) {
  if (!(options.step > 0.0) || !std::isfinite(options.step)) {
    return InvalidArgument("InterpolatePath: step must be > 0, got " +
                           std::to_string(options.step));
  }
  if (!(options.max_turn_deg > 0.0)) {
    return InvalidArgument("InterpolatePath: max_turn_deg must be > 0, got " +
                           std::to_string(options.max_turn_deg));
  }
  std::vector<Eigen::Vector3d> points;
  for (size_t i = 0; i < waypoints.size(); ++i) {
    if (!waypoints[i].allFinite()) {
      return InvalidArgument("InterpolatePath: waypoint " + std::to_string(i) +
                             " is not finite");
    }
    if (points.empty() || (waypoints[i] - points.back()).norm() > 1e-9) {
      points.push_back(waypoints[i]);
    }
  }
  if (points.size() < 2) {
    return InvalidArgument(
        "InterpolatePath: need at least two distinct waypoints");
  }
  const double max_turn = options.max_turn_deg * kDegToRad;
  std::vector<Rigid3> path;
  double yaw = YawOf(points[1] - points[0]);
  path.push_back(PoseAt(points[0], yaw));
  for (size_t i = 0; i + 1 < points.size(); ++i) {
    const Eigen::Vector3d delta = points[i + 1] - points[i];
    // A vertical segment keeps the heading.
    const double new_yaw = delta.head<2>().norm() > 1e-9 ? YawOf(delta) : yaw;
    const double turn = WrapAngle(new_yaw - yaw);
    const int turns =
        static_cast<int>(std::ceil(std::abs(turn) / max_turn - 1e-9));
    for (int k = 1; k <= turns; ++k) {
      path.push_back(PoseAt(points[i], yaw + turn * k / turns));
    }
    yaw = new_yaw;
    const int pieces = std::max(
        1, static_cast<int>(std::ceil(delta.norm() / options.step - 1e-9)));
    for (int k = 1; k <= pieces; ++k) {
      path.push_back(
          PoseAt(points[i] + delta * (static_cast<double>(k) / pieces), yaw));
    }
  }
  return path;
}

double PathLength(const std::vector<Rigid3>& path) {
  double length = 0.0;
  for (size_t i = 1; i < path.size(); ++i) {
    length += (path[i].translation - path[i - 1].translation).norm();
  }
  return length;
}

PathCheck CheckPath(const OccupancyMap& map, const std::vector<Rigid3>& path,
                    double clearance, bool unknown_is_free) {
  PathCheck check;
  const double search = std::max(clearance, 0.0) + map.resolution();
  check.min_clearance = search;
  const double spacing = 0.5 * map.resolution();
  auto test = [&](const Eigen::Vector3d& p, size_t segment) {
    ++check.samples;
    const double d = map.DistanceToOccupied(p, search);
    if (d < check.min_clearance) {
      check.min_clearance = d;
      check.worst_position = p;
    }
    if (!check.collision_free) return;
    std::string why;
    if (!map.IsFree(p, unknown_is_free)) {
      why = map.Bounds().contains(p) ? (map.At(p) == Occupancy::kOccupied
                                            ? "lies in an occupied voxel"
                                            : "lies in an unknown voxel")
                                     : "lies outside the map bounds";
    } else if (d < clearance) {
      char text[128];
      std::snprintf(
          text, sizeof(text),
          "has an occupied voxel centre %.3f m away (clearance %.3f m)", d,
          clearance);
      why = text;
    }
    if (!why.empty()) {
      check.collision_free = false;
      check.first_bad_pose = segment;
      char where[96];
      std::snprintf(where, sizeof(where), "(%.3f, %.3f, %.3f)", p.x(), p.y(),
                    p.z());
      check.message =
          "pose " + std::to_string(segment) + ": position " + where + " " + why;
    }
  };
  for (size_t i = 0; i < path.size(); ++i) {
    test(path[i].translation, i);
    if (i + 1 == path.size()) break;
    const Eigen::Vector3d a = path[i].translation, b = path[i + 1].translation;
    const int n = static_cast<int>(std::ceil((b - a).norm() / spacing));
    for (int k = 1; k < n; ++k)
      test(a + (b - a) * (static_cast<double>(k) / n), i);
  }
  return check;
}

// ---------------------------------------------------------------------------
// Odometry

Odometry SimulateOdometry(const std::vector<Rigid3>& ground_truth,
                          const OdometryNoise& noise) {
  Odometry odo;
  if (ground_truth.empty()) return odo;
  odo.poses.reserve(ground_truth.size());
  odo.poses.push_back(ground_truth[0]);
  for (size_t i = 1; i < ground_truth.size(); ++i) {
    const Rigid3 rel = ground_truth[i - 1].Inverse() * ground_truth[i];
    const double length = rel.translation.norm();
    const double angle = Eigen::AngleAxisd(rel.rotation).angle();
    const uint64_t step = static_cast<uint64_t>(i);
    auto g = [&](uint64_t channel) {
      return Gaussian(noise.seed, step, channel);
    };
    const double sigma_t = noise.translation_fraction * length;
    Eigen::Vector3d dt(sigma_t * g(0), sigma_t * g(1),
                       noise.planar ? 0.0 : sigma_t * g(2));
    const double sigma_yaw = (noise.yaw_deg_per_metre * length) * kDegToRad +
                             noise.yaw_fraction * std::abs(angle);
    const double sigma_rp =
        noise.planar ? 0.0
                     : noise.roll_pitch_deg_per_metre * length * kDegToRad;
    const Eigen::Quaterniond dr(
        Eigen::AngleAxisd(sigma_yaw * g(3), Eigen::Vector3d::UnitZ()) *
        Eigen::AngleAxisd(sigma_rp * g(4), Eigen::Vector3d::UnitY()) *
        Eigen::AngleAxisd(sigma_rp * g(5), Eigen::Vector3d::UnitX()));
    const Rigid3 noisy((dr * rel.rotation).normalized(), rel.translation + dt);
    Rigid3 next = odo.poses.back() * noisy;
    next.rotation.normalize();
    odo.poses.push_back(next);
  }
  odo.path_length = PathLength(ground_truth);
  odo.end_position_error =
      (odo.poses.back().translation - ground_truth.back().translation).norm();
  odo.end_yaw_error_deg = RotationAngleDeg(
      odo.poses.back().rotation * ground_truth.back().rotation.conjugate());
  return odo;
}

// ---------------------------------------------------------------------------
// geb079 corridor loop

std::vector<Eigen::Vector3d> Geb079CorridorLoop() {
  const double z = 1.0;
  return {
      {-4.5, -0.6, z}, {10.6, -0.6, z}, {11.0, -0.1, z}, {12.0, -0.1, z},
      {12.4, -0.6, z}, {26.8, -0.6, z}, {26.8, 0.4, z},  {17.0, 0.4, z},
      {12.4, 0.4, z},  {12.0, -0.1, z}, {11.0, -0.1, z}, {10.4, 0.0, z},
      {6.2, 0.0, z},   {4.4, 0.3, z},   {-5.2, 0.3, z},  {-5.2, -0.6, z},
      {-4.5, -0.6, z},
  };
}

}  // namespace percept::maps
