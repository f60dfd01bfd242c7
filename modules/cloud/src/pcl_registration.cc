// Global registration (FPFH features + RANSAC with edge-length prerejection)
// and PCL's GICP. This is the only translation unit of percept_cloud that
// includes PCL's feature and registration headers (each such unit costs about
// 20 s and 1 GB to compile).
//
// Global registration, step by step (all in the target's local frame):
//   1. voxel-downsample both clouds (VoxelDownsample, anchored at the target
//      origin so both share one grid);
//   2. normals within normal_radius (PCL NormalEstimationOMP). Their side
//      matters to FPFH: when a cloud has normals of its own (e.g. estimated
//      towards its scanner), the estimated ones are flipped to agree with
//      them; otherwise they face the world origin, PCL's and EstimateNormals'
//      default, which is the sensor for scans stored in their sensor frame.
//      (Facing each cloud's centroid, a rigid-invariant rule, was measured
//      and rejected: on the 3DMatch pair it left 9 right matches of 336
//      instead of 89 of 514.);
//   3. FPFH within feature_radius (PCL FPFHEstimationOMP); points whose normal
//      or histogram is not finite are dropped;
//   4. correspondences: mutual nearest neighbours in FPFH space (exact k-d
//      tree), topped up with one-way matches that pass a ratio test when the
//      mutual set is small;
//   5. our RANSAC engine (geometry/ransac.h) over the correspondences: a
//      3-point rigid fit; samples whose edge lengths disagree (ratio below
//      edge_similarity) or whose own points do not fit are rejected before
//      scoring; MSAC scoring at max_correspondence_distance; local
//      optimisation by refitting on the inliers; adaptive stopping at
//      `confidence`;
//   6. a polish by point-to-plane ICP (ours) on the downsampled clouds at
//      max_correspondence_distance, kept unless it costs over a tenth of the
//      fitness: RANSAC's fit on voxel-level correspondences is good to a few
//      degrees, the polish brings it to what the downsampled clouds allow.
//
// Why our RANSAC and not PCL's SampleConsensusPrerejective: on the same
// features (2 cores, 100000 iterations, similarity 0.9), PCL took 7-10 s on
// the 3DMatch redkitchen pair (voxel 5 cm) and 10-78 s on bunny scan pairs
// (voxel 4 mm), ours 0.4 s and 0.2 s: PCL scores every surviving hypothesis
// by nearest neighbours over the whole cloud and never stops early. Before
// any polish PCL was the more accurate (kitchen 1.3-2.6 vs 0.9-5 degrees,
// bunny 0.5-2.3 vs 0.4-4.9 degrees); with step 6 ours reaches the
// downsampled clouds' ICP optimum (kitchen 1.2-1.5 degrees from 3DMatch's
// ground truth, which the ICP optimum itself is 1.48 degrees from; bunny
// 0.11-0.27 degrees) at a cost of a few milliseconds.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <functional>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SVD>
#include <pcl/features/fpfh_omp.h>
#include <pcl/features/normal_3d_omp.h>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/gicp.h>

#include "pcl_registration.h"
#include "percept/cloud/filter.h"
#include "percept/cloud/registration.h"
#include "percept/core/point_set.h"
#include "percept/core/status.h"
#include "percept/geometry/ransac.h"
#include "percept/core/strings.h"

namespace percept::cloud {
namespace {

using CloudXyz = pcl::PointCloud<pcl::PointXYZ>;
using CloudNormal = pcl::PointCloud<pcl::Normal>;
using CloudFpfh = pcl::PointCloud<pcl::FPFHSignature33>;

double Seconds(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

bool IsCancelled(const std::function<bool()>& cancelled) {
  return cancelled && cancelled();
}

CloudXyz::Ptr ToPcl(const Eigen::Matrix3Xd& points) {
  CloudXyz::Ptr cloud(new CloudXyz);
  cloud->resize(static_cast<size_t>(points.cols()));
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    (*cloud)[static_cast<size_t>(i)].getVector3fMap() = points.col(i).cast<float>();
  }
  cloud->width = static_cast<uint32_t>(points.cols());
  cloud->height = 1;
  cloud->is_dense = true;
  return cloud;
}

// T_world = Tr(o) * T_local * Tr(-o): a transform found in coordinates
// relative to `origin`, expressed in world coordinates.
Eigen::Matrix4d LocalToWorld(const Eigen::Matrix4d& local, const Eigen::Vector3d& origin) {
  Eigen::Matrix4d world = local;
  world.topRightCorner<3, 1>() =
      local.topRightCorner<3, 1>() + origin - local.topLeftCorner<3, 3>() * origin;
  return world;
}

// Least-squares rigid fit dst ≈ R src + t over the columns `idx` (Kabsch).
// False when the points are (nearly) collinear.
bool FitRigid(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst,
              const std::vector<size_t>& idx, Eigen::Matrix4d* out) {
  if (idx.size() < 3) return false;
  Eigen::Vector3d cs = Eigen::Vector3d::Zero(), cd = Eigen::Vector3d::Zero();
  for (size_t i : idx) {
    cs += src.col(static_cast<Eigen::Index>(i));
    cd += dst.col(static_cast<Eigen::Index>(i));
  }
  cs /= static_cast<double>(idx.size());
  cd /= static_cast<double>(idx.size());
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
  for (size_t i : idx) {
    h += (src.col(static_cast<Eigen::Index>(i)) - cs) *
         (dst.col(static_cast<Eigen::Index>(i)) - cd).transpose();
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d s = svd.singularValues();
  if (!(s(0) > 0) || s(1) < 1e-9 * s(0)) return false;  // collinear
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0) d(2, 2) = -1;
  const Eigen::Matrix3d r = svd.matrixV() * d * svd.matrixU().transpose();
  out->setIdentity();
  out->topLeftCorner<3, 3>() = r;
  out->topRightCorner<3, 1>() = cd - r * cs;
  return true;
}

// A downsampled cloud in the common local frame: the points that have a
// valid normal and FPFH histogram, with both, and every downsampled point.
struct FeatureCloud {
  Eigen::Matrix3Xd points;   // the points with a feature
  Eigen::Matrix3Xf normals;  // their normals
  CloudFpfh::Ptr features;
  Eigen::Matrix3Xd all_points;  // every downsampled point
};

StatusOr<FeatureCloud> ComputeFeatures(const PointSet& input, const Eigen::Vector3d& frame_origin,
                                       double voxel, double normal_radius, double feature_radius,
                                       int threads, const char* which) {
  PointSet shifted;
  shifted.positions = input.positions;
  if (input.HasNormals()) shifted.normals = input.normals;
  shifted.origin = input.origin;
  shifted.ShiftOrigin(frame_origin);
  PERCEPT_ASSIGN_OR_RETURN(PointSet down, VoxelDownsample(RemoveNonFinite(shifted), voxel));
  FeatureCloud out;
  constexpr size_t kMinPoints = 10;
  if (down.size() < kMinPoints) {
    return FailedPrecondition(std::string("GlobalRegistration: the ") + which + " cloud has " +
                              std::to_string(input.size()) + " points and " +
                              std::to_string(down.size()) + " after voxel downsampling at " +
                              FormatNumber(voxel) + " m; FPFH features need at least " +
                              std::to_string(kMinPoints) + " (use a smaller voxel)");
  }

  // Normals and FPFH do not change under translation: they are computed in
  // float relative to the centroid, which keeps float precision whatever the
  // distance between the two clouds' origins.
  const Eigen::Vector3d centroid = down.positions.rowwise().mean();
  const CloudXyz::Ptr cloud = ToPcl(down.positions.colwise() - centroid);
  const unsigned num_threads = static_cast<unsigned>(std::max(0, threads));

  CloudNormal::Ptr normals(new CloudNormal);
  {
    pcl::NormalEstimationOMP<pcl::PointXYZ, pcl::Normal> ne(num_threads);
    ne.setInputCloud(cloud);
    ne.setRadiusSearch(normal_radius);
    // Towards the world origin (the sensor of a scan in its own frame).
    const Eigen::Vector3f viewpoint = (-frame_origin - centroid).cast<float>();
    ne.setViewPoint(viewpoint.x(), viewpoint.y(), viewpoint.z());
    ne.compute(*normals);
  }
  if (down.HasNormals()) {
    // The cloud's own normals (averaged per voxel) decide the side instead.
    for (size_t i = 0; i < normals->size(); ++i) {
      pcl::Normal& n = (*normals)[i];
      const Eigen::Vector3f given = down.normals.col(static_cast<Eigen::Index>(i));
      if (given.allFinite() && n.getNormalVector3fMap().dot(given) < 0) {
        n.getNormalVector3fMap() *= -1.0f;
      }
    }
  }
  CloudFpfh::Ptr fpfh(new CloudFpfh);
  {
    pcl::FPFHEstimationOMP<pcl::PointXYZ, pcl::Normal, pcl::FPFHSignature33> fe(num_threads);
    fe.setInputCloud(cloud);
    fe.setInputNormals(normals);
    fe.setRadiusSearch(feature_radius);
    fe.compute(*fpfh);
  }

  // Keep points with a finite normal and a finite, non-empty histogram.
  std::vector<Eigen::Index> keep;
  keep.reserve(cloud->size());
  for (size_t i = 0; i < cloud->size(); ++i) {
    const pcl::Normal& n = (*normals)[i];
    if (!std::isfinite(n.normal_x) || !std::isfinite(n.normal_y) || !std::isfinite(n.normal_z)) {
      continue;
    }
    const float* h = (*fpfh)[i].histogram;
    bool finite = true;
    float sum = 0;
    for (int b = 0; b < pcl::FPFHSignature33::descriptorSize(); ++b) {
      finite = finite && std::isfinite(h[b]);
      sum += h[b];
    }
    if (finite && sum > 0) keep.push_back(static_cast<Eigen::Index>(i));
  }
  if (keep.size() < 3) {
    return FailedPrecondition(
        std::string("GlobalRegistration: only ") + std::to_string(keep.size()) + " of " +
        std::to_string(down.size()) + " " + which +
        " points have valid FPFH features (a normal needs 3 neighbours within normal_radius " +
        FormatNumber(normal_radius) + " m); the cloud is too small or too sparse for voxel " +
        FormatNumber(voxel) + " m");
  }
  out.points.resize(3, static_cast<Eigen::Index>(keep.size()));
  out.normals.resize(3, static_cast<Eigen::Index>(keep.size()));
  out.features.reset(new CloudFpfh);
  out.features->resize(keep.size());
  for (size_t j = 0; j < keep.size(); ++j) {
    out.points.col(static_cast<Eigen::Index>(j)) = down.positions.col(keep[j]);
    out.normals.col(static_cast<Eigen::Index>(j)) =
        (*normals)[static_cast<size_t>(keep[j])].getNormalVector3fMap();
    (*out.features)[j] = (*fpfh)[static_cast<size_t>(keep[j])];
  }
  out.features->width = static_cast<uint32_t>(keep.size());
  out.features->height = 1;
  out.all_points = std::move(down.positions);
  return out;
}

// Putative correspondences (source index, target index) in FPFH space:
// mutual nearest neighbours; when fewer than kMinMutual of them exist, the
// one-way matches passing Lowe's ratio test are added.
std::vector<std::pair<int, int>> MatchFeatures(const CloudFpfh::Ptr& source,
                                               const CloudFpfh::Ptr& target) {
  pcl::KdTreeFLANN<pcl::FPFHSignature33> target_tree, source_tree;
  target_tree.setInputCloud(target);
  source_tree.setInputCloud(source);
  const int ns = static_cast<int>(source->size());
  const int nt = static_cast<int>(target->size());
  std::vector<int> s_to_t(static_cast<size_t>(ns), -1), t_to_s(static_cast<size_t>(nt), -1);
  std::vector<float> ratio(static_cast<size_t>(ns), 1.0f);
  pcl::Indices idx;
  std::vector<float> d2;
  const int k = std::min(2, nt);
  for (int i = 0; i < ns; ++i) {
    if (target_tree.nearestKSearch(*source, i, k, idx, d2) < 1) continue;
    s_to_t[static_cast<size_t>(i)] = idx[0];
    if (idx.size() > 1 && d2[1] > 0) ratio[static_cast<size_t>(i)] = std::sqrt(d2[0] / d2[1]);
  }
  for (int j = 0; j < nt; ++j) {
    if (source_tree.nearestKSearch(*target, j, 1, idx, d2) < 1) continue;
    t_to_s[static_cast<size_t>(j)] = idx[0];
  }
  std::vector<std::pair<int, int>> matches;
  std::vector<bool> mutual(static_cast<size_t>(ns), false);
  for (int i = 0; i < ns; ++i) {
    const int j = s_to_t[static_cast<size_t>(i)];
    if (j >= 0 && t_to_s[static_cast<size_t>(j)] == i) {
      matches.emplace_back(i, j);
      mutual[static_cast<size_t>(i)] = true;
    }
  }
  constexpr size_t kMinMutual = 100;
  constexpr float kRatio = 0.9f;
  if (matches.size() < kMinMutual) {
    for (int i = 0; i < ns; ++i) {
      const int j = s_to_t[static_cast<size_t>(i)];
      if (j >= 0 && !mutual[static_cast<size_t>(i)] && ratio[static_cast<size_t>(i)] < kRatio) {
        matches.emplace_back(i, j);
      }
    }
  }
  return matches;
}

// RANSAC estimator over putative correspondences src.col(i) <-> dst.col(i):
// a rigid 3-point fit with edge-length and sample-fit prerejection.
class CorrespondenceRigidEstimator {
 public:
  using Model = Eigen::Matrix4d;
  static constexpr int kMinSampleSize = 3;

  CorrespondenceRigidEstimator(Eigen::Matrix3Xd src, Eigen::Matrix3Xd dst, double edge_similarity,
                               double max_distance, std::function<bool()> cancelled)
      : src_(std::move(src)),
        dst_(std::move(dst)),
        edge_similarity_(edge_similarity),
        max_distance_sq_(max_distance * max_distance),
        cancelled_(std::move(cancelled)) {}

  size_t NumData() const { return static_cast<size_t>(src_.cols()); }

  std::vector<Model> Estimate(const std::vector<size_t>& sample) const {
    if (was_cancelled_) return {};
    if (cancelled_ && (++calls_ & 255u) == 0 && cancelled_()) {
      was_cancelled_ = true;
      return {};
    }
    // Edge-length prerejection: a rigid motion keeps every distance.
    for (int a = 0; a < 3; ++a) {
      for (int b = a + 1; b < 3; ++b) {
        const auto ia = static_cast<Eigen::Index>(sample[static_cast<size_t>(a)]);
        const auto ib = static_cast<Eigen::Index>(sample[static_cast<size_t>(b)]);
        const double ds = (src_.col(ia) - src_.col(ib)).norm();
        const double dd = (dst_.col(ia) - dst_.col(ib)).norm();
        const double longer = std::max(ds, dd);
        if (!(longer > 0) || std::min(ds, dd) < edge_similarity_ * longer) return {};
      }
    }
    Model model;
    if (!FitRigid(src_, dst_, sample, &model)) return {};
    // The sample itself must fit.
    for (size_t i : sample) {
      const auto c = static_cast<Eigen::Index>(i);
      const Eigen::Vector3d p = model.topLeftCorner<3, 3>() * src_.col(c) +
                                model.topRightCorner<3, 1>();
      if ((p - dst_.col(c)).squaredNorm() > max_distance_sq_) return {};
    }
    return {model};
  }

  void SquaredResiduals(const Model& model, std::vector<double>* out) const {
    out->resize(NumData());
    const Eigen::Matrix3d r = model.topLeftCorner<3, 3>();
    const Eigen::Vector3d t = model.topRightCorner<3, 1>();
    for (Eigen::Index i = 0; i < src_.cols(); ++i) {
      (*out)[static_cast<size_t>(i)] = (r * src_.col(i) + t - dst_.col(i)).squaredNorm();
    }
  }

  bool Refit(const std::vector<size_t>& inliers, Model* model) const {
    return FitRigid(src_, dst_, inliers, model);
  }

  bool was_cancelled() const { return was_cancelled_; }

 private:
  Eigen::Matrix3Xd src_, dst_;
  double edge_similarity_;
  double max_distance_sq_;
  std::function<bool()> cancelled_;
  mutable uint32_t calls_ = 0;
  mutable bool was_cancelled_ = false;
};

Status CheckCloud(const PointSet& cloud, const char* which) {
  if (cloud.empty()) {
    return InvalidArgument(std::string("GlobalRegistration: the ") + which + " cloud is empty");
  }
  return Status::Ok();
}

}  // namespace

Status GlobalOptions::Check() const {
  const auto finite_nonneg = [](double v) { return std::isfinite(v) && v >= 0; };
  if (!(std::isfinite(voxel) && voxel > 0)) {
    return InvalidArgument("GlobalOptions.voxel must be a finite number > 0 (metres), got " +
                           FormatNumber(voxel));
  }
  if (!finite_nonneg(normal_radius)) {
    return InvalidArgument(
        "GlobalOptions.normal_radius must be finite and >= 0 (metres; 0: 2 * voxel), got " +
        FormatNumber(normal_radius));
  }
  if (!finite_nonneg(feature_radius)) {
    return InvalidArgument(
        "GlobalOptions.feature_radius must be finite and >= 0 (metres; 0: 5 * voxel), got " +
        FormatNumber(feature_radius));
  }
  if (!finite_nonneg(max_correspondence_distance)) {
    return InvalidArgument(
        "GlobalOptions.max_correspondence_distance must be finite and >= 0 (metres; 0: 1.5 * "
        "voxel), got " +
        FormatNumber(max_correspondence_distance));
  }
  if (max_iterations < 1) {
    return InvalidArgument("GlobalOptions.max_iterations must be >= 1, got " +
                           std::to_string(max_iterations));
  }
  if (!(confidence > 0 && confidence <= 1)) {
    return InvalidArgument("GlobalOptions.confidence must be in (0, 1], got " + FormatNumber(confidence));
  }
  if (!(edge_similarity >= 0 && edge_similarity < 1)) {
    return InvalidArgument(
        "GlobalOptions.edge_similarity must be in [0, 1) (0 disables the edge-length "
        "prerejection), got " +
        FormatNumber(edge_similarity));
  }
  if (!(min_fitness >= 0 && min_fitness <= 1)) {
    return InvalidArgument("GlobalOptions.min_fitness must be in [0, 1], got " + FormatNumber(min_fitness));
  }
  if (threads < 0) {
    return InvalidArgument("GlobalOptions.threads must be >= 0 (0: all cores), got " +
                           std::to_string(threads));
  }
  return Status::Ok();
}

StatusOr<RegistrationResult> GlobalRegistration(const PointSet& source, const PointSet& target,
                                                const GlobalOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  PERCEPT_RETURN_IF_ERROR(options.Check());
  PERCEPT_RETURN_IF_ERROR(CheckCloud(source, "source"));
  PERCEPT_RETURN_IF_ERROR(CheckCloud(target, "target"));
  const double voxel = options.voxel;
  const double normal_radius = options.normal_radius > 0 ? options.normal_radius : 2 * voxel;
  const double feature_radius = options.feature_radius > 0 ? options.feature_radius : 5 * voxel;
  const double max_distance = options.max_correspondence_distance > 0
                                  ? options.max_correspondence_distance
                                  : 1.5 * voxel;
  const auto cancelled = [] { return Cancelled("GlobalRegistration: cancelled"); };

  // Everything happens relative to the target's origin.
  const Eigen::Vector3d frame = target.origin;
  PERCEPT_ASSIGN_OR_RETURN(FeatureCloud src, ComputeFeatures(source, frame, voxel, normal_radius,
                                                             feature_radius, options.threads,
                                                             "source"));
  if (IsCancelled(options.cancelled)) return cancelled();
  PERCEPT_ASSIGN_OR_RETURN(FeatureCloud tgt, ComputeFeatures(target, frame, voxel, normal_radius,
                                                             feature_radius, options.threads,
                                                             "target"));
  if (IsCancelled(options.cancelled)) return cancelled();

  const std::vector<std::pair<int, int>> matches = MatchFeatures(src.features, tgt.features);
  if (matches.size() < 3) {
    // Not an error: unrelated clouds end here (their features rarely pick
    // each other as mutual nearest neighbours).
    RegistrationResult result;
    result.method = "fpfh_ransac";
    result.failure = "only " + std::to_string(matches.size()) +
                     " FPFH correspondences (mutual or ratio-test nearest neighbours) between " +
                     std::to_string(src.points.cols()) + " source and " +
                     std::to_string(tgt.points.cols()) +
                     " target points, at least 3 are needed: the clouds do not look alike at "
                     "feature_radius " +
                     FormatNumber(feature_radius) + " m";
    result.time_s = Seconds(start);
    return result;
  }
  if (IsCancelled(options.cancelled)) return cancelled();

  Eigen::Matrix3Xd ms(3, static_cast<Eigen::Index>(matches.size()));
  Eigen::Matrix3Xd mt(3, static_cast<Eigen::Index>(matches.size()));
  for (size_t m = 0; m < matches.size(); ++m) {
    ms.col(static_cast<Eigen::Index>(m)) = src.points.col(matches[m].first);
    mt.col(static_cast<Eigen::Index>(m)) = tgt.points.col(matches[m].second);
  }
  const CorrespondenceRigidEstimator estimator(std::move(ms), std::move(mt),
                                               options.edge_similarity, max_distance,
                                               options.cancelled);
  geometry::RansacOptions ransac;
  ransac.max_error = max_distance;
  ransac.confidence = options.confidence;
  ransac.max_iterations = options.max_iterations;
  ransac.seed = options.seed;
  ransac.local_optimization = true;
  PERCEPT_RETURN_IF_ERROR(ransac.Check());
  const geometry::RansacResult<Eigen::Matrix4d> best = geometry::RunRansac(estimator, ransac);
  if (estimator.was_cancelled()) return cancelled();

  RegistrationResult result;
  if (best.report.success) {
    // Metrics on the downsampled clouds, in the common frame (origin 0).
    PointSet src_down, tgt_down;
    src_down.positions = src.all_points;
    tgt_down.positions = tgt.all_points;
    Eigen::Matrix4d model = best.model;
    result = EvaluateRegistration(src_down, tgt_down, model, max_distance, options.min_fitness);
    // Polish: point-to-plane ICP on the downsampled clouds (target points
    // with their feature normals). Kept unless it lowers the fitness by more
    // than a tenth (a slide away): it may cost a little fitness at this
    // coarse threshold while fixing most of the error (bun315 -> bun000:
    // fitness 0.874 -> 0.865, error 1.66 -> 0.16 degrees).
    if (IsCancelled(options.cancelled)) return cancelled();
    PointSet tgt_with_normals;
    tgt_with_normals.positions = tgt.points;
    tgt_with_normals.normals = tgt.normals;
    IcpOptions icp;
    icp.method = IcpMethod::kPointToPlane;
    icp.max_correspondence_distance = max_distance;
    icp.max_iterations = 30;
    icp.min_fitness = 0;
    icp.threads = options.threads;
    icp.cancelled = options.cancelled;
    const StatusOr<RegistrationResult> polished = Icp(src_down, tgt_with_normals, model, icp);
    if (!polished.ok() && polished.status().code() == StatusCode::kCancelled) return cancelled();
    if (polished.ok()) {
      RegistrationResult refined = EvaluateRegistration(src_down, tgt_down, polished->transformation,
                                                        max_distance, options.min_fitness);
      if (refined.fitness >= 0.9 * result.fitness) {
        model = polished->transformation;
        result = std::move(refined);
      }
    }
    result.transformation = LocalToWorld(model, frame);
    if (!result.success && result.failure.empty()) {
      result.failure = "fitness " + FormatNumber(result.fitness) + " < min_fitness " +
                       FormatNumber(options.min_fitness);
    }
  } else {
    result.success = false;
    result.failure = "RANSAC found no rigid motion supported by 3 of the " +
                     std::to_string(matches.size()) +
                     " FPFH correspondences (every sample was rejected by the edge-length test "
                     "or did not fit)";
  }
  result.iterations = static_cast<int>(best.report.num_trials);
  result.converged = best.report.num_trials < static_cast<size_t>(options.max_iterations);
  result.method = "fpfh_ransac";
  result.time_s = Seconds(start);
  return result;
}

namespace internal {
namespace {

// Thrown from PCL's per-iteration callback to stop GICP when cancelled.
struct GicpCancelled {};

class Gicp : public pcl::GeneralizedIterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ, double> {
 public:
  int iterations() const { return nr_iterations_; }
};

}  // namespace

StatusOr<GicpOutcome> GicpPcl(const Eigen::Matrix3Xd& source, const Eigen::Matrix3Xd& target,
                              const Eigen::Matrix4d& init, const IcpOptions& options) {
  if (source.cols() < 3 || target.cols() < 3) {
    return FailedPrecondition("GICP needs at least 3 points in each cloud, got " +
                              std::to_string(source.cols()) + " source and " +
                              std::to_string(target.cols()) + " target points");
  }
  if (IsCancelled(options.cancelled)) return Cancelled("GICP: cancelled");
  // Work relative to the target's centroid: PCL runs in float, and GICP's
  // rotation updates (about the frame origin) converge slowly and stop early
  // when the data lie far from that origin.
  const Eigen::Vector3d centre = target.rowwise().mean();
  Eigen::Matrix4d shift = Eigen::Matrix4d::Identity();  // p -> p - centre
  shift.topRightCorner<3, 1>() = -centre;
  const Eigen::Matrix4d unshift = shift.inverse();
  Gicp gicp;
  gicp.setInputSource(ToPcl(source.colwise() - centre));
  gicp.setInputTarget(ToPcl(target.colwise() - centre));
  gicp.setMaxCorrespondenceDistance(options.max_correspondence_distance);
  gicp.setMaximumIterations(options.max_iterations);
  if (options.relative_rmse > 0) gicp.setTransformationEpsilon(options.relative_rmse);
  CloudXyz aligned;
  try {
    if (options.cancelled) {
      // PCL calls this once on registration and then after every iteration.
      const std::function<bool()> cancelled = options.cancelled;
      std::function<void(const CloudXyz&, const pcl::Indices&, const CloudXyz&,
                         const pcl::Indices&)>
          check = [cancelled](const CloudXyz&, const pcl::Indices&, const CloudXyz&,
                              const pcl::Indices&) {
            if (cancelled()) throw GicpCancelled{};
          };
      gicp.registerVisualizationCallback(check);
    }
    gicp.align(aligned, shift * init * unshift);
  } catch (const GicpCancelled&) {
    return Cancelled("GICP: cancelled");
  } catch (const pcl::PCLException& e) {
    return FailedPrecondition(std::string("GICP failed: ") + e.what());
  }
  GicpOutcome out;
  out.transformation = unshift * gicp.getFinalTransformation() * shift;
  out.iterations = gicp.iterations();
  // PCL reports convergence also when the iteration cap is reached.
  out.converged = gicp.hasConverged() && out.iterations < options.max_iterations;
  if (!out.transformation.allFinite()) {
    return FailedPrecondition("GICP produced a non-finite transformation");
  }
  return out;
}

}  // namespace internal
}  // namespace percept::cloud
