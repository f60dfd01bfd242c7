#include "percept/core/statistics.h"
#include "percept/maps/scan_graph.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <atomic>
#include <functional>
#include <map>
#include <mutex>
#include <set>
#include <numeric>
#include <queue>
#include <optional>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <spdlog/spdlog.h>

#include "percept/cloud/filter.h"
#include "percept/cloud/kdtree.h"
#include "percept/cloud/normals.h"
#include "percept/cloud/registration.h"
#include "percept/core/parallel.h"
#include "percept/maps/mls_map.h"

namespace percept::maps {
namespace {

using Clock = std::chrono::steady_clock;
using optim::Matrix6d;
using Vector6d = Eigen::Matrix<double, 6, 1>;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

Eigen::Matrix3d ExpSo3(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (angle < 1e-12) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
}

Eigen::Vector3d LogSo3(const Eigen::Quaterniond& q) {
  Eigen::AngleAxisd aa(q.w() < 0 ? Eigen::Quaterniond(-q.coeffs()) : q);
  return aa.angle() * aa.axis();
}

// A scan ready for matching: downsampled in its sensor frame, with normals
// and a k-d tree, at two resolutions.
struct Level {
  PointSet points;
  cloud::KdTree tree;
};
struct PreparedScan {
  Level fine, coarse;
  Eigen::VectorXd descriptor;
  std::optional<MlsMap> mls;  // matcher kMls: the scan's MLS map (sensor frame)
};

StatusOr<Level> MakeLevel(const PointSet& sensor_points, double voxel, int neighbors) {
  Level level;
  PERCEPT_ASSIGN_OR_RETURN(level.points, cloud::VoxelDownsample(sensor_points, voxel));
  level.points.normals.resize(3, 0);
  cloud::NormalOptions n;
  n.k = neighbors;
  n.threads = 1;
  PERCEPT_RETURN_IF_ERROR(cloud::EstimateNormals(&level.points, n));
  level.tree = cloud::KdTree(level.points.positions, 12, 1);
  return level;
}

// Point-to-plane Gauss-Newton with a Huber kernel, right perturbation
// T <- T exp(delta), delta = (translation, rotation) as g2o orders them.
ScanMatch Match(const PointSet& source, const Level& target, const Rigid3& init, double max_dist,
                int max_iterations, double min_sigma,
                const std::pair<Rigid3, Matrix6d>* prior) {
  ScanMatch m;
  m.target_from_source = init;
  const Eigen::Index n = source.positions.cols();
  if (n == 0 || target.tree.empty()) return m;
  std::vector<int> hint(static_cast<size_t>(n), -1);
  const double max_sq = max_dist * max_dist;
  const double huber = max_dist / 3;
  double sigma = std::max(min_sigma, max_dist / 3);
  Matrix6d h_points = Matrix6d::Zero();
  for (int it = 0; it <= max_iterations; ++it) {
    const Eigen::Matrix3d r = m.target_from_source.rotation.toRotationMatrix();
    const Eigen::Vector3d& t = m.target_from_source.translation;
    Matrix6d h = Matrix6d::Zero();
    Vector6d g = Vector6d::Zero();
    size_t count = 0;
    double sse = 0;
    for (Eigen::Index i = 0; i < n; ++i) {
      const Eigen::Vector3d p = source.positions.col(i);
      const Eigen::Vector3d x = r * p + t;
      double d2 = 0;
      const int j = hint[i] >= 0 ? target.tree.NearestFrom(x, hint[i], max_sq, &d2)
                                 : target.tree.Nearest(x, max_sq, &d2);
      if (j < 0) continue;
      hint[i] = j;
      const Eigen::Vector3d nrm = target.points.normals.col(j).cast<double>();
      if (!nrm.allFinite()) continue;
      const double res = nrm.dot(x - target.points.positions.col(j));
      const Eigen::Vector3d nl = r.transpose() * nrm;
      Vector6d jac;
      jac << nl, p.cross(nl);
      const double w = std::abs(res) <= huber ? 1.0 : huber / std::abs(res);
      h.noalias() += w * jac * jac.transpose();
      g.noalias() += w * res * jac;
      sse += res * res;
      ++count;
    }
    m.correspondences = count;
    m.fitness = static_cast<double>(count) / static_cast<double>(n);
    m.rmse = count > 0 ? std::sqrt(sse / count) : 0;
    if (count < 6) break;
    sigma = std::max(min_sigma, m.rmse);
    h_points = h / (sigma * sigma);
    if (it == max_iterations) break;
    Matrix6d a = h_points;
    Vector6d b = g / (sigma * sigma);
    if (prior != nullptr) {
      const Rigid3 d = prior->first.Inverse() * m.target_from_source;
      Vector6d e;
      e << d.translation, LogSo3(d.rotation);
      Matrix6d jp = Matrix6d::Zero();
      jp.topLeftCorner<3, 3>() = d.rotation.toRotationMatrix();
      jp.bottomRightCorner<3, 3>() = Eigen::Matrix3d::Identity();
      a += jp.transpose() * prior->second * jp;
      b += jp.transpose() * prior->second * e;
    }
    const Vector6d delta = -a.ldlt().solve(b);
    if (!delta.allFinite()) break;
    m.target_from_source.translation += r * delta.head<3>();
    m.target_from_source.rotation =
        Eigen::Quaterniond(r * ExpSo3(delta.tail<3>())).normalized();
    m.iterations = it + 1;
    if (delta.head<3>().norm() < 1e-6 && delta.tail<3>().norm() < 1e-7) {
      m.converged = true;
      // One more evaluation at the final pose for the metrics.
      max_iterations = it + 1;
    }
  }
  m.information = h_points;
  return m;
}

// At full resolution first; when that does not settle (a correspondence
// distance too short for the initial error), coarse then fine, keeping the
// better of the two (by RMS among matches of similar fitness).
ScanMatch MatchPrepared(const PreparedScan& source, const PreparedScan& target,
                        const Rigid3& init, double max_dist, int max_iterations,
                        double min_sigma, const std::pair<Rigid3, Matrix6d>* prior) {
  ScanMatch direct = Match(source.fine.points, target.fine, init, max_dist, max_iterations,
                           min_sigma, prior);
  if (direct.converged && direct.rmse <= max_dist / 4) return direct;
  const ScanMatch coarse = Match(source.coarse.points, target.coarse, init, 3 * max_dist,
                                 max_iterations, min_sigma, prior);
  if (coarse.correspondences < 6) return direct;
  ScanMatch fine = Match(source.fine.points, target.fine, coarse.target_from_source, max_dist,
                         max_iterations, min_sigma, prior);
  fine.iterations += coarse.iterations;
  const bool fine_better = fine.fitness > direct.fitness + 0.05 ||
                           (fine.fitness > direct.fitness - 0.05 && fine.rmse < direct.rmse);
  return fine_better ? fine : direct;
}

// MLS map matching as the constraint source: the fitness and RMS of the
// patch ICP, and its information matrix (same convention as ours).
ScanMatch MatchMls(const MlsMap& source, const MlsMap& target, const Rigid3& init,
                   double max_dist, int max_iterations) {
  MlsMatchOptions mo;
  mo.max_iterations = std::max(10, 2 * max_iterations);
  mo.max_correspondence_distance = std::max(3 * max_dist, 4 * target.options().cell_size);
  mo.min_fitness = 0;
  mo.threads = 1;
  ScanMatch m;
  m.target_from_source = init;
  StatusOr<MlsMatchResult> r = MatchMlsMaps(source, target, init, mo);
  if (!r.ok()) return m;
  m.target_from_source = r->transform;
  m.information = r->information;
  m.fitness = r->fitness;
  m.rmse = r->rmse;
  m.correspondences = r->class_correspondences[0] + r->class_correspondences[1] +
                      r->class_correspondences[2];
  m.iterations = r->iterations;
  m.converged = r->converged;
  return m;
}

Eigen::VectorXd Descriptor(const PointSet& points, double max_range, double z_lo, double z_hi) {
  constexpr int kRanges = 16, kHeights = 8;
  Eigen::VectorXd d = Eigen::VectorXd::Zero(kRanges + kHeights);
  for (Eigen::Index i = 0; i < points.positions.cols(); ++i) {
    const Eigen::Vector3d p = points.positions.col(i);
    const double range = std::hypot(p.x(), p.y());
    const int rb = std::min(kRanges - 1, static_cast<int>(kRanges * range / max_range));
    const int zb = std::clamp(static_cast<int>(kHeights * (p.z() - z_lo) / (z_hi - z_lo)), 0,
                              kHeights - 1);
    d[rb] += 1;
    d[kRanges + zb] += 1;
  }
  const double total = std::max(1.0, d.head<kRanges>().sum());
  return d / total;
}

Matrix6d OdometryInformation(const Rigid3& motion, const ScanGraphOptions& o) {
  const double step = motion.translation.norm();
  const double st = std::max(o.odometry_min_translation_sigma, o.odometry_translation_sigma * step);
  const double sr = std::max(o.odometry_min_rotation_sigma_deg,
                             o.odometry_rotation_sigma_deg_per_m * step) * M_PI / 180;
  Vector6d diag;
  diag << Eigen::Vector3d::Constant(1 / (st * st)), Eigen::Vector3d::Constant(1 / (sr * sr));
  return diag.asDiagonal();
}

Matrix6d Symmetric(const Matrix6d& m) { return 0.5 * (m + m.transpose()); }


// Connected components over the edges (union-find); labels per vertex.
std::vector<size_t> Components(size_t n, const std::vector<optim::PoseGraphEdge>& edges,
                               size_t* count) {
  std::vector<size_t> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  std::function<size_t(size_t)> find = [&](size_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  for (const auto& e : edges) parent[find(static_cast<size_t>(e.from))] = find(static_cast<size_t>(e.to));
  std::vector<size_t> label(n);
  std::map<size_t, size_t> ids;
  for (size_t i = 0; i < n; ++i) {
    label[i] = ids.emplace(find(i), ids.size()).first->second;
  }
  *count = ids.size();
  return label;
}

// Places the vertices along the edges, best fit first (a maximum spanning
// tree by fitness), from vertex 0 and then from the first vertex of every
// piece not reached, which keeps its pose. Pieces that the sequential chain
// left apart, and that loop closures joined, then start where those closures
// put them rather than where the cut chain left them.
void PlaceBySpanningTree(optim::PoseGraph* graph, const std::vector<double>& edge_fitness) {
  const size_t n = graph->vertices.size();
  std::vector<std::vector<size_t>> incident(n);
  for (size_t e = 0; e < graph->edges.size(); ++e) {
    incident[static_cast<size_t>(graph->edges[e].from)].push_back(e);
    incident[static_cast<size_t>(graph->edges[e].to)].push_back(e);
  }
  std::vector<bool> placed(n, false);
  for (size_t root = 0; root < n; ++root) {
    if (placed[root]) continue;
    placed[root] = true;
    std::priority_queue<std::pair<double, size_t>> queue;  // (fitness, edge)
    for (size_t e : incident[root]) queue.emplace(edge_fitness[e], e);
    while (!queue.empty()) {
      const optim::PoseGraphEdge& edge = graph->edges[queue.top().second];
      queue.pop();
      const size_t from = static_cast<size_t>(edge.from), to = static_cast<size_t>(edge.to);
      if (placed[from] == placed[to]) continue;
      const size_t next = placed[from] ? to : from;
      graph->vertices[next].world_from_node =
          placed[from] ? graph->vertices[from].world_from_node * edge.measurement
                       : graph->vertices[to].world_from_node * edge.measurement.Inverse();
      placed[next] = true;
      for (size_t e : incident[next]) queue.emplace(edge_fitness[e], e);
    }
  }
}

}  // namespace

const char* EdgeKindName(EdgeKind kind) {
  switch (kind) {
    case EdgeKind::kIcp: return "icp";
    case EdgeKind::kOdometry: return "odometry";
    case EdgeKind::kLoopClosure: return "loop_closure";
  }
  return "?";
}

Status ScanGraphOptions::Check() const {
  if (voxel < 0 || max_correspondence_distance < 0 || loop_radius < 0 || loop_max_distance < 0) {
    return InvalidArgument("scan_graph: voxel, distances and radii must be >= 0");
  }
  if (max_iterations < 1) return InvalidArgument("scan_graph: max_iterations must be >= 1");
  if (normal_neighbors < 3) return InvalidArgument("scan_graph: normal_neighbors must be >= 3");
  if (!(min_fitness >= 0 && min_fitness <= 1) || !(loop_min_fitness >= 0 && loop_min_fitness <= 1)) {
    return InvalidArgument("scan_graph: fitness thresholds are fractions in [0, 1]");
  }
  if (!(effective_correspondences > 0) || !(max_rmse >= 0)) {
    return InvalidArgument("scan_graph: effective_correspondences must be > 0, max_rmse >= 0");
  }
  if (!(odometry_weight >= 0) || !(odometry_translation_sigma > 0) ||
      !(odometry_min_translation_sigma > 0) || !(odometry_min_rotation_sigma_deg > 0) ||
      !(odometry_rotation_sigma_deg_per_m >= 0) || !(min_sigma > 0)) {
    return InvalidArgument("scan_graph: odometry sigmas and min_sigma must be > 0");
  }
  if (!(mls_cell_size > 0)) return InvalidArgument("scan_graph: mls_cell_size must be > 0");
  if (loop_min_separation < 1 || loop_descriptor_candidates < 0 || loop_proximity_candidates < 0) {
    return InvalidArgument(
        "scan_graph: loop_min_separation >= 1, loop_proximity_candidates and "
        "loop_descriptor_candidates >= 0");
  }
  return Status::Ok();
}

ScanMatch MatchScans(const PointSet& source, const PointSet& target, const Rigid3& init,
                     const ScanMatchOptions& options,
                     const std::pair<Rigid3, optim::Matrix6d>* prior) {
  Level t;
  t.points = target;
  t.tree = cloud::KdTree(target.positions, 12, options.threads);
  return Match(source, t, init, options.max_correspondence_distance, options.max_iterations,
               options.min_sigma, prior);
}

StatusOr<PointSet> MergeScans(const std::vector<Scan>& scans, const std::vector<Rigid3>& poses,
                              double voxel) {
  if (scans.size() != poses.size()) {
    return InvalidArgument("MergeScans: " + std::to_string(poses.size()) + " poses for " +
                           std::to_string(scans.size()) + " scans");
  }
  size_t total = 0;
  for (const Scan& s : scans) total += s.points.size();
  PointSet merged;
  merged.Resize(total);
  Eigen::Index at = 0;
  for (size_t k = 0; k < scans.size(); ++k) {
    const PointSet w = WorldPoints(scans[k].points, poses[k]);
    merged.positions.middleCols(at, w.positions.cols()) = w.positions;
    at += w.positions.cols();
  }
  if (voxel <= 0) return merged;
  return cloud::VoxelDownsample(merged, voxel);
}

StatusOr<ScanGraphResult> BuildScanGraph(const std::vector<Scan>& scans,
                                         const ScanGraphOptions& o) {
  PERCEPT_RETURN_IF_ERROR(o.Check());
  const auto start = Clock::now();
  const size_t n = scans.size();
  if (n < 2) return InvalidArgument("scan_graph: needs at least 2 scans, got " + std::to_string(n));
  bool has_odometry = true;
  for (const Scan& s : scans) {
    if (s.points.empty()) return InvalidArgument("scan_graph: scan '" + s.name + "' is empty");
    has_odometry = has_odometry && s.has_pose;
  }
  const bool has_guess = has_odometry;
  if (o.pose_role == ScanGraphOptions::PoseRole::kInitialGuess) has_odometry = false;
  const int threads = ResolveThreads(o.threads, n);
  std::mutex report_mutex;  // progress is reported from the matching threads
  auto report = [&](const std::string& phase, size_t done, size_t total) {
    if (!o.progress) return;
    std::lock_guard<std::mutex> lock(report_mutex);
    o.progress(phase, done, total);
  };
  auto cancelled = [&] { return o.cancelled && o.cancelled(); };

  ScanGraphResult result;
  // Scale from the data: the median scan extent.
  std::vector<double> extents;
  for (const Scan& s : scans) extents.push_back(ScanExtent(s));
  const double voxel = o.voxel > 0 ? o.voxel : Median(extents) / 100;
  const double max_dist = o.max_correspondence_distance > 0 ? o.max_correspondence_distance : 4 * voxel;
  const double loop_dist = o.loop_max_distance > 0 ? o.loop_max_distance : 2 * max_dist;
  const double max_rmse = o.max_rmse > 0 ? o.max_rmse : max_dist / 5;
  // (MLS matching's RMS is over patch planes of the cell size: only a given
  // max_rmse applies to it.)
  const bool rmse_check = o.matcher == ScanGraphOptions::Matcher::kIcp || o.max_rmse > 0;
  auto good = [&](const ScanMatch& m, double min_fitness) {
    return m.fitness >= min_fitness && (!rmse_check || m.rmse <= max_rmse) &&
           m.information.allFinite() && m.correspondences >= 6;
  };
  auto information = [&](const ScanMatch& m) -> Matrix6d {
    const double scale = std::min(1.0, o.effective_correspondences /
                                           std::max<double>(1, m.correspondences));
    return Symmetric(m.information * scale);
  };
  result.voxel = voxel;
  result.max_correspondence_distance = max_dist;

  // 1. Prepare.
  std::vector<PreparedScan> prepared(n);
  PERCEPT_RETURN_IF_ERROR(ParallelFor(n, threads, [&](size_t k, int) -> Status {
    PERCEPT_ASSIGN_OR_RETURN(prepared[k].fine,
                             MakeLevel(scans[k].points, voxel, o.normal_neighbors));
    PERCEPT_ASSIGN_OR_RETURN(prepared[k].coarse,
                             MakeLevel(scans[k].points, 3 * voxel, o.normal_neighbors));
    if (prepared[k].fine.points.size() < 10) {
      return InvalidArgument("scan_graph: scan '" + scans[k].name + "' has only " +
                             std::to_string(prepared[k].fine.points.size()) +
                             " points after the " + std::to_string(voxel) +
                             " m voxel grid (empty, or in other units?)");
    }
    return Status::Ok();
  }));
  if (cancelled()) return Cancelled("scan_graph: interrupted");
  const bool use_mls = o.matcher == ScanGraphOptions::Matcher::kMls;
  if (use_mls) {
    MlsMapOptions mo;
    mo.cell_size = o.mls_cell_size;
    PERCEPT_RETURN_IF_ERROR(mo.Check());
    PERCEPT_RETURN_IF_ERROR(ParallelFor(n, threads, [&](size_t k, int) -> Status {
      MlsMap map(mo);
      PERCEPT_RETURN_IF_ERROR(map.Insert(scans[k].points, Eigen::Vector3d::Zero()));
      map.Classify();
      prepared[k].mls = std::move(map);
      return Status::Ok();
    }));
  }
  report("prepare", n, n);
  // The constraint source: our ICP, or MLS map matching (no odometry prior).
  auto match = [&](size_t source, size_t target, const Rigid3& init, double dist,
                   const std::pair<Rigid3, Matrix6d>* prior) {
    if (use_mls) {
      return MatchMls(*prepared[source].mls, *prepared[target].mls, init, dist, o.max_iterations);
    }
    return MatchPrepared(prepared[source], prepared[target], init, dist, o.max_iterations,
                         o.min_sigma, prior);
  };

  // A match started from a global registration of the coarse levels (FPFH +
  // RANSAC): no initial guess needed. An empty match when it finds nothing.
  auto global_match = [&](size_t source, size_t target, double dist, uint64_t seed) {
    cloud::GlobalOptions g;
    g.voxel = 3 * voxel;
    g.max_iterations = 20000;
    g.min_fitness = 0;
    g.seed = seed;
    g.threads = 1;
    StatusOr<cloud::RegistrationResult> gr = cloud::GlobalRegistration(
        prepared[source].coarse.points, prepared[target].coarse.points, g);
    if (!gr.ok() || !(gr->fitness > 0)) return ScanMatch();
    const Eigen::Matrix4d t = gr->transformation;
    const Rigid3 init(Eigen::Quaterniond(Eigen::Matrix3d(t.topLeftCorner<3, 3>())).normalized(),
                      t.topRightCorner<3, 1>());
    return match(source, target, init, dist, nullptr);
  };

  // 2. Sequential matches (independent given the odometry: in parallel).
  const auto match_start = Clock::now();
  std::vector<ScanMatch> seq(n);
  // The scan each sequential match is onto: the previous one, or with
  // sequential_global an earlier one when the previous does not overlap.
  std::vector<size_t> anchor(n);
  for (size_t k = 1; k < n; ++k) anchor[k] = k - 1;
  std::vector<Rigid3> odometry(n);
  for (size_t k = 0; k < n; ++k) odometry[k] = scans[k].world_from_sensor;
  auto odometry_motion = [&](size_t k) { return odometry[k - 1].Inverse() * odometry[k]; };
  auto sequential = [&](size_t k, const Rigid3& init) {
    std::pair<Rigid3, Matrix6d> prior;
    const bool use_prior = has_odometry && o.odometry_prior && o.odometry_weight > 0;
    if (use_prior) {
      prior = {odometry_motion(k), o.odometry_weight * OdometryInformation(odometry_motion(k), o)};
    }
    return match(k, k - 1, init, max_dist, use_prior ? &prior : nullptr);
  };
  if (has_guess) {
    std::atomic<size_t> done{0};
    PERCEPT_RETURN_IF_ERROR(ParallelFor(n - 1, threads, [&](size_t i, int) -> Status {
      if (cancelled()) return Cancelled("scan_graph: interrupted");
      seq[i + 1] = sequential(i + 1, odometry_motion(i + 1));
      report("sequential", ++done, n - 1);
      return Status::Ok();
    }));
  } else {
    Rigid3 velocity;
    for (size_t k = 1; k < n; ++k) {
      if (cancelled()) return Cancelled("scan_graph: interrupted");
      seq[k] = sequential(k, velocity);
      // A turn in place breaks the constant-velocity guess: try standing still.
      const bool moving = !velocity.translation.isZero() ||
                          velocity.rotation.angularDistance(Eigen::Quaterniond::Identity()) > 0;
      if (!good(seq[k], o.min_fitness) && moving) {
        ScanMatch still = sequential(k, Rigid3());
        if (good(still, o.min_fitness) || still.fitness > seq[k].fitness) seq[k] = still;
      }
      if (o.sequential_global) {
        // A wrong local minimum can fit a fair share of the points too: the
        // better fit of the two wins, whether or not the first was good.
        const ScanMatch g = global_match(k, k - 1, max_dist, o.seed + k);
        const bool g_good = good(g, o.min_fitness);
        if ((g_good && !good(seq[k], o.min_fitness)) ||
            (g_good == good(seq[k], o.min_fitness) && g.fitness > seq[k].fitness)) {
          seq[k] = g;
        }
        // No overlap with the previous scan (a view from above after a ring
        // around the object): the best fit among the earlier scans, so that
        // the chain does not break.
        if (!good(seq[k], o.min_fitness)) {
          for (size_t j = k - 1; j-- > 0;) {
            if (cancelled()) return Cancelled("scan_graph: interrupted");
            const ScanMatch e = global_match(k, j, max_dist, o.seed + k * 7919 + j);
            if (good(e, o.min_fitness) &&
                (!good(seq[k], o.min_fitness) || e.fitness > seq[k].fitness)) {
              seq[k] = e;
              anchor[k] = j;
            }
          }
          result.matched_pairs += k - 1;
        }
      }
      // Only an accepted match seeds the next one.
      velocity = good(seq[k], o.min_fitness) ? seq[k].target_from_source : Rigid3();
      report("sequential", k, n - 1);
    }
  }
  result.matched_pairs += n - 1;

  // The graph: vertices from the chained matches (odometry where they fail).
  optim::PoseGraph& graph = result.graph;
  graph.vertices.resize(n);
  result.initial_poses.resize(n);
  result.initial_poses[0] = has_guess ? odometry[0] : Rigid3();
  for (size_t k = 0; k < n; ++k) graph.vertices[k].id = static_cast<int64_t>(k);
  graph.vertices[0].world_from_node = result.initial_poses[0];
  std::vector<double> edge_fitness;  // per graph edge
  for (size_t k = 1; k < n; ++k) {
    ScanEdgeReport rep;
    rep.from = anchor[k];
    rep.to = k;
    rep.source = "sequential";
    rep.fitness = seq[k].fitness;
    rep.rmse = seq[k].rmse;
    rep.iterations = seq[k].iterations;
    rep.measurement = seq[k].target_from_source;
    optim::PoseGraphEdge edge;
    edge.from = static_cast<int64_t>(anchor[k]);
    edge.to = static_cast<int64_t>(k);
    if (good(seq[k], o.min_fitness)) {
      edge.measurement = seq[k].target_from_source;
      edge.information = information(seq[k]);
      rep.kind = EdgeKind::kIcp;
      rep.accepted = true;
      ++result.sequential_edges;
    } else {
      ++result.sequential_failures;
      spdlog::warn("scan_graph: {} -> {}: ICP fitness {:.3f} (min {:.3f}), inlier RMS {:.4g} m "
                   "(max {:.4g}){}",
                   scans[k].name, scans[k - 1].name, seq[k].fitness, o.min_fitness, seq[k].rmse,
                   max_rmse,
                   has_odometry ? ", odometry edge used"
                   : o.sequential_global ? " (nor any earlier scan): the graph is cut here"
                                         : ": the graph is cut here");
      if (has_odometry) {
        edge.measurement = odometry_motion(k);
        edge.information = OdometryInformation(edge.measurement, o);
        rep.kind = EdgeKind::kOdometry;
        rep.accepted = true;
      }
    }
    if (rep.accepted) {
      graph.edges.push_back(edge);
      edge_fitness.push_back(rep.fitness);
    }
    result.edges.push_back(rep);
    const Rigid3 chained = graph.vertices[rep.accepted ? anchor[k] : k - 1].world_from_node *
                           (rep.accepted ? edge.measurement
                                         : (has_odometry ? odometry_motion(k) : Rigid3()));
    graph.vertices[k].world_from_node = chained;
    result.initial_poses[k] = has_guess ? odometry[k] : chained;
  }
  if (o.pose_role == ScanGraphOptions::PoseRole::kInitialGuess && has_guess) {
    for (size_t k = 0; k < n; ++k) graph.vertices[k].world_from_node = odometry[k];
  }
  // Without any pose, a cut chain leaves its pieces at arbitrary places: a
  // loop-closure candidate between two pieces is verified from a global
  // registration, not from that estimate.
  size_t sequential_pieces = 1;
  const std::vector<size_t> piece = Components(n, graph.edges, &sequential_pieces);
  const bool pieces_misplaced = !has_guess && sequential_pieces > 1;

  // 3. Loop closures, in sequence order, re-optimising after each accepted
  // one so that later candidates are judged on a corrected estimate.
  optim::PoseGraphOptions po;
  po.loop_closure_robustness = o.robustness;
  po.switch_prior_sigma = o.switch_prior_sigma;
  po.loss_scale = o.loss_scale;
  po.num_threads = threads;
  po.cancelled = o.cancelled;
  std::vector<double> steps;
  for (size_t k = 1; k < n; ++k) {
    steps.push_back((graph.vertices[k].world_from_node.translation -
                     graph.vertices[k - 1].world_from_node.translation).norm());
  }
  result.loop_radius = o.loop_radius > 0 ? o.loop_radius : 10 * Median(steps);

  if (o.loop_closure && n > static_cast<size_t>(o.loop_min_separation)) {
    // Descriptors.
    std::vector<double> ranges, heights;
    for (const PreparedScan& p : prepared) {
      for (Eigen::Index i = 0; i < p.coarse.points.positions.cols(); i += 7) {
        ranges.push_back(p.coarse.points.positions.col(i).head<2>().norm());
        heights.push_back(p.coarse.points.positions(2, i));
      }
    }
    std::sort(ranges.begin(), ranges.end());
    std::sort(heights.begin(), heights.end());
    const double max_range = std::max(1e-6, ranges[ranges.size() * 95 / 100]);
    const double z_lo = heights[heights.size() * 2 / 100];
    const double z_hi = std::max(z_lo + 1e-6, heights[heights.size() * 98 / 100]);
    for (PreparedScan& p : prepared) p.descriptor = Descriptor(p.coarse.points, max_range, z_lo, z_hi);

    std::set<std::pair<size_t, size_t>> tried;
    size_t accepted_since_opt = 0;
    for (size_t j = static_cast<size_t>(o.loop_min_separation); j < n; ++j) {
      if (cancelled()) return Cancelled("scan_graph: interrupted");
      report("loop closure", j, n);
      struct Candidate {
        size_t i;
        std::string source;
        double score;
      };
      std::vector<Candidate> candidates;
      // Proximity: the closest earlier scans within the radius (the previous
      // scan is already linked by its sequential edge).
      const Eigen::Vector3d cj = graph.vertices[j].world_from_node.translation;
      std::vector<std::pair<double, size_t>> near;
      for (size_t i = 0; i + o.loop_min_separation <= j && i + 1 < j; ++i) {
        if (i == anchor[j]) continue;  // linked by its sequential edge
        const double d = (graph.vertices[i].world_from_node.translation - cj).norm();
        if (d < result.loop_radius) near.emplace_back(d, i);
      }
      std::sort(near.begin(), near.end());
      if (near.size() > static_cast<size_t>(o.loop_proximity_candidates)) {
        near.resize(static_cast<size_t>(o.loop_proximity_candidates));
      }
      for (const auto& [d, i] : near) candidates.push_back({i, "proximity", d});
      const size_t best_i = near.empty() ? n : near.front().second;
      // Descriptor neighbours.
      if (o.loop_descriptor_candidates > 0) {
        std::vector<std::pair<double, size_t>> by_descriptor;
        for (size_t i = 0; i + o.loop_min_separation <= j && i + 1 < j; ++i) {
          if (i == anchor[j]) continue;
          by_descriptor.emplace_back((prepared[i].descriptor - prepared[j].descriptor).lpNorm<1>(), i);
        }
        const size_t k = std::min<size_t>(by_descriptor.size(), o.loop_descriptor_candidates);
        std::partial_sort(by_descriptor.begin(), by_descriptor.begin() + k, by_descriptor.end());
        for (size_t c = 0; c < k; ++c) {
          // Not next to a proximity candidate already tried.
          if (best_i < n && std::abs(static_cast<long>(by_descriptor[c].second) - static_cast<long>(best_i)) < 2) {
            continue;
          }
          candidates.push_back({by_descriptor[c].second, "descriptor", by_descriptor[c].first});
        }
      }
      for (const Candidate& cand : candidates) {
        const size_t i = cand.i;
        if (!tried.emplace(i, j).second) continue;
        ++result.loop_candidates;
        const Rigid3 estimate =
            graph.vertices[i].world_from_node.Inverse() * graph.vertices[j].world_from_node;
        const bool apart = pieces_misplaced && piece[i] != piece[j];
        ScanMatch m;
        if (cand.source == "proximity" && !apart) {
          m = match(j, i, estimate, loop_dist, nullptr);
        }
        if (cand.source == "descriptor" || apart ||
            (has_odometry && !good(m, o.loop_min_fitness))) {
          const ScanMatch mg = global_match(j, i, loop_dist, o.seed + i * 7919 + j);
          if (good(mg, o.loop_min_fitness) || mg.fitness > m.fitness) m = mg;
        }
        ++result.matched_pairs;
        ScanEdgeReport rep;
        rep.from = i;
        rep.to = j;
        rep.kind = EdgeKind::kLoopClosure;
        rep.source = cand.source;
        rep.fitness = m.fitness;
        rep.rmse = m.rmse;
        rep.iterations = m.iterations;
        rep.measurement = m.target_from_source;
        // Judged at the sequential distance, where a partial overlap cannot
        // hide behind far correspondences.
        if (m.correspondences >= 6) {
          m = match(j, i, m.target_from_source, max_dist, nullptr);
          rep.fitness = m.fitness;
          rep.rmse = m.rmse;
          rep.measurement = m.target_from_source;
        }
        if (good(m, o.loop_min_fitness)) {
          optim::PoseGraphEdge edge;
          edge.from = static_cast<int64_t>(i);
          edge.to = static_cast<int64_t>(j);
          edge.measurement = m.target_from_source;
          edge.information = information(m);
          edge.loop_closure = true;
          edge.label = cand.source;
          graph.edges.push_back(edge);
          edge_fitness.push_back(m.fitness);
          rep.accepted = true;
          ++result.loop_verified;
          ++accepted_since_opt;
        }
        result.edges.push_back(rep);
      }
      // With odometry, later candidates are judged on the corrected estimate;
      // an initial guess is kept as the reference for every candidate.
      if (accepted_since_opt > 0 && has_odometry) {
        optim::PoseGraph trial = graph;
        StatusOr<optim::PoseGraphSummary> s = optim::OptimizePoseGraph(&trial, po);
        if (s.ok() && s->usable) graph.vertices = trial.vertices;
        accepted_since_opt = 0;
      }
    }
  }
  result.matching_time_s = Seconds(match_start);

  // 4. Final optimisation. A cut graph keeps each piece's first scan fixed.
  const auto opt_start = Clock::now();
  if (pieces_misplaced) PlaceBySpanningTree(&graph, edge_fitness);
  // Which edges the robustness applies to: loop closures; with an initial
  // guess (object scans, no odometry) every match, since no sequential edge
  // is more trustworthy than another.
  for (optim::PoseGraphEdge& e : graph.edges) {
    e.loop_closure = !has_odometry || optim::IsLoopClosure(e.from, e.to);
  }
  const std::vector<size_t> label = Components(n, graph.edges, &result.components);
  if (result.components > 1) {
    spdlog::warn("scan_graph: the graph falls into {} disconnected pieces; each keeps its first "
                 "scan where the chain left it",
                 result.components);
    std::vector<bool> seen(result.components, false);
    for (size_t k = 0; k < n; ++k) {
      if (!seen[label[k]]) {
        graph.vertices[k].fixed = true;
        seen[label[k]] = true;
      }
    }
  } else {
    graph.vertices[0].fixed = true;
  }
  PERCEPT_ASSIGN_OR_RETURN(result.summary, optim::OptimizePoseGraph(&graph, po));
  result.optimisation_time_s = Seconds(opt_start);
  std::map<std::pair<size_t, size_t>, bool> rejected;
  for (const optim::LoopClosureReport& lc : result.summary.loop_closures) {
    rejected[{static_cast<size_t>(lc.from), static_cast<size_t>(lc.to)}] = lc.rejected;
  }
  for (ScanEdgeReport& rep : result.edges) {
    if (rep.kind != EdgeKind::kLoopClosure || !rep.accepted) continue;
    auto it = rejected.find({rep.from, rep.to});
    if (it != rejected.end() && it->second) {
      rep.rejected_by_optimizer = true;
      ++result.loop_rejected;
    }
  }
  result.poses.resize(n);
  for (size_t k = 0; k < n; ++k) result.poses[k] = graph.vertices[k].world_from_node;
  result.time_s = Seconds(start);
  return result;
}

}  // namespace percept::maps
