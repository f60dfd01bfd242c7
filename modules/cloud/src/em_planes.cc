// EM planes with hierarchical main directions (ours).
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>

#include "percept/cloud/segment.h"
#include "percept/core/strings.h"
#include "segment_internal.h"

namespace percept::cloud {
namespace {

constexpr double kPi = 3.14159265358979323846;

}  // namespace

Status EmPlanesOptions::Check() const {
  PERCEPT_RETURN_IF_ERROR(ransac.Check());
  if (max_planes < 1) return InvalidArgument("EM planes: max_planes must be at least 1");
  if (!(parallel_deg >= 0 && parallel_deg < 90)) {
    return InvalidArgument("EM planes parallel_deg: expected a number in [0, 90), got " +
                           FormatNumber(parallel_deg));
  }
  if (!(sigma >= 0) || !std::isfinite(sigma)) {
    return InvalidArgument("EM planes sigma: expected a finite number >= 0 (0: automatic), got " +
                           FormatNumber(sigma));
  }
  if (max_iterations < 1) return InvalidArgument("EM planes: max_iterations must be at least 1");
  if (!(tolerance >= 0)) return InvalidArgument("EM planes: tolerance must be >= 0");
  return Status::Ok();
}

StatusOr<EmPlanesResult> EmPlanes(const PointSet& points, const EmPlanesOptions& options) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  PERCEPT_ASSIGN_OR_RETURN(std::vector<PlaneFit> initial,
                           ExtractPlanes(points, options.ransac, options.max_planes,
                                         std::max<size_t>(3, options.min_inliers)));
  if (initial.empty()) {
    return FailedPrecondition("EM planes: RANSAC found no plane of at least " +
                              std::to_string(options.min_inliers) + " points within " +
                              FormatNumber(options.ransac.distance) + " m");
  }
  const std::vector<int> idx = internal::FiniteIndices(points, {});
  const size_t n = idx.size();
  const size_t k = initial.size();

  // Families: each plane, largest first, joins the first family whose
  // direction is within parallel_deg, else starts one.
  EmPlanesResult result;
  const double cos_parallel = std::cos(options.parallel_deg * kPi / 180.0);
  std::vector<int> family(k);
  for (size_t j = 0; j < k; ++j) {
    const Eigen::Vector3d nj = initial[j].plane.normal;
    int f = -1;
    for (size_t g = 0; g < result.directions.size() && f < 0; ++g) {
      if (std::abs(nj.dot(result.directions[g])) >= cos_parallel) f = static_cast<int>(g);
    }
    if (f < 0) {
      f = static_cast<int>(result.directions.size());
      result.directions.push_back(nj);
    }
    family[j] = f;
  }
  // Planes as (family normal, offset); a plane whose normal points against
  // its family's flips.
  std::vector<double> offset(k);
  for (size_t j = 0; j < k; ++j) {
    const double s = initial[j].plane.normal.dot(result.directions[static_cast<size_t>(family[j])]) < 0 ? -1 : 1;
    offset[j] = s * initial[j].plane.d;
  }

  // The uniform outlier density over the bounding box of the points.
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (int i : idx) {
    lo = lo.cwiseMin(points.positions.col(i));
    hi = hi.cwiseMax(points.positions.col(i));
  }
  const Eigen::Vector3d ext = (hi - lo).cwiseMax(Eigen::Vector3d::Constant(options.ransac.distance));
  const double log_uniform = -std::log(ext.x() * ext.y() * ext.z());
  const double sigma = options.sigma > 0 ? options.sigma : 0.5 * options.ransac.distance;
  result.sigma = sigma;
  const double log_norm = -0.5 * std::log(2 * kPi * sigma * sigma);
  const double inv_two_var = 1.0 / (2 * sigma * sigma);

  // Mixing weights: planes by their initial inliers, the rest to outliers.
  std::vector<double> log_pi(k + 1);
  {
    size_t claimed = 0;
    for (size_t j = 0; j < k; ++j) claimed += initial[j].inliers.size();
    const double out = std::max<double>(1.0, static_cast<double>(n) - static_cast<double>(claimed));
    const double total = static_cast<double>(claimed) + out;
    for (size_t j = 0; j < k; ++j) log_pi[j] = std::log(std::max<double>(1.0, static_cast<double>(initial[j].inliers.size())) / total);
    log_pi[k] = std::log(out / total);
  }

  Eigen::MatrixXd resp(static_cast<Eigen::Index>(k + 1), static_cast<Eigen::Index>(n));
  std::vector<double> logp(k + 1);
  double previous = -std::numeric_limits<double>::infinity();
  for (int it = 0; it < options.max_iterations; ++it) {
    // E-step.
    double total_ll = 0;
    for (size_t a = 0; a < n; ++a) {
      const Eigen::Vector3d p = points.positions.col(idx[a]);
      double best = -std::numeric_limits<double>::infinity();
      for (size_t j = 0; j < k; ++j) {
        const double d = result.directions[static_cast<size_t>(family[j])].dot(p) + offset[j];
        logp[j] = log_pi[j] + log_norm - d * d * inv_two_var;
        best = std::max(best, logp[j]);
      }
      logp[k] = log_pi[k] + log_uniform;
      best = std::max(best, logp[k]);
      double sum = 0;
      for (size_t j = 0; j <= k; ++j) sum += std::exp(logp[j] - best);
      const double log_sum = best + std::log(sum);
      total_ll += log_sum;
      for (size_t j = 0; j <= k; ++j) {
        resp(static_cast<Eigen::Index>(j), static_cast<Eigen::Index>(a)) = std::exp(logp[j] - log_sum);
      }
    }
    result.iterations = it + 1;
    result.mean_log_likelihood = total_ll / static_cast<double>(n);
    if (std::abs(result.mean_log_likelihood - previous) < options.tolerance) break;
    previous = result.mean_log_likelihood;

    // M-step: weights, then per plane its weighted centroid and scatter,
    // per family the shared normal, per plane the offset.
    const Eigen::VectorXd weight = resp.rowwise().sum();
    for (size_t j = 0; j <= k; ++j) {
      log_pi[j] = std::log(std::max(weight(static_cast<Eigen::Index>(j)), 1e-12) / static_cast<double>(n));
    }
    std::vector<Eigen::Vector3d> centroid(k, Eigen::Vector3d::Zero());
    std::vector<Eigen::Matrix3d> scatter(k, Eigen::Matrix3d::Zero());
    for (size_t j = 0; j < k; ++j) {
      const double w = weight(static_cast<Eigen::Index>(j));
      if (!(w > 3)) continue;  // a plane that lost its points keeps its place
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      for (size_t a = 0; a < n; ++a) c += resp(static_cast<Eigen::Index>(j), static_cast<Eigen::Index>(a)) * points.positions.col(idx[a]);
      c /= w;
      Eigen::Matrix3d sc = Eigen::Matrix3d::Zero();
      for (size_t a = 0; a < n; ++a) {
        const Eigen::Vector3d d = points.positions.col(idx[a]) - c;
        sc.noalias() += resp(static_cast<Eigen::Index>(j), static_cast<Eigen::Index>(a)) * d * d.transpose();
      }
      centroid[j] = c;
      scatter[j] = sc;
    }
    for (size_t g = 0; g < result.directions.size(); ++g) {
      Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
      for (size_t j = 0; j < k; ++j) {
        if (family[j] == static_cast<int>(g)) sum += scatter[j];
      }
      if (!(sum.trace() > 0)) continue;
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(sum);
      Eigen::Vector3d nrm = es.eigenvectors().col(0);
      if (nrm.dot(result.directions[g]) < 0) nrm = -nrm;
      result.directions[g] = nrm.normalized();
    }
    for (size_t j = 0; j < k; ++j) {
      if (!(weight(static_cast<Eigen::Index>(j)) > 3)) continue;
      offset[j] = -result.directions[static_cast<size_t>(family[j])].dot(centroid[j]);
    }
  }

  result.planes.resize(k);
  for (size_t j = 0; j < k; ++j) {
    result.planes[j].plane.normal = result.directions[static_cast<size_t>(family[j])];
    result.planes[j].plane.d = offset[j];
    result.planes[j].family = family[j];
  }
  for (size_t a = 0; a < n; ++a) {
    Eigen::Index best = 0;
    const double r = resp.col(static_cast<Eigen::Index>(a)).maxCoeff(&best);
    if (static_cast<size_t>(best) < k && r > 0.5) result.planes[static_cast<size_t>(best)].points.push_back(idx[a]);
  }
  return result;
}

}  // namespace percept::cloud
