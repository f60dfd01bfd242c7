// ICP (point-to-point, point-to-plane; GICP through pcl_registration.cc) and
// EvaluateRegistration. Everything runs in the target's local frame; the
// transforms the caller sees are in world coordinates.
//
// One pass over the source per iteration: transform each point by the
// current pose, find its nearest target point within the correspondence
// distance, and accumulate the normal equations of the update. The pass
// runs in blocks on ParallelFor; each block has its own accumulator, summed
// in block order, so the result does not depend on the number of threads.
//
// The pass reuses the previous one's answers without changing any: once the
// pose moves little, each search starts at the previous correspondence;
// once it has all but stopped, most searches are skipped: a point whose
// nearest target point was separated from the second nearest by a gap keeps
// that nearest point while it moves less than half the gap (and a point
// without a correspondence stays without one while it moves less than its
// excess distance). The update's motion is bounded at the source's box
// corners each iteration.
#include "percept/cloud/registration.h"

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "pcl_registration.h"
#include "percept/cloud/filter.h"
#include "percept/cloud/kdtree.h"
#include "percept/cloud/normals.h"
#include "percept/core/parallel.h"
#include "percept/core/strings.h"

namespace percept::cloud {
namespace {

using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Vector6d = Eigen::Matrix<double, 6, 1>;

constexpr size_t kBlock = 1024;  // source points per parallel work item
// Correspondences per solve: point-to-point needs 3, point-to-plane 6.
constexpr size_t kMinPointToPoint = 3;
constexpr size_t kMinPointToPlane = 6;
// What a pass reuses (see Reuse), by how far the last update moved the
// source, as a fraction of the inlier RMSE: hints below kHintMotion, margins
// below kMarginMotion. Margins wait until the pose has all but stopped:
// Open3D's default stopping rule (which is ours) usually ends the run
// before, so they serve runs continued past convergence (fixed iteration
// counts, tight criteria), where they make each pass several times cheaper.
constexpr double kHintMotion = 0.25;
constexpr double kMarginMotion = 1e-2;

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

bool FiniteColumn(const Eigen::Matrix3Xd& m, Eigen::Index i) {
  return std::isfinite(m(0, i)) && std::isfinite(m(1, i)) && std::isfinite(m(2, i));
}

// Conjugation by a translation: the transform in a frame whose origin is at
// `origin` (local = world - origin) from the world transform, and back.
Eigen::Matrix4d WorldToLocal(const Eigen::Matrix4d& world, const Eigen::Vector3d& origin) {
  Eigen::Matrix4d local = world;
  local.topRightCorner<3, 1>() =
      world.topLeftCorner<3, 3>() * origin + world.topRightCorner<3, 1>() - origin;
  return local;
}

Eigen::Matrix4d LocalToWorld(const Eigen::Matrix4d& local, const Eigen::Vector3d& origin) {
  Eigen::Matrix4d world = local;
  world.topRightCorner<3, 1>() =
      local.topRightCorner<3, 1>() + origin - local.topLeftCorner<3, 3>() * origin;
  return world;
}

// The finite positions of `cloud` in the frame of `frame_origin`.
Eigen::Matrix3Xd FinitePositionsIn(const PointSet& cloud, const Eigen::Vector3d& frame_origin,
                                   std::vector<Eigen::Index>* kept = nullptr) {
  const Eigen::Vector3d shift = cloud.origin - frame_origin;
  Eigen::Index n = 0;
  for (Eigen::Index i = 0; i < cloud.positions.cols(); ++i) n += FiniteColumn(cloud.positions, i);
  Eigen::Matrix3Xd out(3, n);
  if (kept != nullptr) kept->clear();
  Eigen::Index c = 0;
  for (Eigen::Index i = 0; i < cloud.positions.cols(); ++i) {
    if (!FiniteColumn(cloud.positions, i)) continue;
    out.col(c++) = cloud.positions.col(i) + shift;
    if (kept != nullptr) kept->push_back(i);
  }
  return out;
}

double KernelWeight(RobustKernel kernel, double r, double scale) {
  switch (kernel) {
    case RobustKernel::kNone:
      return 1;
    case RobustKernel::kHuber: {
      const double a = std::abs(r);
      return a <= scale ? 1 : scale / a;
    }
    case RobustKernel::kTukey: {
      const double u = r / scale;
      if (std::abs(u) >= 1) return 0;
      const double v = 1 - u * u;
      return v * v;
    }
  }
  return 1;
}

// The finite positions of a cloud in the work frame: the cloud's own matrix
// when it is already there (same origin, all finite), else a shifted copy
// without the non-finite points (`kept` then lists the columns kept).
struct WorkPositions {
  const Eigen::Matrix3Xd* m = nullptr;
  Eigen::Matrix3Xd storage;
  bool copied = false;
  std::vector<Eigen::Index> kept;

  WorkPositions(const PointSet& cloud, const Eigen::Vector3d& frame_origin) {
    if (cloud.origin == frame_origin && cloud.positions.allFinite()) {
      m = &cloud.positions;
      return;
    }
    storage = FinitePositionsIn(cloud, frame_origin, &kept);
    m = &storage;
    copied = true;
  }
  WorkPositions(const WorkPositions&) = delete;
  WorkPositions& operator=(const WorkPositions&) = delete;
};

// One resolution level: the clouds in the work frame (views of the full
// clouds, or owned downsampled copies) and the target's tree. Not movable:
// it points into itself.
struct Level {
  const Eigen::Matrix3Xd* source = nullptr;
  const Eigen::Matrix3Xd* target = nullptr;
  const Eigen::Matrix3Xf* normals = nullptr;  // point-to-plane only (NaN where unknown)
  Eigen::Matrix3Xd source_storage, target_storage;
  Eigen::Matrix3Xf normals_storage;
  KdTree tree;
  double max_distance = 0;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // linearisation point
  double scale = 1;                                  // RMS distance of the target from the centre
  double eps = 0;  // rounding allowance for proven margins (metres)

  Level() = default;
  Level(const Level&) = delete;
  Level& operator=(const Level&) = delete;
};

// What one pass over the source accumulates.
struct alignas(64) Accumulator {
  Matrix6d ata = Matrix6d::Zero();  // point-to-plane (upper triangle)
  Vector6d atb = Vector6d::Zero();
  double sw = 0;  // point-to-point: weighted sums about the centre
  Eigen::Vector3d sp = Eigen::Vector3d::Zero(), sq = Eigen::Vector3d::Zero();
  Eigen::Matrix3d spq = Eigen::Matrix3d::Zero();
  double sum_d2 = 0;  // over correspondences (unweighted), for the RMSE
  size_t count = 0;   // correspondences
  size_t used = 0;    // of them in the normal equations

  void Add(const Accumulator& o) {
    ata += o.ata;
    atb += o.atb;
    sw += o.sw;
    sp += o.sp;
    sq += o.sq;
    spq += o.spq;
    sum_d2 += o.sum_d2;
    count += o.count;
    used += o.used;
  }
};

// kNothing: every search from the root. kHints: each search starts at the
// previous correspondence, bounded by its moved distance: cheaper once the
// pose moves little, dearer while it moves a lot (the pairs are stale, the
// climbs long). kMargins: as kHints, and most searches are skipped on proven
// margins; renewing a margin costs a two-nearest search (about twice a
// search), so this pays only when many passes follow at negligible motion.
enum class Reuse { kNothing, kHints, kMargins };

struct PassConfig {
  IcpMethod method = IcpMethod::kPointToPlane;  // kGicp: metrics only
  RobustKernel kernel = RobustKernel::kNone;
  double kernel_scale = 1;
  bool equations = true;  // false: metrics only
  // What a pass reuses from the previous one (see Pass).
  Reuse reuse = Reuse::kNothing;
  // A bound on how far any source point moved since the previous pass.
  double motion = std::numeric_limits<double>::infinity();
  int threads = 1;
};

// Correspondences of the source moved by (r, t) and, when asked, the normal
// equations. corr[i] (nearest target index within the distance, or -1) is
// read and written; dist[i] receives the squared distance (or -1).
//
// margin[i] (optional, starts at 0) lets kMargins passes skip searches,
// exactly: it is a proven bound on how far point i may move before its
// answer can change. With corr[i] >= 0 it is half the gap between the
// nearest and the second nearest target distance (the nearest cannot change
// while the point moves less); with corr[i] < 0 it is how far beyond the
// correspondence distance the nearest target point lies. Each pass spends
// config.motion (a bound on every point's displacement since the previous
// pass) of it; when it runs out the point is searched again, for its two
// nearest points within twice the distance, which renews it. Other passes
// reset it to 0.
Accumulator Pass(const Level& level, const Eigen::Matrix3d& r, const Eigen::Vector3d& t,
                 const PassConfig& config, std::vector<int32_t>* corr, std::vector<double>* dist,
                 std::vector<double>* margin = nullptr) {
  const size_t n = static_cast<size_t>(level.source->cols());
  const size_t blocks = (n + kBlock - 1) / kBlock;
  std::vector<Accumulator> acc(blocks);
  const double max_d2 = level.max_distance * level.max_distance;
  const double max_d = level.max_distance;
  const double eps = level.eps;
  const Eigen::Vector3d c = level.centre;
  const double inv_scale = 1 / level.scale;
  const bool plane = config.method == IcpMethod::kPointToPlane;
  const bool point = config.method == IcpMethod::kPointToPoint;
  const bool margins = config.reuse == Reuse::kMargins && margin != nullptr;
  const bool hints = config.reuse != Reuse::kNothing;
  const Eigen::Matrix3Xd& src = *level.source;
  const Eigen::Matrix3Xd& tgt = *level.target;
  struct Scratch {
    std::vector<int> idx;
    std::vector<double> d2;
  };
  std::vector<Scratch> scratch(static_cast<size_t>(std::max(1, config.threads)));
  Status ignored = ParallelFor(blocks, config.threads, [&](size_t b, int worker) {
    // Accumulated on the stack, stored once: blocks of different workers
    // would otherwise share cache lines at their boundaries.
    Accumulator a;
    Scratch& sc = scratch[static_cast<size_t>(worker)];
    const size_t end = std::min(n, (b + 1) * kBlock);
    for (size_t i = b * kBlock; i < end; ++i) {
      const int32_t prev = (*corr)[i];
      if (margins && prev < 0 && (*margin)[i] > config.motion) {
        (*margin)[i] -= config.motion;  // still provably beyond the distance
        if (dist != nullptr) (*dist)[i] = -1;
        continue;
      }
      const Eigen::Vector3d p = r * src.col(static_cast<Eigen::Index>(i)) + t;
      double d2 = 0;
      int j = -1;
      if (margins && (*margin)[i] > config.motion) {
        // Still provably the nearest.
        (*margin)[i] -= config.motion;
        j = prev;
        d2 = (p - tgt.col(j)).squaredNorm();
        if (d2 > max_d2) {
          (*margin)[i] = std::sqrt(d2) * (1 - 1e-12) - max_d - eps;
          j = -1;
        }
      } else if (margins) {
        // Renew the margin: the two nearest within twice the distance.
        level.tree.KnnFrom(p, prev, 2, &sc.idx, &sc.d2, 4 * max_d2);
        if (sc.idx.empty()) {
          (*margin)[i] = max_d * (1 - 1e-12) - eps;
        } else if (sc.d2[0] > max_d2) {
          (*margin)[i] = std::sqrt(sc.d2[0]) * (1 - 1e-12) - max_d - eps;
        } else {
          j = sc.idx[0];
          d2 = sc.d2[0];
          const double second = sc.idx.size() > 1 ? std::sqrt(sc.d2[1]) : 2 * max_d;
          (*margin)[i] = 0.5 * (second - std::sqrt(d2)) * (1 - 1e-9) - eps;
        }
      } else {
        if (hints && prev >= 0) {
          // The previous correspondence, moved, bounds the search, which
          // starts at its leaf.
          const double pd = (p - tgt.col(prev)).squaredNorm() * (1 + 1e-12);
          j = level.tree.NearestFrom(p, prev, std::min(pd, max_d2), &d2);
        } else {
          j = level.tree.Nearest(p, max_d2, &d2);
        }
        if (margin != nullptr) (*margin)[i] = 0;  // nothing proven
      }
      (*corr)[i] = j;
      if (dist != nullptr) (*dist)[i] = j < 0 ? -1.0 : d2;
      if (j < 0) continue;
      ++a.count;
      a.sum_d2 += d2;
      if (!config.equations) continue;
      const Eigen::Vector3d q = tgt.col(j);
      if (plane) {
        const Eigen::Vector3d nrm = level.normals->col(j).cast<double>();
        if (!std::isfinite(nrm.x())) continue;
        const double res = (p - q).dot(nrm);
        const double w = KernelWeight(config.kernel, res, config.kernel_scale);
        if (w == 0) continue;
        Vector6d row;
        row.head<3>() = (p - c).cross(nrm) * inv_scale;
        row.tail<3>() = nrm;
        for (int x = 0; x < 6; ++x) {
          const double wx = w * row(x);
          for (int y = x; y < 6; ++y) a.ata(x, y) += wx * row(y);
          a.atb(x) += wx * res;
        }
        ++a.used;
      } else if (point) {
        const double w = KernelWeight(config.kernel, std::sqrt(d2), config.kernel_scale);
        if (w == 0) continue;
        const Eigen::Vector3d pc = p - c, qc = q - c;
        a.sw += w;
        a.sp += w * pc;
        a.sq += w * qc;
        a.spq.noalias() += (w * pc) * qc.transpose();
        ++a.used;
      }
    }
    acc[b] = a;
    return Status::Ok();
  });
  (void)ignored;  // the body never fails
  Accumulator total;
  for (const Accumulator& a : acc) total.Add(a);
  return total;
}

// The update (dr, dt) to apply on the left of the current pose; false when
// the equations are degenerate.
bool SolvePointToPlane(const Level& level, const Accumulator& a, Eigen::Matrix3d* dr,
                       Eigen::Vector3d* dt) {
  const Matrix6d full = a.ata.selfadjointView<Eigen::Upper>();
  const Eigen::SelfAdjointEigenSolver<Matrix6d> eig(full);
  if (eig.info() != Eigen::Success) return false;
  const Vector6d lambda = eig.eigenvalues();
  const double top = lambda.maxCoeff();
  if (!(top > 0)) return false;
  // Pseudo-inverse: directions the correspondences do not constrain (a
  // plane's in-plane motion) are left alone instead of amplified.
  Vector6d x = Vector6d::Zero();
  const Vector6d rhs = eig.eigenvectors().transpose() * (-a.atb);
  for (int k = 0; k < 6; ++k) {
    if (lambda(k) > 1e-10 * top) x += eig.eigenvectors().col(k) * (rhs(k) / lambda(k));
  }
  if (!x.allFinite()) return false;
  const Eigen::Vector3d omega = x.head<3>() / level.scale;
  const double angle = omega.norm();
  *dr = angle > 0 ? Eigen::AngleAxisd(angle, omega / angle).toRotationMatrix()
                  : Eigen::Matrix3d::Identity();
  *dt = level.centre + x.tail<3>() - *dr * level.centre;
  return true;
}

bool SolvePointToPoint(const Level& level, const Accumulator& a, Eigen::Matrix3d* dr,
                       Eigen::Vector3d* dt) {
  if (!(a.sw > 0)) return false;
  const Eigen::Vector3d mp = a.sp / a.sw, mq = a.sq / a.sw;
  // Cross-covariance sum w (p - mp)(q - mq)^T.
  const Eigen::Matrix3d h = a.spq - a.sw * mp * mq.transpose();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d u = svd.matrixU(), v = svd.matrixV();
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  if ((v * u.transpose()).determinant() < 0) d(2, 2) = -1;
  *dr = v * d * u.transpose();
  // p' - c = dr ((p - c) - mp) + mq.
  *dt = level.centre + mq - *dr * (level.centre + mp);
  return dr->allFinite() && dt->allFinite();
}

Status CheckCloud(const PointSet& cloud, const char* which, size_t* finite) {
  PERCEPT_RETURN_IF_ERROR(cloud.Check().WithContext(std::string("ICP ") + which));
  if (cloud.empty()) {
    return InvalidArgument(std::string("ICP: the ") + which + " cloud is empty");
  }
  if (!cloud.origin.allFinite()) {
    return InvalidArgument(std::string("ICP: the ") + which + " cloud's origin is not finite");
  }
  size_t n = 0;
  for (Eigen::Index i = 0; i < cloud.positions.cols(); ++i) n += FiniteColumn(cloud.positions, i);
  if (n < 3) {
    return InvalidArgument(std::string("ICP: the ") + which + " cloud has " + std::to_string(n) +
                           " finite point" + (n == 1 ? "" : "s") + " (of " +
                           std::to_string(cloud.size()) + "); at least 3 are needed");
  }
  *finite = n;
  return Status::Ok();
}

// Centre and RMS radius of the finite target, for a well-conditioned solve.
void SetCentre(Level* level) {
  const Eigen::Matrix3Xd& t = *level->target;
  const Eigen::Index n = t.cols();
  level->centre = t.rowwise().mean();
  double s = 0;
  for (Eigen::Index i = 0; i < n; ++i) s += (t.col(i) - level->centre).squaredNorm();
  level->scale = std::sqrt(s / static_cast<double>(std::max<Eigen::Index>(1, n)));
  if (!(level->scale > 0)) level->scale = 1;
  // Distances between points of coordinate magnitude m carry rounding errors
  // of a few ulp(m); margins keep a generous allowance for it.
  const double magnitude = n > 0 ? t.cwiseAbs().maxCoeff() : 0.0;
  level->eps = 64 * std::numeric_limits<double>::epsilon() * (magnitude + level->scale);
}

// Builds one level: voxel 0 keeps full resolution (views, no copies).
// `target_normals` is null when the target has none.
StatusOr<std::unique_ptr<Level>> MakeLevel(const Eigen::Matrix3Xd& source,
                                           const Eigen::Matrix3Xd& target,
                                           const Eigen::Matrix3Xf* target_normals,
                                           bool need_normals, double voxel, double max_distance,
                                           const IcpOptions& options) {
  auto level = std::make_unique<Level>();
  level->max_distance = max_distance;
  if (voxel > 0) {
    PointSet s;
    s.positions = source;
    PERCEPT_ASSIGN_OR_RETURN(PointSet sd, VoxelDownsample(s, voxel));
    level->source_storage = std::move(sd.positions);
    PointSet t;
    t.positions = target;
    if (need_normals && target_normals != nullptr) t.normals = *target_normals;
    PERCEPT_ASSIGN_OR_RETURN(PointSet td, VoxelDownsample(t, voxel));
    level->target_storage = std::move(td.positions);
    level->normals_storage = std::move(td.normals);
    level->source = &level->source_storage;
    level->target = &level->target_storage;
    if (need_normals && target_normals != nullptr) level->normals = &level->normals_storage;
  } else {
    level->source = &source;
    level->target = &target;
    if (need_normals) level->normals = target_normals;
  }
  if (need_normals && level->normals == nullptr) {
    const Eigen::Index m = level->target->cols();
    if (m < 3) {
      return FailedPrecondition(
          "point-to-plane ICP needs target normals: the target has none, and they cannot be "
          "estimated from " +
          std::to_string(m) + " point" + (m == 1 ? "" : "s") + " (at least 3 are needed)");
    }
    PointSet t;
    t.positions = *level->target;
    NormalOptions no;
    no.k = options.normal_neighbors;
    no.threads = options.threads;
    PERCEPT_RETURN_IF_ERROR(EstimateNormals(&t, no));
    level->normals_storage = std::move(t.normals);
    level->normals = &level->normals_storage;
  }
  if (need_normals) {
    const Eigen::Matrix3Xf& normals = *level->normals;
    Eigen::Index valid = 0;
    for (Eigen::Index i = 0; i < normals.cols(); ++i) valid += normals.col(i).allFinite();
    if (valid < static_cast<Eigen::Index>(kMinPointToPlane)) {
      return FailedPrecondition(
          "point-to-plane ICP needs target normals, but only " + std::to_string(valid) + " of " +
          std::to_string(normals.cols()) +
          " target points have one (collinear or duplicated points?); use point_to_point");
    }
  }
  level->tree = KdTree(*level->target, 12, options.threads);
  SetCentre(level.get());
  return level;
}

struct Metrics {
  double fitness = 0, rmse = 0, median = 0;
  size_t count = 0;
};

Metrics MetricsOf(const Accumulator& a, size_t n_source, const std::vector<double>* dist) {
  Metrics m;
  m.count = a.count;
  m.fitness = n_source > 0 ? static_cast<double>(a.count) / static_cast<double>(n_source) : 0;
  m.rmse = a.count > 0 ? std::sqrt(a.sum_d2 / static_cast<double>(a.count)) : 0;
  if (dist != nullptr && a.count > 0) {
    std::vector<double> d;
    d.reserve(a.count);
    for (double x : *dist) {
      if (x >= 0) d.push_back(x);
    }
    const size_t mid = d.size() / 2;
    std::nth_element(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(mid), d.end());
    double med = d[mid];
    if (d.size() % 2 == 0) {
      med =
          0.5 * (med + *std::max_element(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(mid)));
    }
    m.median = std::sqrt(med);
  }
  return m;
}

void FillMetrics(const Metrics& m, double min_fitness, double max_distance, size_t n_source,
                 RegistrationResult* result) {
  result->fitness = m.fitness;
  result->inlier_rmse = m.rmse;
  result->correspondences = m.count;
  result->median_nn_distance = m.median;
  result->success = m.fitness >= min_fitness && m.count > 0;
  if (!result->success) {
    result->failure = "fitness " + FormatNumber(m.fitness) + " < min_fitness " + FormatNumber(min_fitness) + " (" +
                      std::to_string(m.count) + " of " + std::to_string(n_source) +
                      " source points have a target point within " + FormatNumber(max_distance) + " m)";
  } else {
    result->failure.clear();
  }
}

// Full-resolution metrics of the local pose (r, t).
Metrics Evaluate(const Level& level, const Eigen::Matrix3d& r, const Eigen::Vector3d& t,
                 int threads) {
  const size_t n = static_cast<size_t>(level.source->cols());
  std::vector<int32_t> corr(n, -1);
  std::vector<double> dist(n, -1);
  PassConfig config;
  config.equations = false;
  config.threads = threads;
  const Accumulator a = Pass(level, r, t, config, &corr, &dist);
  return MetricsOf(a, n, &dist);
}

bool IsCancelled(const IcpOptions& options) { return options.cancelled && options.cancelled(); }

// Keeps R a rotation after many compositions.
Eigen::Matrix3d Orthonormalised(const Eigen::Matrix3d& r) {
  return Eigen::Quaterniond(r).normalized().toRotationMatrix();
}

}  // namespace

RegistrationResult EvaluateRegistration(const PointSet& source, const PointSet& target,
                                        const Eigen::Matrix4d& transformation,
                                        double max_correspondence_distance, double min_fitness) {
  const auto start = std::chrono::steady_clock::now();
  RegistrationResult result;
  result.transformation = transformation;
  result.method = "evaluate";
  if (source.empty() || target.empty() || !transformation.allFinite() ||
      !(max_correspondence_distance > 0)) {
    result.failure =
        source.empty()   ? "the source cloud is empty"
        : target.empty() ? "the target cloud is empty"
        : !transformation.allFinite()
            ? "the transformation is not finite"
            : "max_correspondence_distance must be > 0, got " + FormatNumber(max_correspondence_distance);
    result.time_s = SecondsSince(start);
    return result;
  }
  const WorkPositions src(source, target.origin);
  const WorkPositions tgt(target, target.origin);
  Level level;
  level.source = src.m;
  level.target = tgt.m;
  level.tree = KdTree(*level.target);
  level.max_distance = max_correspondence_distance;
  const Eigen::Matrix4d local = WorldToLocal(transformation, target.origin);
  const Metrics m = Evaluate(level, local.topLeftCorner<3, 3>(), local.topRightCorner<3, 1>(), 0);
  FillMetrics(m, min_fitness, max_correspondence_distance,
              static_cast<size_t>(level.source->cols()), &result);
  result.time_s = SecondsSince(start);
  return result;
}

StatusOr<RegistrationResult> Icp(const PointSet& source, const PointSet& target,
                                 const Eigen::Matrix4d& init, const IcpOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  PERCEPT_RETURN_IF_ERROR(options.Check());
  size_t n_source = 0, n_target = 0;
  PERCEPT_RETURN_IF_ERROR(CheckCloud(source, "source", &n_source));
  PERCEPT_RETURN_IF_ERROR(CheckCloud(target, "target", &n_target));
  if (!init.allFinite()) return InvalidArgument("ICP: the initial transform is not finite");
  if ((init.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-9) {
    return InvalidArgument("ICP: the initial transform's last row must be 0 0 0 1");
  }
  const Eigen::Matrix3d r0 = init.topLeftCorner<3, 3>();
  if ((r0.transpose() * r0 - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-4 ||
      r0.determinant() < 0) {
    return InvalidArgument(
        "ICP: the initial transform is not rigid (its 3x3 part is not a rotation)");
  }
  const bool plane = options.method == IcpMethod::kPointToPlane;
  if (IsCancelled(options)) return Cancelled("ICP: cancelled");

  // The work frame is the target's local frame.
  const Eigen::Vector3d frame = target.origin;
  const WorkPositions src(source, frame);
  const WorkPositions tgt(target, frame);
  const Eigen::Matrix3Xf* tgt_normals = nullptr;
  Eigen::Matrix3Xf kept_normals;
  if (plane && target.HasNormals()) {
    tgt_normals = &target.normals;
    if (tgt.copied) {
      kept_normals.resize(3, static_cast<Eigen::Index>(tgt.kept.size()));
      for (size_t i = 0; i < tgt.kept.size(); ++i) {
        kept_normals.col(static_cast<Eigen::Index>(i)) = target.normals.col(tgt.kept[i]);
      }
      tgt_normals = &kept_normals;
    }
  }
  Eigen::Matrix4d local = WorldToLocal(init, frame);
  Eigen::Matrix3d r = Orthonormalised(local.topLeftCorner<3, 3>());
  Eigen::Vector3d t = local.topRightCorner<3, 1>();

  RegistrationResult result;
  result.method = IcpMethodName(options.method);
  const std::vector<double> levels =
      options.voxel_levels.empty() ? std::vector<double>{0.0} : options.voxel_levels;
  const double scale =
      options.kernel_scale > 0 ? options.kernel_scale : options.max_correspondence_distance / 3;
  bool all_converged = true;
  std::unique_ptr<Level> full;  // the full-resolution level, when one was run
  Metrics last;
  bool last_is_full = false;
  for (const double voxel : levels) {
    const double max_distance = voxel > 0 ? std::max(options.max_correspondence_distance, 2 * voxel)
                                          : options.max_correspondence_distance;
    PERCEPT_ASSIGN_OR_RETURN(
        std::unique_ptr<Level> level,
        MakeLevel(*src.m, *tgt.m, tgt_normals, plane, voxel, max_distance, options));
    const size_t n = static_cast<size_t>(level->source->cols());
    const int threads = ResolveThreads(options.threads, (n + kBlock - 1) / kBlock);
    if (IsCancelled(options)) return Cancelled("ICP: cancelled");
    bool converged = false;
    if (options.method == IcpMethod::kGicp) {
      IcpOptions gicp_options = options;
      gicp_options.max_correspondence_distance = max_distance;
      Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
      pose.topLeftCorner<3, 3>() = r;
      pose.topRightCorner<3, 1>() = t;
      PERCEPT_ASSIGN_OR_RETURN(
          internal::GicpOutcome g,
          internal::GicpPcl(*level->source, *level->target, pose, gicp_options));
      r = Orthonormalised(g.transformation.topLeftCorner<3, 3>());
      t = g.transformation.topRightCorner<3, 1>();
      result.iterations += g.iterations;
      converged = g.converged;
    } else {
      std::vector<int32_t> corr(n, -1);
      PassConfig config;
      config.method = options.method;
      config.kernel = options.kernel;
      config.kernel_scale = scale;
      config.threads = threads;
      const size_t min_used = plane ? kMinPointToPlane : kMinPointToPoint;
      const Eigen::Vector3d box_lo = level->source->rowwise().minCoeff();
      const Eigen::Vector3d box_hi = level->source->rowwise().maxCoeff();
      std::vector<double> margin(n, 0.0);
      Accumulator a = Pass(*level, r, t, config, &corr, nullptr, &margin);
      Metrics m = MetricsOf(a, n, nullptr);
      for (int it = 0; it < options.max_iterations; ++it) {
        if (IsCancelled(options)) return Cancelled("ICP: cancelled");
        if (a.used < min_used) break;
        Eigen::Matrix3d dr;
        Eigen::Vector3d dt;
        const bool ok =
            plane ? SolvePointToPlane(*level, a, &dr, &dt) : SolvePointToPoint(*level, a, &dr, &dt);
        if (!ok) break;
        // How far the update moves the source (its box corners bound it),
        // against the typical residual, decides what the next pass reuses.
        double motion = 0;
        for (int c = 0; c < 8; ++c) {
          const Eigen::Vector3d x((c & 1) ? box_hi.x() : box_lo.x(),
                                  (c & 2) ? box_hi.y() : box_lo.y(),
                                  (c & 4) ? box_hi.z() : box_lo.z());
          const Eigen::Vector3d y = r * x + t;
          motion = std::max(motion, (dr * y + dt - y).norm());
        }
        config.reuse = motion < kMarginMotion * m.rmse ? Reuse::kMargins
                       : motion < kHintMotion * m.rmse ? Reuse::kHints
                                                       : Reuse::kNothing;
        config.motion = motion * (1 + 1e-9);
        r = Orthonormalised(dr * r);
        t = dr * t + dt;
        ++result.iterations;
        a = Pass(*level, r, t, config, &corr, nullptr, &margin);
        const Metrics prev = m;
        m = MetricsOf(a, n, nullptr);
        if (std::abs(m.fitness - prev.fitness) < options.relative_fitness &&
            std::abs(m.rmse - prev.rmse) < options.relative_rmse) {
          converged = true;
          break;
        }
      }
      if (voxel == 0) {
        // The last pass's distances, for the median.
        std::vector<double> dist(n, -1);
        for (size_t i = 0; i < n; ++i) {
          if (corr[i] < 0) continue;
          const Eigen::Vector3d p = r * level->source->col(static_cast<Eigen::Index>(i)) + t;
          dist[i] = (p - level->target->col(corr[i])).squaredNorm();
        }
        last = MetricsOf(a, n, &dist);
        last_is_full = true;
      }
    }
    all_converged = all_converged && converged;
    if (voxel == 0) full = std::move(level);
  }
  // Metrics at full resolution with the caller's distance.
  if (!last_is_full) {
    if (full == nullptr) {
      full = std::make_unique<Level>();
      full->source = src.m;
      full->target = tgt.m;
      full->tree = KdTree(*tgt.m);
    }
    full->max_distance = options.max_correspondence_distance;
    last = Evaluate(*full, r, t, ResolveThreads(options.threads, (n_source + kBlock - 1) / kBlock));
  }
  local.setIdentity();
  local.topLeftCorner<3, 3>() = r;
  local.topRightCorner<3, 1>() = t;
  result.transformation = LocalToWorld(local, frame);
  result.converged = all_converged;
  FillMetrics(last, options.min_fitness, options.max_correspondence_distance, n_source, &result);
  result.time_s = SecondsSince(start);
  return result;
}

}  // namespace percept::cloud
