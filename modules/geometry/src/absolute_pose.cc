// Absolute pose: P3P (Lambda Twist), EPnP, the Levenberg-Marquardt pose
// refinement and the LO-RANSAC estimator around P3P.
#include "percept/geometry/absolute_pose.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <sstream>
#include <string>
#include <utility>
#include "projection_jacobian.h"

namespace percept::geometry {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kInf = std::numeric_limits<double>::infinity();
using internal::kMinDepth;
using internal::Matrix23;
using internal::ProjectWithJacobian;

std::string FormatValue(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

bool IsFinite(const Eigen::Vector2d& p) { return p.allFinite(); }
bool IsFinite(const Eigen::Vector3d& p) { return p.allFinite(); }

Eigen::Matrix3d Adjugate(const Eigen::Matrix3d& m) {
  Eigen::Matrix3d a;
  a(0, 0) = m(1, 1) * m(2, 2) - m(1, 2) * m(2, 1);
  a(0, 1) = m(0, 2) * m(2, 1) - m(0, 1) * m(2, 2);
  a(0, 2) = m(0, 1) * m(1, 2) - m(0, 2) * m(1, 1);
  a(1, 0) = m(1, 2) * m(2, 0) - m(1, 0) * m(2, 2);
  a(1, 1) = m(0, 0) * m(2, 2) - m(0, 2) * m(2, 0);
  a(1, 2) = m(0, 2) * m(1, 0) - m(0, 0) * m(1, 2);
  a(2, 0) = m(1, 0) * m(2, 1) - m(1, 1) * m(2, 0);
  a(2, 1) = m(0, 1) * m(2, 0) - m(0, 0) * m(2, 1);
  a(2, 2) = m(0, 0) * m(1, 1) - m(0, 1) * m(1, 0);
  return a;
}

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

Eigen::Quaterniond ExpRotation(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (!(angle > 0.0)) return Eigen::Quaterniond::Identity();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, w / angle));
}

// Real roots of c3 x^3 + c2 x^2 + c1 x + c0, polished by Newton's method.
// A vanishing leading coefficient lowers the degree.
std::vector<double> RealCubicRoots(double c3, double c2, double c1, double c0) {
  std::vector<double> roots;
  const double scale =
      std::max({std::abs(c3), std::abs(c2), std::abs(c1), std::abs(c0)});
  if (!(scale > 0.0) || !std::isfinite(scale)) return roots;
  c3 /= scale;
  c2 /= scale;
  c1 /= scale;
  c0 /= scale;
  if (std::abs(c3) < 1e-12) {
    if (std::abs(c2) < 1e-12) {
      if (std::abs(c1) > 0.0) roots.push_back(-c0 / c1);
      return roots;
    }
    const double disc = c1 * c1 - 4.0 * c2 * c0;
    if (disc < 0.0) return roots;
    const double q = -0.5 * (c1 + std::copysign(std::sqrt(disc), c1));
    roots.push_back(q / c2);
    if (q != 0.0) roots.push_back(c0 / q);
    return roots;
  }
  const double a = c2 / c3, b = c1 / c3, c = c0 / c3;
  // x = y - a/3: y^3 + p y + q = 0.
  const double p = b - a * a / 3.0;
  const double q = 2.0 * a * a * a / 27.0 - a * b / 3.0 + c;
  const double disc = 0.25 * q * q + p * p * p / 27.0;
  if (disc > 0.0) {
    const double u = std::cbrt(-0.5 * q - std::copysign(std::sqrt(disc), q));
    const double y = u != 0.0 ? u - p / (3.0 * u) : 0.0;
    roots.push_back(y - a / 3.0);
  } else {
    const double r = std::sqrt(std::max(0.0, -p / 3.0));
    if (r == 0.0) {
      roots.push_back(-a / 3.0);
    } else {
      const double cos_arg = std::clamp(-0.5 * q / (r * r * r), -1.0, 1.0);
      const double phi = std::acos(cos_arg) / 3.0;
      for (int k = 0; k < 3; ++k)
        roots.push_back(2.0 * r * std::cos(phi - 2.0 * kPi * k / 3.0) -
                        a / 3.0);
    }
  }
  for (double& x : roots) {
    for (int iter = 0; iter < 4; ++iter) {
      const double f = ((x + a) * x + b) * x + c;
      const double df = (3.0 * x + 2.0 * a) * x + b;
      if (df == 0.0) break;
      const double next = x - f / df;
      const double f_next = ((next + a) * next + b) * next + c;
      if (!(std::abs(f_next) < std::abs(f))) break;
      x = next;
    }
  }
  return roots;
}

// R, t minimising sum |dst_i - (R src_i + t)|^2 (Kabsch). False when the
// points do not fix a rotation (fewer than 3 non-collinear points).
bool RigidFromPoints(const std::vector<Eigen::Vector3d>& src,
                     const std::vector<Eigen::Vector3d>& dst, Rigid3* out) {
  const size_t n = src.size();
  if (n < 3 || dst.size() != n) return false;
  Eigen::Vector3d src_mean = Eigen::Vector3d::Zero();
  Eigen::Vector3d dst_mean = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    src_mean += src[i];
    dst_mean += dst[i];
  }
  src_mean /= static_cast<double>(n);
  dst_mean /= static_cast<double>(n);
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < n; ++i)
    H += (dst[i] - dst_mean) * (src[i] - src_mean).transpose();
  if (!H.allFinite()) return false;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(
      H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d& s = svd.singularValues();
  if (!(s(1) > 1e-12 * s(0))) return false;
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0)
    D(2, 2) = -1.0;
  const Eigen::Matrix3d R = svd.matrixU() * D * svd.matrixV().transpose();
  out->rotation = Eigen::Quaterniond(R).normalized();
  out->translation = dst_mean - R * src_mean;
  return out->rotation.coeffs().allFinite() && out->translation.allFinite();
}

// Squared pixel reprojection error; +inf behind the camera or non-finite.
double SquaredReprojectionError(const Camera& camera, const Rigid3& pose,
                                const Eigen::Vector3d& point,
                                const Eigen::Vector2d& pixel) {
  const Eigen::Vector3d xc = pose * point;
  if (!(xc.z() > kMinDepth)) return kInf;
  Eigen::Vector2d projected;
  if (!Project(camera.model, camera.params.data(), xc.data(), projected.data()))
    return kInf;
  const double e2 = (projected - pixel).squaredNorm();
  return std::isfinite(e2) ? e2 : kInf;
}

std::vector<int> FocalIndices(CameraModelId model) {
  switch (model) {
    case CameraModelId::kPinhole:
    case CameraModelId::kOpenCV:
      return {0, 1};
    default:
      return {0};
  }
}

Status CheckCamera(const Camera& camera) {
  const Status status = camera.Check();
  if (!status.ok()) return InvalidArgument("camera: " + status.message());
  for (double p : camera.params) {
    if (!std::isfinite(p))
      return InvalidArgument("camera: parameters must be finite, got " +
                             FormatValue(p));
  }
  if (!(camera.MeanFocal() > 0.0))
    return InvalidArgument("camera: the focal length must be > 0, got " +
                           FormatValue(camera.MeanFocal()));
  return Status::Ok();
}

// --- P3P
// ----------------------------------------------------------------------

// One depth triple, refined by Gauss-Newton on the three distance equations
// l_i^2 + l_j^2 - 2 b_ij l_i l_j = a_ij.
void RefineDepths(const Eigen::Vector3d& b, const Eigen::Vector3d& a,
                  Eigen::Vector3d* lambda) {
  // b, a: (12, 13, 23).
  const auto residual = [&](const Eigen::Vector3d& l) {
    return Eigen::Vector3d(
        l(0) * l(0) + l(1) * l(1) - 2.0 * b(0) * l(0) * l(1) - a(0),
        l(0) * l(0) + l(2) * l(2) - 2.0 * b(1) * l(0) * l(2) - a(1),
        l(1) * l(1) + l(2) * l(2) - 2.0 * b(2) * l(1) * l(2) - a(2));
  };
  Eigen::Vector3d l = *lambda;
  Eigen::Vector3d r = residual(l);
  double cost = r.squaredNorm();
  for (int iter = 0; iter < 8 && cost > 0.0; ++iter) {
    Eigen::Matrix3d J;
    J << 2.0 * (l(0) - b(0) * l(1)), 2.0 * (l(1) - b(0) * l(0)), 0.0,
        2.0 * (l(0) - b(1) * l(2)), 0.0, 2.0 * (l(2) - b(1) * l(0)), 0.0,
        2.0 * (l(1) - b(2) * l(2)), 2.0 * (l(2) - b(2) * l(1));
    const Eigen::FullPivLU<Eigen::Matrix3d> lu(J);
    if (!lu.isInvertible()) break;
    const Eigen::Vector3d next = l - lu.solve(r);
    const Eigen::Vector3d r_next = residual(next);
    const double cost_next = r_next.squaredNorm();
    if (!(cost_next < cost)) break;
    l = next;
    r = r_next;
    cost = cost_next;
  }
  *lambda = l;
}

}  // namespace

std::vector<Rigid3> P3P(const std::array<Eigen::Vector3d, 3>& bearings,
                        const std::array<Eigen::Vector3d, 3>& points) {
  std::vector<Rigid3> solutions;
  std::array<Eigen::Vector3d, 3> y;
  for (int i = 0; i < 3; ++i) {
    if (!IsFinite(bearings[i]) || !IsFinite(points[i])) return solutions;
    const double norm = bearings[i].norm();
    if (!(norm > 0.0)) return solutions;
    y[i] = bearings[i] / norm;
  }
  // Scale-normalized world geometry: the depths scale with it.
  const Eigen::Vector3d centroid = (points[0] + points[1] + points[2]) / 3.0;
  const double scale =
      std::max({(points[0] - centroid).norm(), (points[1] - centroid).norm(),
                (points[2] - centroid).norm()});
  if (!(scale > 0.0)) return solutions;
  std::array<Eigen::Vector3d, 3> x;
  for (int i = 0; i < 3; ++i) x[i] = (points[i] - centroid) / scale;
  // Collinear world points or (nearly) parallel bearings: no unique pose.
  const double area = (x[1] - x[0]).cross(x[2] - x[0]).norm();
  if (!(area > 1e-10)) return solutions;
  for (int i = 0; i < 3; ++i) {
    for (int j = i + 1; j < 3; ++j) {
      if (!(y[i].cross(y[j]).norm() > 1e-12)) return solutions;
    }
  }

  // Depths l_i: |l_i y_i - l_j y_j|^2 = |x_i - x_j|^2, quadratic forms
  // l^T M_ij l = a_ij.
  const Eigen::Vector3d b(y[0].dot(y[1]), y[0].dot(y[2]), y[1].dot(y[2]));
  const Eigen::Vector3d a((x[0] - x[1]).squaredNorm(),
                          (x[0] - x[2]).squaredNorm(),
                          (x[1] - x[2]).squaredNorm());
  Eigen::Matrix3d M12, M13, M23;
  M12 << 1.0, -b(0), 0.0, -b(0), 1.0, 0.0, 0.0, 0.0, 0.0;
  M13 << 1.0, 0.0, -b(1), 0.0, 0.0, 0.0, -b(1), 0.0, 1.0;
  M23 << 0.0, 0.0, 0.0, 0.0, 1.0, -b(2), 0.0, -b(2), 1.0;
  // Homogeneous: l^T D1 l = 0 and l^T D2 l = 0.
  const Eigen::Matrix3d D1 = a(2) * M12 - a(0) * M23;
  const Eigen::Matrix3d D2 = a(2) * M13 - a(1) * M23;

  // A singular member D0 = D1 + g D2 of the pencil is a pair of planes
  // through the origin (it must be indefinite): det(D1 + g D2) = 0 is a
  // cubic in g. Of its real roots keep the best-conditioned D0.
  const double c3 = D2.determinant();
  const double c2 = (Adjugate(D2) * D1).trace();
  const double c1 = (Adjugate(D1) * D2).trace();
  const double c0 = D1.determinant();
  struct Candidate {
    Eigen::Matrix3d D0, other;
  };
  std::vector<Candidate> candidates;
  for (double g : RealCubicRoots(c3, c2, c1, c0)) {
    if (!std::isfinite(g)) continue;
    // Intersect with whichever pencil end D0 is least like.
    candidates.push_back({D1 + g * D2, std::abs(g) >= 1.0 ? D1 : D2});
  }
  const double c_scale =
      std::max({std::abs(c3), std::abs(c2), std::abs(c1), std::abs(c0)});
  if (std::abs(c3) < 1e-12 * c_scale) candidates.push_back({D2, D1});  // g=inf

  double best_quality = -1.0;
  Eigen::Vector3d best_e0, best_ea, best_eb;
  double best_s = 0.0;
  bool best_indefinite = false;
  const Eigen::Matrix3d* best_other = nullptr;
  for (const Candidate& c : candidates) {
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(c.D0);
    if (eig.info() != Eigen::Success) continue;
    int order[3] = {0, 1, 2};
    const Eigen::Vector3d& ev = eig.eigenvalues();
    std::sort(order, order + 3,
              [&](int i, int j) { return std::abs(ev(i)) < std::abs(ev(j)); });
    const double s0 = ev(order[0]), sb = ev(order[1]), sa = ev(order[2]);
    if (!(std::abs(sa) > 0.0)) continue;
    const bool indefinite = sa * sb < 0.0;
    // Well separated from the null eigenvalue and (if indefinite) not close
    // to a double plane.
    const double quality =
        (std::abs(sb) - std::abs(s0)) / std::abs(sa) + (indefinite ? 2.0 : 0.0);
    if (quality > best_quality) {
      best_quality = quality;
      best_e0 = eig.eigenvectors().col(order[0]);
      best_ea = eig.eigenvectors().col(order[2]);
      best_eb = eig.eigenvectors().col(order[1]);
      best_s = indefinite ? std::sqrt(-sb / sa) : 0.0;
      best_indefinite = indefinite;
      best_other = &c.other;
    }
  }
  if (best_other == nullptr) return solutions;

  // Depth directions: on each plane n^T l = 0 (n = e_a -+ s e_b, both
  // contain e_0), l = alpha e0 + beta v meets l^T other l = 0 in 0 or 2
  // lines. A positive semidefinite D0 leaves only l ~ e0.
  std::vector<Eigen::Vector3d> directions;
  if (!best_indefinite) {
    directions.push_back(best_e0);
  } else {
    for (int sign = -1; sign <= 1; sign += 2) {
      const Eigen::Vector3d n = best_ea + sign * best_s * best_eb;
      const Eigen::Vector3d v = n.cross(best_e0).normalized();
      const Eigen::Matrix3d& O = *best_other;
      const double q00 = best_e0.dot(O * best_e0);
      const double q01 = best_e0.dot(O * v);
      const double q11 = v.dot(O * v);
      double disc = q01 * q01 - q00 * q11;
      const double disc_scale = q01 * q01 + std::abs(q00 * q11);
      if (disc < 0.0) {
        if (disc > -1e-10 * disc_scale) {
          disc = 0.0;
        } else {
          continue;
        }
      }
      const double root = std::sqrt(disc);
      const double big = std::max(std::abs(q00), std::abs(q11));
      if (!(big > 1e-14 * std::abs(q01))) {  // q01 alpha beta = 0
        directions.push_back(best_e0);
        directions.push_back(v);
        continue;
      }
      // Stable roots of the homogeneous quadratic in the larger pivot.
      const double w = -(q01 + std::copysign(root, q01));  // |w| >= |q01|
      if (std::abs(q00) >= std::abs(q11)) {
        // q00 t^2 + 2 q01 t + q11 = 0, t = alpha / beta.
        const double t1 = w / q00;
        directions.push_back(t1 * best_e0 + v);
        if (w != 0.0) directions.push_back((q11 / w) * best_e0 + v);
      } else {
        // q11 t^2 + 2 q01 t + q00 = 0, t = beta / alpha.
        const double t1 = w / q11;
        directions.push_back(best_e0 + t1 * v);
        if (w != 0.0) directions.push_back(best_e0 + (q00 / w) * v);
      }
    }
  }

  const Eigen::Matrix3d M_sum = M12 + M13 + M23;
  const double a_sum = a.sum();
  std::vector<Eigen::Vector3d> world(points.begin(), points.end());
  for (const Eigen::Vector3d& d : directions) {
    const double denom = d.dot(M_sum * d);
    if (!(denom > 0.0)) continue;
    Eigen::Vector3d lambda = std::sqrt(a_sum / denom) * d;
    if (lambda.sum() < 0.0) lambda = -lambda;
    if (!(lambda.minCoeff() > 0.0)) continue;
    RefineDepths(b, a, &lambda);
    if (!(lambda.minCoeff() > 0.0) || !lambda.allFinite()) continue;
    std::vector<Eigen::Vector3d> cam(3);
    for (int i = 0; i < 3; ++i) cam[i] = (lambda(i) * scale) * y[i];
    Rigid3 pose;
    if (!RigidFromPoints(world, cam, &pose)) continue;
    solutions.push_back(pose);
  }
  return solutions;
}

// --- EPnP
// ---------------------------------------------------------------------

bool EPnP(const std::vector<Eigen::Vector2d>& normalized,
          const std::vector<Eigen::Vector3d>& points, Rigid3* cam_from_world) {
  const size_t n = points.size();
  if (n < 4 || normalized.size() != n || cam_from_world == nullptr)
    return false;
  for (size_t i = 0; i < n; ++i)
    if (!IsFinite(points[i]) || !IsFinite(normalized[i])) return false;

  // Control points: the centroid and the principal axes scaled by their
  // standard deviations (3 control points when the scene is planar).
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : points) centroid += p;
  centroid /= static_cast<double>(n);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& p : points)
    cov += (p - centroid) * (p - centroid).transpose();
  cov /= static_cast<double>(n);
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> pca(cov);
  if (pca.info() != Eigen::Success) return false;
  const Eigen::Vector3d& var = pca.eigenvalues();                   // ascending
  if (!(var(2) > 0.0) || !(var(1) > 1e-12 * var(2))) return false;  // collinear
  const bool planar = !(var(0) > 1e-10 * var(2));
  const int K = planar ? 3 : 4;
  std::vector<Eigen::Vector3d> control_world(K);
  control_world[0] = centroid;
  for (int k = 1; k < K; ++k) {
    const int axis = 3 - k;  // largest first
    control_world[k] =
        centroid + std::sqrt(var(axis)) * pca.eigenvectors().col(axis);
  }
  // Barycentric coordinates alpha (n x K, rows summing to 1).
  Eigen::MatrixXd alpha(n, K);
  for (size_t i = 0; i < n; ++i) {
    double sum = 0.0;
    for (int k = 1; k < K; ++k) {
      const int axis = 3 - k;
      alpha(i, k) = pca.eigenvectors().col(axis).dot(points[i] - centroid) /
                    std::sqrt(var(axis));
      sum += alpha(i, k);
    }
    alpha(i, 0) = 1.0 - sum;
  }
  // M c = 0 for the stacked camera-frame control points c (3K).
  const int dim = 3 * K;
  Eigen::MatrixXd MtM = Eigen::MatrixXd::Zero(dim, dim);
  {
    Eigen::MatrixXd M(2 * n, dim);
    M.setZero();
    for (size_t i = 0; i < n; ++i) {
      for (int k = 0; k < K; ++k) {
        const double al = alpha(i, k);
        M(2 * i, 3 * k) = al;
        M(2 * i, 3 * k + 2) = -al * normalized[i].x();
        M(2 * i + 1, 3 * k + 1) = al;
        M(2 * i + 1, 3 * k + 2) = -al * normalized[i].y();
      }
    }
    MtM.noalias() = M.transpose() * M;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> kernel_eig(MtM);
  if (kernel_eig.info() != Eigen::Success) return false;
  // Kernel basis: eigenvectors of the K smallest eigenvalues.
  const Eigen::MatrixXd V = kernel_eig.eigenvectors().leftCols(K);

  // Distance constraints between control points.
  std::vector<std::pair<int, int>> pairs;
  for (int i = 0; i < K; ++i)
    for (int j = i + 1; j < K; ++j) pairs.emplace_back(i, j);
  const int num_pairs = static_cast<int>(pairs.size());
  Eigen::VectorXd dc2(num_pairs);
  // dv[p] (3 x K): difference of the two control points of pair p in each
  // kernel vector.
  std::vector<Eigen::MatrixXd> dv(num_pairs, Eigen::MatrixXd(3, K));
  for (int p = 0; p < num_pairs; ++p) {
    const auto [i, j] = pairs[p];
    dc2(p) = (control_world[i] - control_world[j]).squaredNorm();
    for (int k = 0; k < K; ++k)
      dv[p].col(k) = V.col(k).segment<3>(3 * i) - V.col(k).segment<3>(3 * j);
  }

  // Linearizations for N = 1, 2 (and 3 when K = 4) kernel vectors.
  std::vector<Eigen::VectorXd> initial;
  {
    Eigen::VectorXd beta = Eigen::VectorXd::Zero(K);
    double num = 0.0, den = 0.0;
    for (int p = 0; p < num_pairs; ++p) {
      const double l = dv[p].col(0).norm();
      num += l * std::sqrt(dc2(p));
      den += l * l;
    }
    if (den > 0.0) {
      beta(0) = num / den;
      initial.push_back(beta);
    }
  }
  // Linear least squares on a subset of the products beta_k beta_m (each
  // pair equation is linear in them), then beta from the pivot with the
  // largest solved square: beta_p = sqrt(B_pp), beta_j = B_jp / beta_p.
  const auto linearize = [&](const std::vector<std::pair<int, int>>& products,
                             int N) {
    const int num_products = static_cast<int>(products.size());
    Eigen::MatrixXd L(num_pairs, num_products);
    for (int p = 0; p < num_pairs; ++p) {
      for (int c = 0; c < num_products; ++c) {
        const auto [k, m] = products[c];
        const double d = dv[p].col(k).dot(dv[p].col(m));
        L(p, c) = k == m ? d : 2.0 * d;
      }
    }
    const Eigen::VectorXd prod = L.colPivHouseholderQr().solve(dc2);
    if (!prod.allFinite()) return;
    Eigen::MatrixXd B = Eigen::MatrixXd::Constant(
        N, N, std::numeric_limits<double>::quiet_NaN());
    for (int c = 0; c < num_products; ++c) {
      const auto [k, m] = products[c];
      B(k, m) = B(m, k) = prod(c);
    }
    int pivot = -1;
    for (int k = 0; k < N; ++k) {
      if (!(B(k, k) > 0.0)) continue;
      bool complete = true;
      for (int j = 0; j < N; ++j) complete = complete && std::isfinite(B(j, k));
      if (complete && (pivot < 0 || B(k, k) > B(pivot, pivot))) pivot = k;
    }
    if (pivot < 0) return;
    Eigen::VectorXd beta = Eigen::VectorXd::Zero(K);
    beta(pivot) = std::sqrt(B(pivot, pivot));
    for (int j = 0; j < N; ++j)
      if (j != pivot) beta(j) = B(j, pivot) / beta(pivot);
    initial.push_back(beta);
  };
  // N = 2: all three products.
  linearize({{0, 0}, {0, 1}, {1, 1}}, 2);
  // All betas through the first one: beta_0 beta_k.
  {
    std::vector<std::pair<int, int>> first;
    for (int k = 0; k < K; ++k) first.emplace_back(0, k);
    linearize(first, K);
  }
  if (K == 4) {
    // N = 3: without beta_2^2 (over-determined), and all six products.
    linearize({{0, 0}, {0, 1}, {1, 1}, {0, 2}, {1, 2}}, 3);
    linearize({{0, 0}, {0, 1}, {1, 1}, {0, 2}, {1, 2}, {2, 2}}, 3);
  }

  const std::vector<Eigen::Vector3d>& world = points;
  double best_error = kInf;
  Rigid3 best_pose;
  // The pose of one beta (camera-frame control points V beta, points in
  // front of the camera) and its reprojection error; keeps the best.
  const auto consider = [&](const Eigen::VectorXd& beta) {
    const Eigen::VectorXd c = V * beta;
    std::vector<Eigen::Vector3d> cam(n);
    double mean_depth = 0.0;
    for (size_t i = 0; i < n; ++i) {
      cam[i].setZero();
      for (int k = 0; k < K; ++k) cam[i] += alpha(i, k) * c.segment<3>(3 * k);
      mean_depth += cam[i].z();
    }
    if (mean_depth < 0.0)
      for (Eigen::Vector3d& q : cam) q = -q;
    Rigid3 pose;
    if (!RigidFromPoints(world, cam, &pose)) return;
    double error = 0.0;
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d q = pose * world[i];
      if (!(q.z() > kMinDepth)) return;
      error += (q.head<2>() / q.z() - normalized[i]).squaredNorm();
    }
    if (error < best_error) {
      best_error = error;
      best_pose = pose;
    }
  };
  // Gauss-Newton on all K betas: |sum_k beta_k dv_k|^2 = dc^2 per pair.
  const auto residuals = [&](const Eigen::VectorXd& bt, Eigen::VectorXd* r,
                             Eigen::MatrixXd* J) {
    r->resize(num_pairs);
    if (J) J->resize(num_pairs, K);
    for (int p = 0; p < num_pairs; ++p) {
      const Eigen::Vector3d d = dv[p] * bt;
      (*r)(p) = d.squaredNorm() - dc2(p);
      if (J) J->row(p) = 2.0 * (d.transpose() * dv[p]);
    }
  };
  // Both the linearized and the polished betas are candidates: with noise
  // the distance constraints' minimum is not always the best pose.
  for (Eigen::VectorXd beta : initial) {
    consider(beta);
    Eigen::VectorXd r;
    Eigen::MatrixXd J;
    residuals(beta, &r, &J);
    double cost = r.squaredNorm();
    for (int iter = 0; iter < 10; ++iter) {
      const Eigen::VectorXd step = J.colPivHouseholderQr().solve(-r);
      if (!step.allFinite()) break;
      const Eigen::VectorXd next = beta + step;
      Eigen::VectorXd r_next;
      residuals(next, &r_next, nullptr);
      const double cost_next = r_next.squaredNorm();
      if (!(cost_next < cost)) break;
      beta = next;
      cost = cost_next;
      residuals(beta, &r, &J);
    }
    consider(beta);
  }
  if (!std::isfinite(best_error)) return false;
  *cam_from_world = best_pose;
  return true;
}

// --- Refinement
// -----------------------------------------------------------------

bool RefineAbsolutePose(const std::vector<Eigen::Vector2d>& pixels,
                        const std::vector<Eigen::Vector3d>& points,
                        const std::vector<bool>& mask,
                        const PoseRefineOptions& options, Camera* camera,
                        Rigid3* cam_from_world) {
  if (camera == nullptr || cam_from_world == nullptr) return false;
  const size_t n = points.size();
  if (pixels.size() != n || mask.size() != n) return false;
  if (!CheckCamera(*camera).ok()) return false;
  if (!cam_from_world->rotation.coeffs().allFinite() ||
      !cam_from_world->translation.allFinite() ||
      !(cam_from_world->rotation.norm() > 0.0))
    return false;
  const bool with_focal = options.refine_focal_length;
  const int num_unknowns = with_focal ? 7 : 6;
  const double huber = options.huber_px;

  Rigid3 pose(cam_from_world->rotation.normalized(),
              cam_from_world->translation);
  std::vector<size_t> used;
  for (size_t i = 0; i < n; ++i) {
    if (!mask[i] || !IsFinite(points[i]) || !IsFinite(pixels[i])) continue;
    if ((pose * points[i]).z() > kMinDepth) used.push_back(i);
  }
  if (used.size() < (with_focal ? 4u : 3u)) return false;

  using MatrixN = Eigen::Matrix<double, 7, 7>;
  using VectorN = Eigen::Matrix<double, 7, 1>;
  // Cost (and, with JtJ, the IRLS normal equations) at (pose, cam); false
  // when a used point is behind the camera.
  const auto evaluate = [&](const Rigid3& p, const Camera& cam, double* cost,
                            MatrixN* JtJ, VectorN* Jtr) {
    double total = 0.0;
    if (JtJ) {
      JtJ->setZero();
      Jtr->setZero();
    }
    const Eigen::Matrix3d R = p.rotation.toRotationMatrix();
    for (size_t i : used) {
      const Eigen::Vector3d rx = R * points[i];
      const Eigen::Vector3d xc = rx + p.translation;
      if (!(xc.z() > kMinDepth)) return false;
      Eigen::Vector2d projected, d_focal;
      Matrix23 d_xc;
      ProjectWithJacobian(cam, xc, &projected, &d_xc, &d_focal);
      const Eigen::Vector2d r = projected - pixels[i];
      const double e2 = r.squaredNorm();
      if (!std::isfinite(e2)) return false;
      double weight = 1.0;
      if (huber > 0.0 && e2 > huber * huber) {
        const double e = std::sqrt(e2);
        weight = huber / e;
        total += 2.0 * huber * e - huber * huber;
      } else {
        total += e2;
      }
      if (JtJ) {
        Eigen::Matrix<double, 2, 7> J;
        J.leftCols<3>() = -d_xc * Skew(rx);
        J.block<2, 3>(0, 3) = d_xc;
        J.col(6) = with_focal ? d_focal : Eigen::Vector2d::Zero();
        JtJ->noalias() += weight * J.transpose() * J;
        Jtr->noalias() += weight * J.transpose() * r;
      }
    }
    *cost = total;
    return std::isfinite(total);
  };

  Camera cam = *camera;
  const std::vector<int> focal_indices = FocalIndices(cam.model);
  double cost = 0.0;
  MatrixN JtJ;
  VectorN Jtr;
  if (!evaluate(pose, cam, &cost, &JtJ, &Jtr)) return false;
  // Ill-posed: the Jacobi-scaled normal matrix is (numerically) singular.
  {
    const Eigen::MatrixXd A = JtJ.topLeftCorner(num_unknowns, num_unknowns);
    const Eigen::VectorXd diag = A.diagonal();
    if (!(diag.minCoeff() > 0.0)) return false;
    const Eigen::VectorXd inv_sqrt = diag.cwiseSqrt().cwiseInverse();
    const Eigen::MatrixXd S = inv_sqrt.asDiagonal() * A * inv_sqrt.asDiagonal();
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(S);
    if (eig.info() != Eigen::Success) return false;
    if (!(eig.eigenvalues()(0) > 1e-12 * eig.eigenvalues()(num_unknowns - 1)))
      return false;
  }

  double damping = 1e-4;
  for (int iter = 0; iter < options.max_iterations; ++iter) {
    const Eigen::MatrixXd A = JtJ.topLeftCorner(num_unknowns, num_unknowns);
    Eigen::MatrixXd A_damped = A;
    A_damped.diagonal() += damping * A.diagonal();
    const Eigen::VectorXd step = A_damped.ldlt().solve(-Jtr.head(num_unknowns));
    if (!step.allFinite()) break;
    Rigid3 next_pose((ExpRotation(step.head<3>()) * pose.rotation).normalized(),
                     pose.translation + step.segment<3>(3));
    Camera next_cam = cam;
    if (with_focal) {
      const double factor = 1.0 + step(6);
      if (!(factor > 0.0)) {
        damping *= 10.0;
        if (damping > 1e10) break;
        continue;
      }
      for (int k : focal_indices) next_cam.params[k] *= factor;
    }
    double next_cost = 0.0;
    if (evaluate(next_pose, next_cam, &next_cost, nullptr, nullptr) &&
        next_cost < cost) {
      const double decrease = cost - next_cost;
      pose = next_pose;
      cam = std::move(next_cam);
      cost = next_cost;
      damping = std::max(damping / 10.0, 1e-12);
      if (!evaluate(pose, cam, &cost, &JtJ, &Jtr)) break;  // cannot happen
      if (decrease <= 1e-14 * (1.0 + cost)) break;
      if (step.norm() < 1e-14) break;
    } else {
      damping *= 10.0;
      if (damping > 1e10) break;
    }
  }
  *cam_from_world = pose;
  *camera = std::move(cam);
  return true;
}

// --- Robust estimation
// --------------------------------------------------------

namespace {

class AbsolutePoseEstimator {
 public:
  using Model = Rigid3;
  static constexpr int kMinSampleSize = 3;

  AbsolutePoseEstimator(const Camera& camera,
                        const std::vector<Eigen::Vector2d>& pixels,
                        const std::vector<Eigen::Vector3d>& points,
                        const std::vector<Eigen::Vector3d>& bearings,
                        const std::vector<Eigen::Vector2d>& normalized)
      : camera_(camera),
        pixels_(pixels),
        points_(points),
        bearings_(bearings),
        normalized_(normalized) {}

  size_t NumData() const { return points_.size(); }

  std::vector<Model> Estimate(const std::vector<size_t>& sample) const {
    std::array<Eigen::Vector3d, 3> b, x;
    for (int k = 0; k < 3; ++k) {
      b[k] = bearings_[sample[k]];
      x[k] = points_[sample[k]];
    }
    return P3P(b, x);
  }

  void SquaredResiduals(const Model& pose, std::vector<double>* out) const {
    out->resize(points_.size());
    for (size_t i = 0; i < points_.size(); ++i)
      (*out)[i] =
          SquaredReprojectionError(camera_, pose, points_[i], pixels_[i]);
  }

  // A few Levenberg-Marquardt steps (least squares) on the inliers from the
  // current model; EPnP on the inliers if that is not possible.
  bool Refit(const std::vector<size_t>& inliers, Model* pose) const {
    std::vector<bool> mask(points_.size(), false);
    for (size_t i : inliers) mask[i] = true;
    PoseRefineOptions options;
    options.huber_px = 0.0;
    options.max_iterations = 10;
    Camera camera = camera_;
    Rigid3 refined = *pose;
    if (RefineAbsolutePose(pixels_, points_, mask, options, &camera,
                           &refined)) {
      *pose = refined;
      return true;
    }
    if (inliers.size() < 6) return false;
    std::vector<Eigen::Vector2d> x;
    std::vector<Eigen::Vector3d> X;
    for (size_t i : inliers) {
      x.push_back(normalized_[i]);
      X.push_back(points_[i]);
    }
    return EPnP(x, X, pose);
  }

 private:
  const Camera& camera_;
  const std::vector<Eigen::Vector2d>& pixels_;
  const std::vector<Eigen::Vector3d>& points_;
  const std::vector<Eigen::Vector3d>& bearings_;
  const std::vector<Eigen::Vector2d>& normalized_;
};

std::vector<bool> InlierMask(const Camera& camera, const Rigid3& pose,
                             const std::vector<Eigen::Vector2d>& pixels,
                             const std::vector<Eigen::Vector3d>& points,
                             double max_error_px, size_t* count) {
  std::vector<bool> mask(points.size(), false);
  const double threshold_sq = max_error_px * max_error_px;
  *count = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    mask[i] = SquaredReprojectionError(camera, pose, points[i], pixels[i]) <=
              threshold_sq;
    *count += mask[i];
  }
  return mask;
}

}  // namespace

RansacOptions DefaultAbsolutePoseRansacOptions() {
  RansacOptions options;
  options.max_error = 12.0;
  options.confidence = 0.9999;
  options.min_iterations = 100;
  options.max_iterations = 10000;
  return options;
}

Status AbsolutePoseOptions::Check() const {
  if (!(std::isfinite(max_error_px) && max_error_px > 0.0)) {
    return InvalidArgument(
        "AbsolutePoseOptions.max_error_px must be a finite number > 0, got " +
        FormatValue(max_error_px));
  }
  if (min_inliers < 3) {
    return InvalidArgument(
        "AbsolutePoseOptions.min_inliers must be >= 3, got " +
        std::to_string(min_inliers));
  }
  if (refine_focal_length && !refine) {
    return InvalidArgument(
        "AbsolutePoseOptions.refine_focal_length needs refine = true");
  }
  RansacOptions r = ransac;
  r.max_error = max_error_px;
  const Status status = r.Check();
  if (!status.ok())
    return InvalidArgument("AbsolutePoseOptions.ransac: " + status.message());
  return Status::Ok();
}

AbsolutePoseResult EstimateAbsolutePose(
    const Camera& camera, const std::vector<Eigen::Vector2d>& pixels,
    const std::vector<Eigen::Vector3d>& points,
    const AbsolutePoseOptions& options) {
  AbsolutePoseResult result;
  result.camera = camera;
  result.inlier_mask.assign(points.size(), false);
  const auto fail = [&result](std::string reason) {
    result.success = false;
    result.failure = std::move(reason);
    result.num_inliers = 0;
    std::fill(result.inlier_mask.begin(), result.inlier_mask.end(), false);
    return result;
  };
  if (const Status s = options.Check(); !s.ok()) return fail(s.message());
  if (const Status s = CheckCamera(camera); !s.ok()) return fail(s.message());
  const size_t n = points.size();
  if (pixels.size() != n) {
    return fail(std::to_string(pixels.size()) + " pixels but " +
                std::to_string(n) + " points");
  }
  if (n < options.min_inliers) {
    return fail(std::to_string(n) + " correspondences < min_inliers " +
                std::to_string(options.min_inliers));
  }

  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<Eigen::Vector3d> bearings(n);
  std::vector<Eigen::Vector2d> normalized(n);
  for (size_t i = 0; i < n; ++i) {
    if (!IsFinite(pixels[i]) || !IsFinite(points[i])) {
      bearings[i].setConstant(nan);
      normalized[i].setConstant(nan);
      continue;
    }
    Eigen::Vector3d ray;
    Unproject(camera.model, camera.params.data(), pixels[i].data(), ray.data());
    normalized[i] = ray.head<2>();
    bearings[i] = ray.normalized();
  }

  RansacOptions ransac = options.ransac;
  ransac.max_error = options.max_error_px;
  const AbsolutePoseEstimator estimator(camera, pixels, points, bearings,
                                        normalized);
  RansacResult<Rigid3> ransac_result = RunRansac(estimator, ransac);
  result.ransac = ransac_result.report;
  if (!ransac_result.report.success) {
    return fail("RANSAC found no model (" +
                std::to_string(ransac_result.report.num_trials) + " trials)");
  }

  Rigid3 pose = ransac_result.model;
  Camera cam = camera;
  std::vector<bool> mask = ransac_result.report.inlier_mask;
  size_t count = ransac_result.report.num_inliers;
  if (options.refine) {
    PoseRefineOptions refine;
    refine.huber_px = 1.0;
    refine.refine_focal_length = options.refine_focal_length;
    for (int round = 0; round < 3; ++round) {
      Rigid3 refined_pose = pose;
      Camera refined_cam = cam;
      if (!RefineAbsolutePose(pixels, points, mask, refine, &refined_cam,
                              &refined_pose)) {
        if (options.refine_focal_length) {
          return fail("the focal length refinement is ill-posed on " +
                      std::to_string(count) + " inliers");
        }
        break;
      }
      size_t refined_count = 0;
      std::vector<bool> refined_mask =
          InlierMask(refined_cam, refined_pose, pixels, points,
                     options.max_error_px, &refined_count);
      // A refinement that loses most inliers went astray: keep the model.
      if (refined_count < std::min(count, options.min_inliers)) break;
      pose = refined_pose;
      cam = std::move(refined_cam);
      const bool changed = refined_mask != mask;
      mask = std::move(refined_mask);
      count = refined_count;
      if (!changed) break;
    }
  }
  mask = InlierMask(cam, pose, pixels, points, options.max_error_px, &count);
  if (count < options.min_inliers) {
    return fail(std::to_string(count) + " inliers < min_inliers " +
                std::to_string(options.min_inliers));
  }
  result.success = true;
  result.cam_from_world = pose;
  result.camera = std::move(cam);
  result.inlier_mask = std::move(mask);
  result.num_inliers = count;
  return result;
}

}  // namespace percept::geometry
