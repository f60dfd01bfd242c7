#include "percept/cloud/compare.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "percept/cloud/kdtree.h"
#include "percept/core/parallel.h"

namespace percept::cloud {

StatusOr<Eigen::VectorXd> Deviations(const PointSet& test, const PointSet& reference,
                                     const DeviationOptions& options, bool* is_signed) {
  if (reference.empty()) return FailedPrecondition("deviations: the reference cloud is empty");
  if (!(options.max_distance >= 0) || !std::isfinite(options.max_distance)) {
    return InvalidArgument("deviations: max_distance must be finite and >= 0");
  }
  const bool use_normals = options.signed_when_normals && reference.HasNormals();
  if (is_signed != nullptr) *is_signed = use_normals;
  // Both clouds in the reference's local frame.
  const Eigen::Vector3d shift = test.origin - reference.origin;
  const KdTree tree(reference.positions);
  const double limit2 = options.max_distance > 0 ? options.max_distance * options.max_distance
                                                 : std::numeric_limits<double>::infinity();
  Eigen::VectorXd out(static_cast<Eigen::Index>(test.size()));
  PERCEPT_RETURN_IF_ERROR(ParallelFor(
      test.size(), ResolveThreads(options.threads, test.size()), [&](size_t i, int) {
        const Eigen::Index c = static_cast<Eigen::Index>(i);
        const Eigen::Vector3d p = test.positions.col(c) + shift;
        double d2 = 0;
        const int j = p.allFinite() ? tree.Nearest(p, limit2, &d2) : -1;
        if (j < 0) {
          out(c) = std::numeric_limits<double>::quiet_NaN();
        } else if (use_normals && reference.normals.col(j).allFinite()) {
          const Eigen::Vector3d n = reference.normals.col(j).cast<double>();
          out(c) = n.dot(p - reference.positions.col(j));
        } else {
          out(c) = std::sqrt(d2);
        }
        return Status::Ok();
      }));
  return out;
}

DeviationStats SummariseDeviations(const Eigen::VectorXd& deviations, bool is_signed) {
  DeviationStats s;
  s.is_signed = is_signed;
  std::vector<double> abs;
  abs.reserve(static_cast<size_t>(deviations.size()));
  double sum = 0, sum2 = 0;
  s.min = std::numeric_limits<double>::infinity();
  s.max = -s.min;
  for (Eigen::Index i = 0; i < deviations.size(); ++i) {
    const double d = deviations(i);
    if (!std::isfinite(d)) {
      ++s.outside;
      continue;
    }
    abs.push_back(std::abs(d));
    sum += d;
    sum2 += d * d;
    s.min = std::min(s.min, d);
    s.max = std::max(s.max, d);
  }
  s.points = abs.size();
  if (abs.empty()) {
    s.min = s.max = 0;
    return s;
  }
  const double n = static_cast<double>(abs.size());
  s.mean = sum / n;
  s.rms = std::sqrt(sum2 / n);
  auto quantile = [&](double q) {
    const size_t k = std::min(abs.size() - 1, static_cast<size_t>(std::floor(q * (n - 1) + 0.5)));
    std::nth_element(abs.begin(), abs.begin() + static_cast<long>(k), abs.end());
    return abs[k];
  };
  s.median_abs = quantile(0.5);
  s.p95_abs = quantile(0.95);
  s.max_abs = *std::max_element(abs.begin(), abs.end());
  return s;
}

Eigen::Matrix<uint8_t, 3, Eigen::Dynamic> DeviationColors(const Eigen::VectorXd& deviations,
                                                          double range, bool is_signed) {
  Eigen::Matrix<uint8_t, 3, Eigen::Dynamic> c(3, deviations.size());
  const double r = range > 0 ? range : 1;
  for (Eigen::Index i = 0; i < deviations.size(); ++i) {
    const double d = deviations(i);
    if (!std::isfinite(d)) {
      c.col(i) << 128, 128, 128;
      continue;
    }
    // t in [-1, 1]: -1 blue, 0 green, +1 red.
    const double t = std::clamp(is_signed ? d / r : std::abs(d) / r, -1.0, 1.0);
    const auto ch = [](double v) { return static_cast<uint8_t>(std::lround(255 * std::clamp(v, 0.0, 1.0))); };
    c.col(i) << ch(t), ch(1 - std::abs(t)), ch(-t);
  }
  return c;
}

}  // namespace percept::cloud
