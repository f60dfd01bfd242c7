#include "percept/cloud/primitives.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <string>

#include <Eigen/Dense>

#include "percept/geometry/ransac.h"

namespace percept::cloud {
namespace {

std::string Num(double v) {
  std::string s = std::to_string(v);
  s.erase(s.find_last_not_of('0') + 1);
  if (!s.empty() && s.back() == '.') s.pop_back();
  return s;
}

std::vector<int> AllOr(const Eigen::Matrix3Xd& points, const std::vector<int>& indices) {
  if (!indices.empty()) return indices;
  std::vector<int> all;
  for (int i = 0; i < static_cast<int>(points.cols()); ++i) {
    if (points.col(i).allFinite()) all.push_back(i);
  }
  return all;
}

// Levenberg-Marquardt on a small parameter vector with a numeric Jacobian:
// enough for the 4- and 7-parameter refinements here. residual(x, r) fills r.
void Refine(Eigen::VectorXd* x, size_t num_residuals,
            const std::function<void(const Eigen::VectorXd&, Eigen::VectorXd*)>& residual,
            const std::function<void(Eigen::VectorXd*)>& normalise, int iterations = 30) {
  Eigen::VectorXd r(num_residuals), r2(num_residuals);
  residual(*x, &r);
  double cost = r.squaredNorm();
  double lambda = 1e-3;
  const Eigen::Index n = x->size();
  Eigen::MatrixXd jac(num_residuals, n);
  for (int it = 0; it < iterations; ++it) {
    for (Eigen::Index j = 0; j < n; ++j) {
      const double h = 1e-7 * std::max(1.0, std::abs((*x)(j)));
      Eigen::VectorXd xp = *x;
      xp(j) += h;
      residual(xp, &r2);
      jac.col(j) = (r2 - r) / h;
    }
    const Eigen::MatrixXd jtj = jac.transpose() * jac;
    const Eigen::VectorXd jtr = jac.transpose() * r;
    bool improved = false;
    for (int attempt = 0; attempt < 8 && !improved; ++attempt) {
      Eigen::MatrixXd a = jtj;
      a.diagonal() += lambda * (jtj.diagonal().array() + 1e-12).matrix();
      Eigen::VectorXd step = a.ldlt().solve(-jtr);
      Eigen::VectorXd candidate = *x + step;
      normalise(&candidate);
      residual(candidate, &r2);
      const double c2 = r2.squaredNorm();
      if (std::isfinite(c2) && c2 < cost) {
        improved = true;
        const double rel = (cost - c2) / std::max(cost, 1e-300);
        *x = candidate;
        r = r2;
        cost = c2;
        lambda = std::max(1e-9, lambda * 0.3);
        if (rel < 1e-12) return;
      } else {
        lambda *= 10;
      }
    }
    if (!improved) return;
  }
}

struct SphereEstimator {
  using Model = Sphere;
  static constexpr int kMinSampleSize = 4;
  const Eigen::Matrix3Xd& points;
  const std::vector<int>& idx;
  size_t NumData() const { return idx.size(); }
  std::vector<Sphere> Estimate(const std::vector<size_t>& s) const {
    // x^2 + y^2 + z^2 + D x + E y + F z + G = 0 through the 4 points.
    Eigen::Matrix4d a;
    Eigen::Vector4d b;
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d p = points.col(idx[s[static_cast<size_t>(k)]]);
      a.row(k) << p.x(), p.y(), p.z(), 1.0;
      b(k) = -p.squaredNorm();
    }
    Eigen::FullPivLU<Eigen::Matrix4d> lu(a);
    if (!lu.isInvertible()) return {};
    const Eigen::Vector4d c = lu.solve(b);
    Sphere sp;
    sp.center = -0.5 * c.head<3>();
    const double r2 = sp.center.squaredNorm() - c(3);
    if (!(r2 > 0) || !std::isfinite(r2)) return {};
    sp.radius = std::sqrt(r2);
    return {sp};
  }
  void SquaredResiduals(const Sphere& m, std::vector<double>* out) const {
    out->resize(idx.size());
    for (size_t k = 0; k < idx.size(); ++k) {
      const double d = SphereDistance(m, points.col(idx[k]));
      (*out)[k] = d * d;
    }
  }
};

// A cylinder from two points with normals: the axis is n1 x n2, the centre
// where the two normal lines meet in the plane across the axis.
struct CylinderEstimator {
  using Model = Cylinder;
  static constexpr int kMinSampleSize = 2;
  const Eigen::Matrix3Xd& points;
  const Eigen::Matrix3Xf& normals;
  const std::vector<int>& idx;
  size_t NumData() const { return idx.size(); }
  std::vector<Cylinder> Estimate(const std::vector<size_t>& s) const {
    const Eigen::Vector3d p1 = points.col(idx[s[0]]), p2 = points.col(idx[s[1]]);
    const Eigen::Vector3d n1 = normals.col(idx[s[0]]).cast<double>().normalized();
    const Eigen::Vector3d n2 = normals.col(idx[s[1]]).cast<double>().normalized();
    Eigen::Vector3d axis = n1.cross(n2);
    const double len = axis.norm();
    if (!(len > 1e-3)) return {};
    axis /= len;
    // Lines p1 + t1 n1 and p2 + t2 n2, projected across the axis: solve
    // t1 n1 - t2 n2 = p2 - p1 in least squares.
    Eigen::Matrix<double, 3, 2> a;
    a.col(0) = n1;
    a.col(1) = -n2;
    const Eigen::Vector3d rhs = (p2 - p1) - axis * axis.dot(p2 - p1);
    const Eigen::Vector2d t = a.colPivHouseholderQr().solve(rhs);
    Cylinder c;
    c.axis = axis;
    c.point = p1 + t(0) * n1;
    const double r1 = std::abs(t(0)), r2 = std::abs(t(1));
    c.radius = 0.5 * (r1 + r2);
    if (!(c.radius > 0) || !std::isfinite(c.radius)) return {};
    return {c};
  }
  void SquaredResiduals(const Cylinder& m, std::vector<double>* out) const {
    out->resize(idx.size());
    for (size_t k = 0; k < idx.size(); ++k) {
      const double d = CylinderDistance(m, points.col(idx[k]));
      (*out)[k] = d * d;
    }
  }
};

geometry::RansacOptions ToRansac(const PrimitiveRansacOptions& o) {
  geometry::RansacOptions r;
  r.max_error = o.distance;
  r.max_iterations = o.max_iterations;
  r.confidence = o.confidence;
  r.seed = o.seed;
  r.local_optimization = false;  // refined once on the final inliers
  return r;
}

template <typename Shape, typename DistanceFn>
void CollectInliers(const Eigen::Matrix3Xd& points, const std::vector<int>& idx, double distance,
                    DistanceFn dist, PrimitiveFit<Shape>* fit) {
  fit->inliers.clear();
  double sum2 = 0;
  for (int i : idx) {
    const double d = dist(points.col(i));
    if (std::abs(d) <= distance) {
      fit->inliers.push_back(i);
      sum2 += d * d;
    }
  }
  fit->rms = fit->inliers.empty() ? 0 : std::sqrt(sum2 / static_cast<double>(fit->inliers.size()));
}

Cylinder RefineCylinder(const Eigen::Matrix3Xd& points, const std::vector<int>& idx, Cylinder c) {
  Eigen::VectorXd x(7);
  x << c.point, c.axis, c.radius;
  Refine(
      &x, idx.size(),
      [&](const Eigen::VectorXd& v, Eigen::VectorXd* r) {
        Cylinder t{v.head<3>(), v.segment<3>(3).normalized(), v(6)};
        for (size_t k = 0; k < idx.size(); ++k) (*r)(static_cast<Eigen::Index>(k)) = CylinderDistance(t, points.col(idx[k]));
      },
      [](Eigen::VectorXd* v) { v->segment<3>(3).normalize(); });
  Cylinder out{x.head<3>(), x.segment<3>(3).normalized(), std::abs(x(6))};
  // Move the axis point to the foot of the centroid, a canonical choice.
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (int i : idx) centroid += points.col(i);
  centroid /= std::max<size_t>(1, idx.size());
  out.point += out.axis * out.axis.dot(centroid - out.point);
  return out;
}

}  // namespace

Status PrimitiveRansacOptions::Check() const {
  if (!(distance > 0) || !std::isfinite(distance)) {
    return InvalidArgument("primitive distance: expected a finite number > 0, got " + Num(distance));
  }
  if (max_iterations < 1) {
    return InvalidArgument("primitive max_iterations: expected an integer >= 1, got " +
                           std::to_string(max_iterations));
  }
  if (!(confidence > 0 && confidence <= 1)) {
    return InvalidArgument("primitive confidence: expected a number in (0, 1], got " +
                           Num(confidence));
  }
  return Status::Ok();
}

double SphereDistance(const Sphere& s, const Eigen::Vector3d& p) {
  return (p - s.center).norm() - s.radius;
}

double CylinderDistance(const Cylinder& c, const Eigen::Vector3d& p) {
  const Eigen::Vector3d q = p - c.point;
  return (q - c.axis * c.axis.dot(q)).norm() - c.radius;
}

StatusOr<Biquadratic> FitBiquadratic(const Eigen::Matrix3Xd& points,
                                     const std::vector<int>& indices) {
  const std::vector<int> idx = AllOr(points, indices);
  if (idx.size() < 6) {
    return FailedPrecondition("biquadratic fit: needs at least 6 points, got " +
                              std::to_string(idx.size()));
  }
  // Centre and scale x, y for conditioning, then map the coefficients back.
  double mx = 0, my = 0;
  for (int i : idx) mx += points(0, i), my += points(1, i);
  mx /= static_cast<double>(idx.size());
  my /= static_cast<double>(idx.size());
  double s = 0;
  for (int i : idx) s = std::max({s, std::abs(points(0, i) - mx), std::abs(points(1, i) - my)});
  if (!(s > 0)) return FailedPrecondition("biquadratic fit: all points share one (x, y)");
  Eigen::MatrixXd a(idx.size(), 6);
  Eigen::VectorXd z(idx.size());
  for (size_t k = 0; k < idx.size(); ++k) {
    const double x = (points(0, idx[k]) - mx) / s, y = (points(1, idx[k]) - my) / s;
    a.row(static_cast<Eigen::Index>(k)) << 1, x, y, x * x, x * y, y * y;
    z(static_cast<Eigen::Index>(k)) = points(2, idx[k]);
  }
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(a);
  if (qr.rank() < 6) {
    return FailedPrecondition("biquadratic fit: the points do not determine a quadratic (collinear "
                              "or too few distinct positions)");
  }
  const Eigen::Matrix<double, 6, 1> b = qr.solve(z);
  // z = b0 + b1 X + b2 Y + b3 X^2 + b4 X Y + b5 Y^2 with X = (x - mx)/s, Y = (y - my)/s.
  const double is = 1 / s;
  const double c3 = b(3) * is * is, c4 = b(4) * is * is, c5 = b(5) * is * is;
  const double c1 = b(1) * is, c2 = b(2) * is;
  Biquadratic q;
  q.a(3) = c3;
  q.a(4) = c4;
  q.a(5) = c5;
  q.a(1) = c1 - 2 * c3 * mx - c4 * my;
  q.a(2) = c2 - 2 * c5 * my - c4 * mx;
  q.a(0) = b(0) - c1 * mx - c2 * my + c3 * mx * mx + c4 * mx * my + c5 * my * my;
  q.rms = std::sqrt((a * b - z).squaredNorm() / static_cast<double>(idx.size()));
  return q;
}

StatusOr<Sphere> FitSphere(const Eigen::Matrix3Xd& points, const std::vector<int>& indices) {
  const std::vector<int> idx = AllOr(points, indices);
  if (idx.size() < 4) {
    return FailedPrecondition("sphere fit: needs at least 4 points, got " + std::to_string(idx.size()));
  }
  Eigen::MatrixXd a(idx.size(), 4);
  Eigen::VectorXd b(idx.size());
  for (size_t k = 0; k < idx.size(); ++k) {
    const Eigen::Vector3d p = points.col(idx[k]);
    a.row(static_cast<Eigen::Index>(k)) << p.x(), p.y(), p.z(), 1.0;
    b(static_cast<Eigen::Index>(k)) = -p.squaredNorm();
  }
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(a);
  if (qr.rank() < 4) return FailedPrecondition("sphere fit: the points are coplanar");
  const Eigen::Vector4d c = qr.solve(b);
  Sphere s;
  s.center = -0.5 * c.head<3>();
  s.radius = std::sqrt(std::max(0.0, s.center.squaredNorm() - c(3)));
  Eigen::VectorXd x(4);
  x << s.center, s.radius;
  Refine(
      &x, idx.size(),
      [&](const Eigen::VectorXd& v, Eigen::VectorXd* r) {
        const Sphere t{v.head<3>(), v(3)};
        for (size_t k = 0; k < idx.size(); ++k) (*r)(static_cast<Eigen::Index>(k)) = SphereDistance(t, points.col(idx[k]));
      },
      [](Eigen::VectorXd*) {});
  s.center = x.head<3>();
  s.radius = std::abs(x(3));
  return s;
}

StatusOr<PrimitiveFit<Sphere>> RansacSphere(const PointSet& points,
                                            const PrimitiveRansacOptions& options) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  const std::vector<int> idx = AllOr(points.positions, {});
  if (idx.size() < 4) {
    return FailedPrecondition("sphere RANSAC: needs at least 4 finite points, got " +
                              std::to_string(idx.size()));
  }
  const auto r = geometry::RunRansac(SphereEstimator{points.positions, idx}, ToRansac(options));
  if (!r.report.success) return FailedPrecondition("sphere RANSAC: no sphere found");
  PrimitiveFit<Sphere> fit;
  fit.trials = r.report.num_trials;
  fit.shape = r.model;
  auto dist = [&](const Eigen::Vector3d& p) { return SphereDistance(fit.shape, p); };
  CollectInliers(points.positions, idx, options.distance, dist, &fit);
  if (fit.inliers.size() >= 4) {
    StatusOr<Sphere> refined = FitSphere(points.positions, fit.inliers);
    if (refined.ok()) fit.shape = *refined;
    CollectInliers(points.positions, idx, options.distance, dist, &fit);
  }
  return fit;
}

StatusOr<PrimitiveFit<Cylinder>> RansacCylinder(const PointSet& points,
                                                const PrimitiveRansacOptions& options) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  if (!points.HasNormals()) {
    return FailedPrecondition("cylinder RANSAC: needs normals (run the normals stage first)");
  }
  std::vector<int> idx;
  for (int i = 0; i < static_cast<int>(points.size()); ++i) {
    if (points.positions.col(i).allFinite() && points.normals.col(i).allFinite()) idx.push_back(i);
  }
  if (idx.size() < 5) {
    return FailedPrecondition("cylinder RANSAC: needs at least 5 points with normals, got " +
                              std::to_string(idx.size()));
  }
  const auto r = geometry::RunRansac(CylinderEstimator{points.positions, points.normals, idx},
                                     ToRansac(options));
  if (!r.report.success) return FailedPrecondition("cylinder RANSAC: no cylinder found");
  PrimitiveFit<Cylinder> fit;
  fit.trials = r.report.num_trials;
  fit.shape = r.model;
  auto dist = [&](const Eigen::Vector3d& p) { return CylinderDistance(fit.shape, p); };
  CollectInliers(points.positions, idx, options.distance, dist, &fit);
  if (fit.inliers.size() >= 5) {
    fit.shape = RefineCylinder(points.positions, fit.inliers, fit.shape);
    CollectInliers(points.positions, idx, options.distance, dist, &fit);
  }
  return fit;
}

}  // namespace percept::cloud
