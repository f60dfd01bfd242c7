#include "percept/core/statistics.h"
#include "percept/maps/trajectory.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "percept/core/strings.h"
#include "percept/geometry/similarity.h"

namespace percept::maps {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

// Rotation angle in degrees, accurate for small angles too (atan2 rather
// than acos).
double AngleDeg(const Eigen::Quaterniond& q) {
  const Eigen::Quaterniond n = q.normalized();
  return 2.0 * std::atan2(n.vec().norm(), std::abs(n.w())) * kRadToDeg;
}

Status CheckTrajectories(const std::vector<Rigid3>& estimated,
                         const std::vector<Rigid3>& ground_truth,
                         const char* what) {
  if (estimated.size() != ground_truth.size()) {
    return InvalidArgument(
        std::string(what) + ": the estimate has " +
        std::to_string(estimated.size()) + " poses but the ground truth " +
        std::to_string(ground_truth.size()) +
        "; expected one estimated pose per ground-truth pose");
  }
  for (size_t i = 0; i < estimated.size(); ++i) {
    for (const auto* traj : {&estimated, &ground_truth}) {
      const Rigid3& p = (*traj)[i];
      if (!p.rotation.coeffs().allFinite() || !p.translation.allFinite() ||
          !(p.rotation.norm() > 0)) {
        return InvalidArgument(
            std::string(what) + ": " +
            (traj == &estimated ? "estimated" : "ground-truth") + " pose " +
            std::to_string(i) + " is not finite (or has a zero quaternion)");
      }
    }
  }
  return Status::Ok();
}


}  // namespace

StatusOr<AteResult> AbsoluteTrajectoryError(
    const std::vector<Rigid3>& estimated,
    const std::vector<Rigid3>& ground_truth, const AteOptions& options) {
  PERCEPT_RETURN_IF_ERROR(CheckTrajectories(estimated, ground_truth, "ATE"));
  const size_t n = estimated.size();
  AteResult result;
  result.num_poses = n;
  if (options.alignment == TrajectoryAlignment::kNone) {
    if (n == 0) return InvalidArgument("ATE: the trajectories are empty");
  } else {
    if (n < 3) {
      return InvalidArgument("ATE: aligning needs at least 3 poses, got " +
                             std::to_string(n));
    }
    std::vector<Eigen::Vector3d> src(n), dst(n);
    for (size_t i = 0; i < n; ++i) {
      src[i] = estimated[i].translation;
      dst[i] = ground_truth[i].translation;
    }
    StatusOr<Sim3> sim3 = geometry::EstimateSim3(
        src, dst, options.alignment == TrajectoryAlignment::kSimilarity);
    if (!sim3.ok()) {
      return FailedPrecondition(
          "ATE: cannot align the estimate to the ground truth: " +
          sim3.status().message());
    }
    result.alignment = *sim3;
  }

  std::vector<double> errors(n);
  double sum = 0, sum_sq = 0, rot_sum_sq = 0;
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p = result.alignment * estimated[i].translation;
    errors[i] = (ground_truth[i].translation - p).norm();
    sum += errors[i];
    sum_sq += errors[i] * errors[i];
    result.max_m = std::max(result.max_m, errors[i]);
    const Eigen::Quaterniond r_est =
        result.alignment.rotation * estimated[i].rotation.normalized();
    const double angle =
        AngleDeg(ground_truth[i].rotation.normalized().conjugate() * r_est);
    rot_sum_sq += angle * angle;
    result.rotation_max_deg = std::max(result.rotation_max_deg, angle);
  }
  result.mean_m = sum / n;
  result.rmse_m = std::sqrt(sum_sq / n);
  result.median_m = Median(errors);
  result.rotation_rmse_deg = std::sqrt(rot_sum_sq / n);
  return result;
}

StatusOr<RpeResult> RelativePoseError(const std::vector<Rigid3>& estimated,
                                      const std::vector<Rigid3>& ground_truth,
                                      const RpeOptions& options) {
  PERCEPT_RETURN_IF_ERROR(CheckTrajectories(estimated, ground_truth, "RPE"));
  if (!std::isfinite(options.delta_m) || !(options.delta_m > 0)) {
    return InvalidArgument("RPE: delta_m must be finite and > 0, got " +
                           FormatDouble17(options.delta_m));
  }
  if (options.stride < 1) {
    return InvalidArgument("RPE: stride must be >= 1, got 0");
  }
  const size_t n = estimated.size();
  // Distance travelled along the ground truth up to each pose.
  std::vector<double> travelled(n, 0.0);
  for (size_t i = 1; i < n; ++i) {
    travelled[i] =
        travelled[i - 1] +
        (ground_truth[i].translation - ground_truth[i - 1].translation).norm();
  }
  RpeResult result;
  double t_sum = 0, t_sq = 0, r_sum = 0, r_sq = 0, d_sum = 0;
  size_t j = 0;
  for (size_t i = 0; i < n; i += options.stride) {
    j = std::max(j, i + 1);
    while (j < n && travelled[j] - travelled[i] < options.delta_m) ++j;
    if (j >= n) break;  // later starts have no partner either
    const double d = travelled[j] - travelled[i];
    const Rigid3 gt_rel = ground_truth[i].Inverse() * ground_truth[j];
    const Rigid3 est_rel = estimated[i].Inverse() * estimated[j];
    const Rigid3 e = gt_rel.Inverse() * est_rel;
    const double t_err = 100.0 * e.translation.norm() / d;
    const double r_err = AngleDeg(e.rotation) / d;
    t_sum += t_err;
    t_sq += t_err * t_err;
    r_sum += r_err;
    r_sq += r_err * r_err;
    d_sum += d;
    ++result.num_pairs;
  }
  if (result.num_pairs == 0) {
    return FailedPrecondition(
        "RPE: no pose pair is " + FormatDouble17(options.delta_m) +
        " m apart along the ground truth, which travels " +
        FormatDouble17(n == 0 ? 0.0 : travelled.back()) +
        " m in all; use a shorter delta_m");
  }
  const double m = static_cast<double>(result.num_pairs);
  result.translation_mean_percent = t_sum / m;
  result.translation_rmse_percent = std::sqrt(t_sq / m);
  result.rotation_mean_deg_per_m = r_sum / m;
  result.rotation_rmse_deg_per_m = std::sqrt(r_sq / m);
  result.mean_distance_m = d_sum / m;
  return result;
}

}  // namespace percept::maps
