// Laser-scan simulator: rays cast from a sensor moving along a path through an
// OctoMap occupancy map, giving scans of real geometry with exact
// ground-truth poses, and odometry with drift. It feeds the tests and the
// benchmarks of graph SLAM (loop closure) and occupancy mapping.
//
// Conventions
//   - World frame: the map's frame, z up. Sensor frame: x forward, y left,
//     z up. Poses are world_from_sensor (p_world = R p_sensor + t), as in
//     Scan (scans.h).
//   - A ray travels through free and unknown voxels (unknown counts as free)
//     and ends at the first occupied voxel; the point is where the ray enters
//     that voxel (on its surface, not its centre), moved along the ray by
//     Gaussian range noise. Rays that hit nothing within max_range give no
//     point and are counted (SimulationReport::misses).
//   - Every scan is instantaneous (no motion during a sweep).
//   - Randomness is counter-based: each ray's noise depends only on
//     (seed, scan index, ray index), so results do not depend on the number
//     of threads.
//
// The map is an OccupancyMap (occupancy_map.h): read from a .bt / .ot file
// (OccupancyMap::Read) or built box by box (OccupancyMap::Create, SetBox).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "percept/core/pose.h"
#include "percept/core/status.h"
#include "percept/maps/occupancy_map.h"
#include "percept/maps/scans.h"

namespace percept::maps {

// How the rays of one scan are laid out.
enum class ScanPattern {
  // Rotating multi-beam lidar (Velodyne-like): layer k has elevation
  // vertical_angles_deg[k]; ray direction
  // (cos e cos a, cos e sin a, sin e).
  kSpinning,
  // A 2D scanner nodding about its y axis: sweep k is the scan plane tilted
  // by vertical_angles_deg[k] (positive tilts the forward beam down, as a
  // positive pitch does); ray direction Ry(tilt) (cos a, sin a, 0).
  kTilting,
};

struct SensorModel {
  ScanPattern pattern = ScanPattern::kSpinning;
  // Azimuths a: horizontal_beams rays centred on the x axis over
  // horizontal_fov_deg. For a full 360 deg circle the spacing is 360 / beams
  // (no duplicate ray); otherwise fov / (beams - 1), from -fov/2 to +fov/2.
  int horizontal_beams = 360;
  double horizontal_fov_deg = 360.0;
  // Elevations (kSpinning) or tilts (kTilting), degrees. Default: 16 layers
  // from -15 to +15 deg (a Velodyne VLP-16).
  std::vector<double> vertical_angles_deg = UniformAngles(-15.0, 15.0, 16);
  double min_range = 0.0;   // hits closer than this give no point (metres)
  double max_range = 15.0;  // metres
  double range_noise_sigma = 0.01;  // metres, Gaussian along the ray
  uint64_t seed = 0;

  // `count` angles evenly spaced from `min_deg` to `max_deg` inclusive
  // (count 1: their mean).
  static std::vector<double> UniformAngles(double min_deg, double max_deg,
                                           int count);
  // VLP-16-like: 360 x 16 rays, -15..15 deg, 15 m, sigma 0.01 m.
  static SensorModel Lidar16();
  // Nodding 2D scanner: 181 beams over 180 deg, `sweeps` tilts from
  // min_tilt_deg to max_tilt_deg, 15 m, sigma 0.01 m.
  static SensorModel Tilting2d(int sweeps = 31, double min_tilt_deg = -30.0,
                               double max_tilt_deg = 30.0);

  // InvalidArgument naming the field: beams >= 1, 0 < fov <= 360, at least
  // one vertical angle, each in [-90, 90], 0 <= min_range < max_range,
  // sigma >= 0, all finite.
  Status Check() const;
  int RaysPerScan() const;  // horizontal_beams * vertical_angles_deg.size()
  // Unit direction of ray `ray` in the sensor frame; ray = layer *
  // horizontal_beams + beam.
  Eigen::Vector3d RayDirection(int ray) const;
};

struct SimulateOptions {
  int threads = 0;  // 0: std::thread::hardware_concurrency()
  std::string name_prefix =
      "sim_";  // scans are named <prefix><index, 4 digits>
};

struct SimulationReport {
  size_t scans = 0;
  size_t rays = 0;
  size_t points = 0;     // rays that gave a point
  size_t misses = 0;     // rays that hit nothing within max_range
  size_t too_close = 0;  // hits closer than min_range (also when the
                         // sensor sits inside an occupied voxel)
  int threads = 0;
  double seconds = 0.0;  // wall time of the ray casting
};

// One scan per pose of `world_from_sensor`: points in the sensor frame,
// has_pose true with the exact pose. InvalidArgument for a bad sensor
// model or a non-finite pose; FailedPrecondition for a map without an
// occupied voxel.
StatusOr<std::vector<Scan>> Simulate(
    const OccupancyMap& map, const std::vector<Rigid3>& world_from_sensor,
    const SensorModel& sensor, const SimulateOptions& options = {},
    SimulationReport* report = nullptr);
// Reads `map_path` (OccupancyMap::Read) and simulates.
StatusOr<std::vector<Scan>> Simulate(
    const std::string& map_path, const std::vector<Rigid3>& world_from_sensor,
    const SensorModel& sensor, const SimulateOptions& options = {},
    SimulationReport* report = nullptr);

// ---------------------------------------------------------------------------
// Paths

struct PathOptions {
  double step = 0.5;  // metres between consecutive poses along a segment
  // At a waypoint where the heading changes, the sensor turns in place in
  // increments of at most this many degrees (one pose per increment).
  double max_turn_deg = 30.0;
};

// Poses along the polyline through `waypoints` (world coordinates of the
// sensor). Each segment is split into ceil(length / step) equal pieces; the
// heading (yaw about z, zero roll and pitch) follows the segment being
// travelled, and at each corner the sensor turns in place. Waypoints closer
// than 1e-9 m to the previous one are skipped. The first pose is at
// waypoints[0] facing the first segment, the last at waypoints.back() facing
// along the last segment. InvalidArgument for fewer than two distinct
// waypoints or a non-positive step.
StatusOr<std::vector<Rigid3>> InterpolatePath(
    const std::vector<Eigen::Vector3d>& waypoints,
    const PathOptions& options = {});

// Sum of the distances between consecutive positions.
double PathLength(const std::vector<Rigid3>& path);

struct PathCheck {
  bool collision_free = true;
  size_t samples = 0;          // positions tested (poses and in between)
  double min_clearance = 0.0;  // smallest distance to an occupied voxel centre
                               // seen (capped at the search radius)
  Eigen::Vector3d worst_position = Eigen::Vector3d::Zero();
  size_t first_bad_pose = 0;  // index of the segment start where it failed
  std::string message;        // what failed, where (empty when free)
};

// Checks every pose and points every resolution/2 along the segments between
// consecutive poses: each must be IsFree(p, unknown_is_free) and have no
// occupied voxel centre within `clearance` metres.
PathCheck CheckPath(const OccupancyMap& map, const std::vector<Rigid3>& path,
                    double clearance, bool unknown_is_free = true);

// ---------------------------------------------------------------------------
// Odometry with drift

struct OdometryNoise {
  // Standard deviation of the error of each step's translation, per axis
  // (x, y in the sensor frame; also z when !planar), as a fraction of the
  // step length: 0.02 = 2 %.
  double translation_fraction = 0.02;
  // Standard deviation of each step's yaw error: yaw_deg_per_metre * step
  // length + yaw_fraction * |step yaw| (degrees).
  double yaw_deg_per_metre = 0.5;
  double yaw_fraction = 0.01;
  // Ground robot: no error in z, roll and pitch. Otherwise z gets the
  // translation error and roll, pitch get roll_pitch_deg_per_metre.
  bool planar = true;
  double roll_pitch_deg_per_metre = 0.0;
  uint64_t seed = 0;
};

struct Odometry {
  std::vector<Rigid3> poses;  // world_from_sensor; poses[0] = ground truth[0]
  double path_length = 0.0;   // of the ground truth
  double end_position_error = 0.0;  // |t_odo - t_gt| at the last pose
  double end_yaw_error_deg =
      0.0;  // rotation angle between them at the last pose
};

// odo_0 = gt_0, odo_i = odo_{i-1} * noisy(gt_{i-1}^-1 gt_i): relative motions
// corrupted by independent Gaussian errors (OdometryNoise), deterministic
// for a seed. With zero noise the ground truth is reproduced up to rounding
// (~1e-12). Empty input gives an empty result.
Odometry SimulateOdometry(const std::vector<Rigid3>& ground_truth,
                          const OdometryNoise& noise);

// ---------------------------------------------------------------------------
// A loop in OctoMap's geb079.bt (../shared/datasets/3d/mapping/octomap/)
//
// geb079.bt (Freiburg building 079, 0.08 m voxels) spans x -8..31,
// y -7.5..7.4, z -0.32..2.8: floor surface at z ~ 0.0, ceiling ~ 2.6 m. Only
// the main corridor (x -6.1..27.9, y -1.25..1.1, running along x) was driven
// and is known free; the rooms on both sides are seen only partly through
// their doors. A fire door at x ~ 11.3..11.7 narrows the corridor to
// y -0.44..0.28; cupboards narrow it at x 3.3..3.5 (y > -0.6 free) and at
// x 4.5..6 and 10..11.2 (y < 0.4 free).
//
// How the loop was found: a top view of the map (occupied / known free /
// unknown per 0.08 m column over z 0.6..1.4, rendered as a PNG) and per-x
// profiles of the free corridor width over z 0.2..1.9 showed the corridor
// and its narrowings; waypoints were then placed by hand and verified with
// CheckPath (clearance 0.3 m, unknown as free: the middle of the corridor,
// where the recording robot drove, is partly unknown), which reports a
// minimum distance to an occupied voxel centre of 0.367 m.
//
// The loop, at sensor height z = 1.0 m: start at (-4.5, -0.6) facing +x;
// east along the south lane (y -0.6) to x 10.6; through the fire door on the
// corridor axis (y -0.1, x 11..12); south lane again to the east end
// (26.8, -0.6); U-turn to (26.8, 0.4); west along the north lane (y 0.4),
// through the fire door again (y -0.1), past the cupboards at y 0.0
// (x 10.4..6.2) and y 0.3 (x 4.4..-5.2); U-turn at the west end
// (-5.2, 0.3) -> (-5.2, -0.6) and back to the start. Waypoints (x, y):
//   (-4.5,-0.6) (10.6,-0.6) (11.0,-0.1) (12.0,-0.1) (12.4,-0.6) (26.8,-0.6)
//   (26.8,0.4) (17.0,0.4) (12.4,0.4) (12.0,-0.1) (11.0,-0.1) (10.4,0.0)
//   (6.2,0.0) (4.4,0.3) (-5.2,0.3) (-5.2,-0.6) (-4.5,-0.6)
// First waypoint == last waypoint; 66.7 m long, 170 poses with
// InterpolatePath's defaults (0.5 m step, 30 deg turns). The two lanes run
// about 1 m apart in opposite directions, so besides the closure at the
// start every stretch is revisited.
std::vector<Eigen::Vector3d> Geb079CorridorLoop();

}  // namespace percept::maps
