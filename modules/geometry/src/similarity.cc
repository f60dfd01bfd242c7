#include "percept/geometry/similarity.h"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>
#include <utility>

namespace percept::geometry {
namespace {

// A point set whose second-largest spread is below this fraction of the
// largest (in variance, i.e. 1e-5 in extent) counts as collinear.
constexpr double kCollinearRatio = 1e-10;
// A point set whose extent is below this fraction of its coordinates'
// magnitude counts as a single point.
constexpr double kCoincidentRatio = 1e-12;

enum class Degeneracy {
  kNone,
  kCoincident,
  kCollinear,
};

// Points as the columns of a 3xN matrix.
using Points = Eigen::Matrix<double, 3, Eigen::Dynamic>;

Degeneracy CheckSpread(const Points& centred, const Eigen::Vector3d& mean) {
  const Eigen::Matrix3d scatter =
      centred * centred.transpose() / centred.cols();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(
      scatter, Eigen::EigenvaluesOnly);
  const Eigen::Vector3d lambda = eig.eigenvalues();  // ascending
  const double magnitude =
      mean.cwiseAbs().maxCoeff() + centred.cwiseAbs().maxCoeff();
  const double extent = std::sqrt(std::max(0.0, lambda(2)));
  if (!(extent > kCoincidentRatio * magnitude)) return Degeneracy::kCoincident;
  if (!(lambda(1) > kCollinearRatio * lambda(2))) return Degeneracy::kCollinear;
  return Degeneracy::kNone;
}

struct UmeyamaOutcome {
  Degeneracy src = Degeneracy::kNone;
  Degeneracy dst = Degeneracy::kNone;
  bool rank_deficient = false;  // cross-covariance of rank < 2
  bool ok() const {
    return src == Degeneracy::kNone && dst == Degeneracy::kNone &&
           !rank_deficient;
  }
};

// Umeyama (1991), "Least-squares estimation of transformation parameters
// between two point patterns": dst ≈ s R src + t minimising the summed
// squared error, with the sign fix that keeps R a rotation (det +1).
UmeyamaOutcome Umeyama(const Points& src, const Points& dst,
                       bool estimate_scale, Sim3* out) {
  UmeyamaOutcome outcome;
  const Eigen::Vector3d mean_src = src.rowwise().mean();
  const Eigen::Vector3d mean_dst = dst.rowwise().mean();
  const Points src_c = src.colwise() - mean_src;
  const Points dst_c = dst.colwise() - mean_dst;
  outcome.src = CheckSpread(src_c, mean_src);
  outcome.dst = CheckSpread(dst_c, mean_dst);
  if (!outcome.ok()) return outcome;

  const double n = static_cast<double>(src.cols());
  const Eigen::Matrix3d cov = dst_c * src_c.transpose() / n;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(
      cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d d = svd.singularValues();  // descending
  if (!(d(1) > kCollinearRatio * d(0))) {
    outcome.rank_deficient = true;
    return outcome;
  }
  Eigen::Vector3d sign = Eigen::Vector3d::Ones();
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0.0)
    sign(2) = -1.0;
  const Eigen::Matrix3d rotation =
      svd.matrixU() * sign.asDiagonal() * svd.matrixV().transpose();

  double scale = 1.0;
  if (estimate_scale) {
    const double var_src = src_c.squaredNorm() / n;
    scale = d.dot(sign) / var_src;
  }
  out->scale = scale;
  out->rotation = Eigen::Quaterniond(rotation).normalized();
  out->translation = mean_dst - scale * (rotation * mean_src);
  return outcome;
}

const char* DegeneracyText(Degeneracy d) {
  switch (d) {
    case Degeneracy::kCoincident:
      return "all points coincide";
    case Degeneracy::kCollinear:
      return "the points are collinear";
    case Degeneracy::kNone:
      break;
  }
  return "ok";
}

Status CheckPairs(const std::vector<Eigen::Vector3d>& src,
                  const std::vector<Eigen::Vector3d>& dst) {
  if (src.size() != dst.size()) {
    return InvalidArgument("Sim3 estimation: src has " +
                           std::to_string(src.size()) + " points but dst has " +
                           std::to_string(dst.size()) +
                           "; they must correspond one to one");
  }
  if (src.size() < 3) {
    return InvalidArgument(
        "Sim3 estimation needs at least 3 point pairs, got " +
        std::to_string(src.size()));
  }
  for (size_t i = 0; i < src.size(); ++i) {
    if (!src[i].allFinite() || !dst[i].allFinite()) {
      return InvalidArgument("Sim3 estimation: point pair " +
                             std::to_string(i) +
                             " has a non-finite coordinate");
    }
  }
  return Status::Ok();
}

Points ToPoints(const std::vector<Eigen::Vector3d>& v) {
  Points m(3, static_cast<Eigen::Index>(v.size()));
  for (size_t i = 0; i < v.size(); ++i)
    m.col(static_cast<Eigen::Index>(i)) = v[i];
  return m;
}

Points Gather(const std::vector<Eigen::Vector3d>& v,
              const std::vector<size_t>& indices) {
  Points m(3, static_cast<Eigen::Index>(indices.size()));
  for (size_t i = 0; i < indices.size(); ++i)
    m.col(static_cast<Eigen::Index>(i)) = v[indices[i]];
  return m;
}

// RANSAC estimator over corresponding point pairs; residual |dst - S src|.
class Sim3Estimator {
 public:
  using Model = Sim3;
  static constexpr int kMinSampleSize = 3;

  Sim3Estimator(const std::vector<Eigen::Vector3d>& src,
                const std::vector<Eigen::Vector3d>& dst, bool estimate_scale)
      : src_(src), dst_(dst), estimate_scale_(estimate_scale) {}

  size_t NumData() const { return src_.size(); }

  std::vector<Sim3> Estimate(const std::vector<size_t>& sample) const {
    Sim3 model;
    if (!Umeyama(Gather(src_, sample), Gather(dst_, sample), estimate_scale_,
                 &model)
             .ok()) {
      return {};
    }
    return {model};
  }

  void SquaredResiduals(const Sim3& model, std::vector<double>* out) const {
    out->resize(src_.size());
    for (size_t i = 0; i < src_.size(); ++i)
      (*out)[i] = (dst_[i] - model * src_[i]).squaredNorm();
  }

  bool Refit(const std::vector<size_t>& inliers, Sim3* model) const {
    Sim3 refit;
    if (!Umeyama(Gather(src_, inliers), Gather(dst_, inliers), estimate_scale_,
                 &refit)
             .ok()) {
      return false;
    }
    *model = refit;
    return true;
  }

 private:
  const std::vector<Eigen::Vector3d>& src_;
  const std::vector<Eigen::Vector3d>& dst_;
  bool estimate_scale_;
};

}  // namespace

StatusOr<Sim3> EstimateSim3(const std::vector<Eigen::Vector3d>& src,
                            const std::vector<Eigen::Vector3d>& dst,
                            bool estimate_scale) {
  PERCEPT_RETURN_IF_ERROR(CheckPairs(src, dst));
  Sim3 sim3;
  const UmeyamaOutcome outcome =
      Umeyama(ToPoints(src), ToPoints(dst), estimate_scale, &sim3);
  if (outcome.src != Degeneracy::kNone) {
    return FailedPrecondition(
        std::string("Sim3 estimation is degenerate: in src, ") +
        DegeneracyText(outcome.src) +
        "; at least 3 non-collinear points are needed");
  }
  if (outcome.dst != Degeneracy::kNone) {
    return FailedPrecondition(
        std::string("Sim3 estimation is degenerate: in dst, ") +
        DegeneracyText(outcome.dst) +
        "; at least 3 non-collinear points are needed");
  }
  if (outcome.rank_deficient) {
    return FailedPrecondition(
        "Sim3 estimation is degenerate: the cross-covariance of src and dst "
        "has rank < 2, so "
        "the rotation is not determined (are the pairs in corresponding "
        "order?)");
  }
  return sim3;
}

Status RobustSim3Options::Check() const {
  if (!(std::isfinite(max_error) && max_error > 0.0)) {
    std::ostringstream s;
    s << max_error;
    return InvalidArgument(
        "RobustSim3Options.max_error (inlier threshold on |dst - S src|) "
        "must be a finite number > 0, got " +
        s.str());
  }
  RansacOptions r = ransac;
  r.max_error =
      max_error;  // ransac.max_error is ignored: max_error is the threshold
  return r.Check();
}

StatusOr<RobustSim3Result> EstimateSim3Robust(
    const std::vector<Eigen::Vector3d>& src,
    const std::vector<Eigen::Vector3d>& dst, const RobustSim3Options& options) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  PERCEPT_RETURN_IF_ERROR(CheckPairs(src, dst));

  RansacOptions ransac = options.ransac;
  ransac.max_error = options.max_error;
  const Sim3Estimator estimator(src, dst, options.estimate_scale);
  RansacResult<Sim3> ransac_result = RunRansac(estimator, ransac);
  if (!ransac_result.report.success) {
    std::ostringstream s;
    s << "robust Sim3 estimation found no transform with at least 3 inlier "
         "pairs within "
      << options.max_error << " (of " << src.size() << " pairs, "
      << ransac_result.report.num_trials
      << " trials); the pairs are degenerate (collinear) or max_error is too "
         "small";
    return FailedPrecondition(s.str());
  }

  RobustSim3Result result;
  result.sim3 = ransac_result.model;
  result.inliers = ransac_result.report.inlier_mask;
  result.num_inliers = ransac_result.report.num_inliers;
  double best_score = ransac_result.report.score;

  // Final least-squares refit on all inliers; its inlier set may change, so
  // repeat until it is stable, keeping a refit only if the MSAC score does
  // not get worse.
  std::vector<double> residuals;
  const double threshold_sq = options.max_error * options.max_error;
  for (int iteration = 0; iteration < 5; ++iteration) {
    std::vector<size_t> inliers;
    for (size_t i = 0; i < result.inliers.size(); ++i) {
      if (result.inliers[i]) inliers.push_back(i);
    }
    Sim3 refit = result.sim3;
    if (!estimator.Refit(inliers, &refit)) break;
    estimator.SquaredResiduals(refit, &residuals);
    double score = 0.0;
    std::vector<bool> mask(residuals.size(), false);
    size_t count = 0;
    for (size_t i = 0; i < residuals.size(); ++i) {
      mask[i] = residuals[i] <= threshold_sq;
      count += mask[i] ? 1 : 0;
      score += mask[i] ? residuals[i] : threshold_sq;
    }
    if (score > best_score || count < 3) break;
    const bool stable = mask == result.inliers;
    result.sim3 = refit;
    result.inliers = std::move(mask);
    result.num_inliers = count;
    best_score = score;
    if (stable) break;
  }
  result.report = std::move(ransac_result.report);
  return result;
}

}  // namespace percept::geometry
