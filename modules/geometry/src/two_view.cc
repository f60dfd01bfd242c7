// Two-view geometry: the linear and 7-point solvers, errors, essential
// decomposition with cheirality, triangulation, the RANSAC estimators and
// per-pair model selection. The 5-point solver is in essential_five_point.cc.
#include "percept/core/statistics.h"
#include "percept/geometry/two_view.h"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <complex>
#include <cstddef>
#include <limits>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>

namespace percept::geometry {
namespace {

using Vector9 = Eigen::Matrix<double, 9, 1>;
using RowsX9 = Eigen::Matrix<double, Eigen::Dynamic, 9>;

// Cheirality (as COLMAP's CheckCheirality): a triangulated point counts as in
// front when its depth in both cameras is in (kMinDepth, kMaxDepthBaselines *
// baseline) and its triangulation angle is at least kMinTriAngleRad, i.e. it
// is not (numerically) at infinity.
constexpr double kMinDepth = std::numeric_limits<double>::epsilon();
constexpr double kMaxDepthBaselines = 1000.0;
constexpr double kMinTriAngleRad = 1e-4;  // ~0.006 deg

// Matches whose median displacement is below this have no usable motion.
constexpr double kMinMedianDisplacementPx = 0.5;

// Linear systems: the null vector must be unique (second-smallest singular
// value above this fraction of the largest; for the normal matrix, the
// second-smallest eigenvalue above kEigenRankTolerance of the largest).
constexpr double kRankTolerance = 1e-8;
constexpr double kEigenRankTolerance = 1e-14;

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

bool IsFinite(const Eigen::Vector2d& p) {
  return std::isfinite(p.x()) && std::isfinite(p.y());
}

bool AllFinite(const Points2D& points) {
  for (const Eigen::Vector2d& p : points)
    if (!IsFinite(p)) return false;
  return true;
}

// Hartley's normalization: centroid to the origin, mean distance sqrt(2).
bool NormalizationTransform(const Points2D& points, Eigen::Matrix3d* T) {
  if (points.empty()) return false;
  Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& p : points) centroid += p;
  centroid /= static_cast<double>(points.size());
  double mean_distance = 0.0;
  for (const Eigen::Vector2d& p : points)
    mean_distance += (p - centroid).norm();
  mean_distance /= static_cast<double>(points.size());
  if (!(std::isfinite(mean_distance) &&
        mean_distance > 1e-12 * (1.0 + centroid.cwiseAbs().maxCoeff())))
    return false;
  const double s = std::sqrt(2.0) / mean_distance;
  *T << s, 0.0, -s * centroid.x(), 0.0, s, -s * centroid.y(), 0.0, 0.0, 1.0;
  return true;
}

Eigen::Vector2d ApplyNormalization(const Eigen::Matrix3d& T,
                                   const Eigen::Vector2d& p) {
  return Eigen::Vector2d(T(0, 0) * p.x() + T(0, 2), T(1, 1) * p.y() + T(1, 2));
}

// Row of the epipolar constraint x2^T F x1 = 0 over F's row-major entries.
void EpipolarRow(const Eigen::Vector2d& a, const Eigen::Vector2d& b, RowsX9* A,
                 Eigen::Index row) {
  A->row(row) << b.x() * a.x(), b.x() * a.y(), b.x(), b.y() * a.x(),
      b.y() * a.y(), b.y(), a.x(), a.y(), 1.0;
}

Eigen::Matrix3d FromRowMajor(const Vector9& v) {
  Eigen::Matrix3d m;
  m << v(0), v(1), v(2), v(3), v(4), v(5), v(6), v(7), v(8);
  return m;
}

// Unit h minimising |A h|; false when the minimiser is not unique (rank < 8).
// Small systems by SVD of A, large ones through the 9x9 normal matrix (with
// Hartley-normalized rows its conditioning is fine).
bool SolveNullVector(const RowsX9& A, Vector9* h) {
  if (A.rows() < 8) return false;
  if (A.rows() <= 32) {
    const Eigen::JacobiSVD<RowsX9> svd(A, Eigen::ComputeFullV);
    const auto& s = svd.singularValues();
    if (!(s(7) > kRankTolerance * s(0))) return false;
    *h = svd.matrixV().col(8);
  } else {
    const Eigen::Matrix<double, 9, 9> AtA = A.transpose() * A;
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 9, 9>> eig(AtA);
    if (eig.info() != Eigen::Success) return false;
    const auto& l = eig.eigenvalues();  // ascending
    if (!(l(1) > kEigenRankTolerance * l(8))) return false;
    *h = eig.eigenvectors().col(0);
  }
  return h->allFinite();
}

Eigen::Matrix3d Adjugate(const Eigen::Matrix3d& m) {
  Eigen::Matrix3d a;
  a(0, 0) = m(1, 1) * m(2, 2) - m(1, 2) * m(2, 1);
  a(0, 1) = -(m(0, 1) * m(2, 2) - m(0, 2) * m(2, 1));
  a(0, 2) = m(0, 1) * m(1, 2) - m(0, 2) * m(1, 1);
  a(1, 0) = -(m(1, 0) * m(2, 2) - m(1, 2) * m(2, 0));
  a(1, 1) = m(0, 0) * m(2, 2) - m(0, 2) * m(2, 0);
  a(1, 2) = -(m(0, 0) * m(1, 2) - m(0, 2) * m(1, 0));
  a(2, 0) = m(1, 0) * m(2, 1) - m(1, 1) * m(2, 0);
  a(2, 1) = -(m(0, 0) * m(2, 1) - m(0, 1) * m(2, 0));
  a(2, 2) = m(0, 0) * m(1, 1) - m(0, 1) * m(1, 0);
  return a;
}

// Real roots of c[0] a^n + ... + c[n] (coefficients from the highest degree):
// eigenvalues of the companion matrix, polished by Newton's method.
std::vector<double> RealPolynomialRoots(std::vector<double> c) {
  std::vector<double> roots;
  double scale = 0.0;
  for (double v : c) scale = std::max(scale, std::abs(v));
  if (!(scale > 0.0) || !std::isfinite(scale)) return roots;
  size_t lead = 0;
  while (lead + 1 < c.size() && std::abs(c[lead]) <= 1e-14 * scale) ++lead;
  c.erase(c.begin(), c.begin() + static_cast<std::ptrdiff_t>(lead));
  const int degree = static_cast<int>(c.size()) - 1;
  if (degree < 1) return roots;
  Eigen::MatrixXd companion = Eigen::MatrixXd::Zero(degree, degree);
  for (int j = 0; j < degree; ++j)
    companion(0, j) = -c[static_cast<size_t>(j + 1)] / c[0];
  for (int i = 1; i < degree; ++i) companion(i, i - 1) = 1.0;
  const Eigen::EigenSolver<Eigen::MatrixXd> eig(companion,
                                                /*computeEigenvectors=*/false);
  if (eig.info() != Eigen::Success) return roots;
  const auto evaluate = [&c](double a, double* p, double* dp) {
    *p = 0.0;
    *dp = 0.0;
    for (double coeff : c) {
      *dp = *dp * a + *p;
      *p = *p * a + coeff;
    }
  };
  for (int k = 0; k < degree; ++k) {
    const std::complex<double> lambda = eig.eigenvalues()(k);
    if (std::abs(lambda.imag()) > 1e-6 * (1.0 + std::abs(lambda.real())))
      continue;
    double a = lambda.real();
    for (int iter = 0; iter < 3; ++iter) {
      double p, dp;
      evaluate(a, &p, &dp);
      if (!(std::abs(dp) > 0.0)) break;
      const double next = a - p / dp;
      double p_next, dp_next;
      evaluate(next, &p_next, &dp_next);
      if (!(std::abs(p_next) < std::abs(p))) break;
      a = next;
    }
    if (std::isfinite(a)) roots.push_back(a);
  }
  return roots;
}

inline double SampsonSquared(const Eigen::Matrix3d& F,
                             const Eigen::Vector2d& x1,
                             const Eigen::Vector2d& x2) {
  const double u1 = x1.x(), v1 = x1.y(), u2 = x2.x(), v2 = x2.y();
  const double a0 = F(0, 0) * u1 + F(0, 1) * v1 + F(0, 2);  // F x1
  const double a1 = F(1, 0) * u1 + F(1, 1) * v1 + F(1, 2);
  const double a2 = F(2, 0) * u1 + F(2, 1) * v1 + F(2, 2);
  const double b0 = F(0, 0) * u2 + F(1, 0) * v2 + F(2, 0);  // F^T x2
  const double b1 = F(0, 1) * u2 + F(1, 1) * v2 + F(2, 1);
  const double c = u2 * a0 + v2 * a1 + a2;
  const double denominator = a0 * a0 + a1 * a1 + b0 * b0 + b1 * b1;
  if (!(denominator > 0.0)) {
    return c == 0.0 ? 0.0 : std::numeric_limits<double>::infinity();
  }
  return c * c / denominator;
}

inline double TransferSquared(const Eigen::Matrix3d& H,
                              const Eigen::Vector2d& x1,
                              const Eigen::Vector2d& x2) {
  const Eigen::Vector3d p = H * Eigen::Vector3d(x1.x(), x1.y(), 1.0);
  if (!(std::abs(p(2)) > 0.0)) return std::numeric_limits<double>::infinity();
  return (x2 - p.head<2>() / p(2)).squaredNorm();
}

// The nearest essential matrix (singular values 1, 1, 0).
Eigen::Matrix3d ProjectToEssential(const Eigen::Matrix3d& F) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(
      F, Eigen::ComputeFullU | Eigen::ComputeFullV);
  return svd.matrixU() * Eigen::Vector3d(1.0, 1.0, 0.0).asDiagonal() *
         svd.matrixV().transpose() / std::sqrt(2.0);
}

std::vector<size_t> MaskIndices(const std::vector<bool>& mask) {
  std::vector<size_t> indices;
  for (size_t i = 0; i < mask.size(); ++i)
    if (mask[i]) indices.push_back(i);
  return indices;
}

void Gather(const Points2D& points, const std::vector<size_t>& indices,
            Points2D* out) {
  out->resize(indices.size());
  for (size_t i = 0; i < indices.size(); ++i) (*out)[i] = points[indices[i]];
}

// Hartley-normalises both point sets (T1, T2) and stacks one epipolar
// constraint row per correspondence, scaled by its weight when given. False
// for mismatched sizes, fewer than min_points, non-finite or coincident
// points.
bool NormalizedEpipolarSystem(const Points2D& x1, const Points2D& x2, size_t min_points,
                              const std::vector<double>* weights, Eigen::Matrix3d* T1,
                              Eigen::Matrix3d* T2, RowsX9* A) {
  if (x1.size() != x2.size() || x1.size() < min_points || !AllFinite(x1) || !AllFinite(x2))
    return false;
  if (!NormalizationTransform(x1, T1) || !NormalizationTransform(x2, T2)) return false;
  const Eigen::Index n = static_cast<Eigen::Index>(x1.size());
  A->resize(n, 9);
  for (Eigen::Index i = 0; i < n; ++i) {
    const size_t k = static_cast<size_t>(i);
    EpipolarRow(ApplyNormalization(*T1, x1[k]), ApplyNormalization(*T2, x2[k]), A, i);
    if (weights) A->row(i) *= (*weights)[k];
  }
  return true;
}

// Normalized 8-point with optional per-correspondence weights on the
// algebraic residuals x2^T F x1 (the residual is the same in normalized and
// original coordinates, up to one global scale).
bool WeightedEightPoint(const Points2D& x1, const Points2D& x2,
                        const std::vector<double>* weights,
                        Eigen::Matrix3d* F) {
  Eigen::Matrix3d T1, T2;
  RowsX9 A;
  if (!NormalizedEpipolarSystem(x1, x2, 8, weights, &T1, &T2, &A)) return false;
  Vector9 f;
  if (!SolveNullVector(A, &f)) return false;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(
      FromRowMajor(f), Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Vector3d sv = svd.singularValues();
  sv(2) = 0.0;
  const Eigen::Matrix3d Fn =
      svd.matrixU() * sv.asDiagonal() * svd.matrixV().transpose();
  const Eigen::Matrix3d result = T2.transpose() * Fn * T1;
  const double norm = result.norm();
  if (!(norm > 0.0) || !std::isfinite(norm)) return false;
  *F = result / norm;
  return true;
}

// Squared norm of the gradient of x2^T F x1 with respect to the four
// coordinates: the Sampson denominator.
inline double SampsonDenominator(const Eigen::Matrix3d& F,
                                 const Eigen::Vector2d& x1,
                                 const Eigen::Vector2d& x2) {
  const Eigen::Vector3d Fx1 = F * Eigen::Vector3d(x1.x(), x1.y(), 1.0);
  const Eigen::Vector3d Ftx2 =
      F.transpose() * Eigen::Vector3d(x2.x(), x2.y(), 1.0);
  return Fx1(0) * Fx1(0) + Fx1(1) * Fx1(1) + Ftx2(0) * Ftx2(0) +
         Ftx2(1) * Ftx2(1);
}

// Non-minimal refit of F (or E, projected to singular values (1, 1, 0)) on
// the inliers, used for LO: the normalized 8-point, iteratively reweighted by
// the inverse gradient norm of the current model, so that each pass
// minimises the Sampson error linearised at the previous one rather than
// the algebraic error.
constexpr int kRefitPasses = 3;

bool RefitEpipolar(const Points2D& x1, const Points2D& x2,
                   const std::vector<size_t>& inliers, bool essential,
                   Eigen::Matrix3d* model) {
  if (inliers.size() < 8) return false;
  Points2D s1, s2;
  Gather(x1, inliers, &s1);
  Gather(x2, inliers, &s2);
  std::vector<double> weights(s1.size());
  Eigen::Matrix3d current = *model;
  bool refit = false;
  for (int pass = 0; pass < kRefitPasses; ++pass) {
    for (size_t i = 0; i < s1.size(); ++i) {
      const double d = SampsonDenominator(current, s1[i], s2[i]);
      weights[i] = (d > 0.0 && std::isfinite(d)) ? 1.0 / std::sqrt(d) : 0.0;
    }
    Eigen::Matrix3d next;
    if (!WeightedEightPoint(s1, s2, &weights, &next)) break;
    if (essential) next = ProjectToEssential(next);
    if (!next.allFinite()) break;
    current = next;
    refit = true;
  }
  if (refit) *model = current;
  return refit;
}

// --- RANSAC estimators -----------------------------------------------------

// E (5-point sample, kEssential) and F (7-point sample): the same estimator
// apart from the minimal solver and the projection used when refitting.
template <bool kEssential>
class EpipolarEstimator {
 public:
  using Model = Eigen::Matrix3d;
  static constexpr int kMinSampleSize = kEssential ? 5 : 7;

  EpipolarEstimator(const Points2D& x1, const Points2D& x2)
      : x1_(x1), x2_(x2) {}
  size_t NumData() const { return x1_.size(); }

  std::vector<Model> Estimate(const std::vector<size_t>& sample) const {
    Points2D s1, s2;
    Gather(x1_, sample, &s1);
    Gather(x2_, sample, &s2);
    return kEssential ? EssentialFivePoint(s1, s2) : FundamentalSevenPoint(s1, s2);
  }

  void SquaredResiduals(const Model& M, std::vector<double>* out) const {
    out->resize(x1_.size());
    for (size_t i = 0; i < x1_.size(); ++i)
      (*out)[i] = SampsonSquared(M, x1_[i], x2_[i]);
  }

  // Sampson-weighted 8-point on the inliers (for E, projected to an
  // essential matrix).
  bool Refit(const std::vector<size_t>& inliers, Model* M) const {
    return RefitEpipolar(x1_, x2_, inliers, kEssential, M);
  }

 private:
  const Points2D& x1_;
  const Points2D& x2_;
};

using EssentialEstimator = EpipolarEstimator<true>;
using FundamentalEstimator = EpipolarEstimator<false>;

class HomographyEstimator {
 public:
  using Model = Eigen::Matrix3d;
  static constexpr int kMinSampleSize = 4;

  HomographyEstimator(const Points2D& x1, const Points2D& x2)
      : x1_(x1), x2_(x2) {}
  size_t NumData() const { return x1_.size(); }

  std::vector<Model> Estimate(const std::vector<size_t>& sample) const {
    Points2D s1, s2;
    Gather(x1_, sample, &s1);
    Gather(x2_, sample, &s2);
    Eigen::Matrix3d H;
    if (!HomographyDlt(s1, s2, &H)) return {};
    return {H};
  }

  void SquaredResiduals(const Model& H, std::vector<double>* out) const {
    out->resize(x1_.size());
    for (size_t i = 0; i < x1_.size(); ++i)
      (*out)[i] = TransferSquared(H, x1_[i], x2_[i]);
  }

  bool Refit(const std::vector<size_t>& inliers, Model* H) const {
    Points2D s1, s2;
    Gather(x1_, inliers, &s1);
    Gather(x2_, inliers, &s2);
    return HomographyDlt(s1, s2, H);
  }

 private:
  const Points2D& x1_;
  const Points2D& x2_;
};

// --- Final nonlinear refinement --------------------------------------------
//
// After RANSAC, E or F is refined on its inliers by Levenberg-Marquardt on
// the (signed) Sampson distances, over a minimal parameterization: E =
// [t]x R with R <- exp([w]x) R and t moved in its tangent plane (5 dof); F =
// U diag(1, s, 0) V^T with U <- U exp([a]x), V <- V exp([b]x), s (7 dof,
// Bartoli and Sturm's orthonormal representation), with a Cauchy loss.
// Linear refits minimise an algebraic or reweighted error and their
// projection onto the essential or rank-2 manifold moves them off the
// optimum; this step brings the model close to the maximum-likelihood fit,
// which matters for the pose.

Eigen::Matrix3d SkewMatrix(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

Eigen::Matrix3d ExpRotation(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (!(angle > 0.0)) return Eigen::Matrix3d::Identity() + SkewMatrix(w);
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
}

// Two unit vectors orthogonal to t and to each other.
void TangentBasis(const Eigen::Vector3d& t, Eigen::Vector3d* b1,
                  Eigen::Vector3d* b2) {
  const Eigen::Vector3d helper = std::abs(t.x()) < 0.9
                                     ? Eigen::Vector3d::UnitX()
                                     : Eigen::Vector3d::UnitY();
  *b1 = t.cross(helper).normalized();
  *b2 = t.cross(*b1).normalized();
}

class EssentialParameterization {
 public:
  static constexpr int kDim = 5;
  explicit EssentialParameterization(const Eigen::Matrix3d& E) {
    Eigen::Matrix3d R2;
    DecomposeEssential(E, &R_, &R2, &t_);  // any of the four gives +-E
    TangentBasis(t_, &b1_, &b2_);
  }
  Eigen::Matrix3d Matrix(const Eigen::Matrix<double, kDim, 1>& p) const {
    const Eigen::Vector3d t = (t_ + p(3) * b1_ + p(4) * b2_).normalized();
    return SkewMatrix(t) * ExpRotation(p.head<3>()) * R_;
  }
  void Update(const Eigen::Matrix<double, kDim, 1>& p) {
    R_ = ExpRotation(p.head<3>()) * R_;
    t_ = (t_ + p(3) * b1_ + p(4) * b2_).normalized();
    TangentBasis(t_, &b1_, &b2_);
  }

 private:
  Eigen::Matrix3d R_;
  Eigen::Vector3d t_, b1_, b2_;
};

class FundamentalParameterization {
 public:
  static constexpr int kDim = 7;
  explicit FundamentalParameterization(const Eigen::Matrix3d& F) {
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(
        F, Eigen::ComputeFullU | Eigen::ComputeFullV);
    U_ = svd.matrixU();
    V_ = svd.matrixV();
    if (U_.determinant() < 0.0) U_ = -U_;  // flips the sign of F only
    if (V_.determinant() < 0.0) V_ = -V_;
    const Eigen::Vector3d s = svd.singularValues();
    sigma_ = s(0) > 0.0 ? s(1) / s(0) : 0.0;
  }
  Eigen::Matrix3d Matrix(const Eigen::Matrix<double, kDim, 1>& p) const {
    const Eigen::Matrix3d U = U_ * ExpRotation(p.head<3>());
    const Eigen::Matrix3d V = V_ * ExpRotation(p.segment<3>(3));
    return U * Eigen::Vector3d(1.0, sigma_ + p(6), 0.0).asDiagonal() *
           V.transpose();
  }
  void Update(const Eigen::Matrix<double, kDim, 1>& p) {
    U_ = U_ * ExpRotation(p.head<3>());
    V_ = V_ * ExpRotation(p.segment<3>(3));
    sigma_ += p(6);
  }

 private:
  Eigen::Matrix3d U_, V_;
  double sigma_ = 1.0;
};

// Signed Sampson distances of `indices` under M.
void SampsonResiduals(const Eigen::Matrix3d& M, const Points2D& x1,
                      const Points2D& x2, const std::vector<size_t>& indices,
                      Eigen::VectorXd* r) {
  r->resize(static_cast<Eigen::Index>(indices.size()));
  for (size_t k = 0; k < indices.size(); ++k) {
    const size_t i = indices[k];
    const double c = Eigen::Vector3d(x2[i].x(), x2[i].y(), 1.0)
                         .dot(M * Eigen::Vector3d(x1[i].x(), x1[i].y(), 1.0));
    const double d = SampsonDenominator(M, x1[i], x2[i]);
    (*r)(static_cast<Eigen::Index>(k)) = d > 0.0 ? c / std::sqrt(d) : 0.0;
  }
}

// Levenberg-Marquardt on the Sampson distances r_i of `indices`, with the
// Cauchy loss sum s^2 log(1 + r_i^2 / s^2) (s = loss_scale) by iteratively
// reweighted Gauss-Newton steps, and a forward-difference Jacobian (the
// parameters are of unit scale; the cost itself is exact).
template <typename Parameterization>
Eigen::Matrix3d RefineSampson(const Eigen::Matrix3d& model, const Points2D& x1,
                              const Points2D& x2,
                              const std::vector<size_t>& indices,
                              double loss_scale) {
  constexpr int kDim = Parameterization::kDim;
  using Vec = Eigen::Matrix<double, kDim, 1>;
  if (indices.size() < static_cast<size_t>(kDim) + 1 || !model.allFinite() ||
      !(loss_scale > 0.0))
    return model;
  const double s2 = loss_scale * loss_scale;
  const auto robust_cost = [s2](const Eigen::VectorXd& r) {
    double c = 0.0;
    for (Eigen::Index i = 0; i < r.size(); ++i)
      c += std::log1p(r(i) * r(i) / s2);
    return s2 * c;
  };
  Parameterization param(model);
  Eigen::VectorXd r, r_plus, r_new;
  SampsonResiduals(param.Matrix(Vec::Zero()), x1, x2, indices, &r);
  double cost = robust_cost(r);
  if (!std::isfinite(cost)) return model;
  const Eigen::Index n = r.size();
  Eigen::Matrix<double, Eigen::Dynamic, kDim> J(n, kDim);
  Eigen::VectorXd sqrt_w(n);
  double lambda = 1e-4;
  constexpr double kStep = 1e-7;
  for (int iter = 0; iter < 30; ++iter) {
    for (Eigen::Index i = 0; i < n; ++i)
      sqrt_w(i) = 1.0 / std::sqrt(1.0 + r(i) * r(i) / s2);
    for (int k = 0; k < kDim; ++k) {
      Vec dp = Vec::Zero();
      dp(k) = kStep;
      SampsonResiduals(param.Matrix(dp), x1, x2, indices, &r_plus);
      J.col(k) = sqrt_w.cwiseProduct(r_plus - r) / kStep;
    }
    const Eigen::Matrix<double, kDim, kDim> JtJ = J.transpose() * J;
    const Vec Jtr = J.transpose() * sqrt_w.cwiseProduct(r);
    bool improved = false;
    while (lambda < 1e10) {
      Eigen::Matrix<double, kDim, kDim> A = JtJ;
      A.diagonal() += lambda * (JtJ.diagonal().array() + 1e-12).matrix();
      const Vec step = A.ldlt().solve(-Jtr);
      if (!step.allFinite()) break;
      SampsonResiduals(param.Matrix(step), x1, x2, indices, &r_new);
      const double new_cost = robust_cost(r_new);
      if (new_cost < cost) {
        param.Update(step);
        const double gain = cost - new_cost;
        cost = new_cost;
        r.swap(r_new);
        lambda = std::max(1e-12, lambda * 0.1);
        improved = gain > 1e-10 * cost;
        break;
      }
      lambda *= 10.0;
    }
    if (!improved) break;
  }
  const Eigen::Matrix3d refined = param.Matrix(Vec::Zero());
  const double norm = refined.norm();
  if (!(norm > 0.0) || !refined.allFinite()) return model;
  return refined / norm;
}

// MSAC cost (as RunRansac scores) and inlier mask of M.
template <typename Estimator>
double MsacCost(const Estimator& estimator, const Eigen::Matrix3d& M,
                double max_error, std::vector<bool>* mask,
                size_t* num_inliers) {
  std::vector<double> residuals;
  estimator.SquaredResiduals(M, &residuals);
  const double t2 = max_error * max_error;
  double cost = 0.0;
  mask->assign(residuals.size(), false);
  *num_inliers = 0;
  for (size_t i = 0; i < residuals.size(); ++i) {
    if (residuals[i] <= t2) {
      cost += residuals[i];
      (*mask)[i] = true;
      ++*num_inliers;
    } else {
      cost += t2;
    }
  }
  return cost;
}

struct NoRefinement {};

// Final refinement: Cauchy scale as a fraction of the inlier threshold, and
// the number of refine / re-select rounds.
constexpr double kRefineLossScale = 0.25;
constexpr int kRefineRounds = 4;

template <typename Estimator, typename Parameterization = NoRefinement>
TwoViewModelResult RunTwoViewRansac(const Points2D& x1, const Points2D& x2,
                                    const RansacOptions& options) {
  TwoViewModelResult result;
  if (x1.size() != x2.size()) {
    result.inlier_mask.assign(x1.size(), false);
    result.report.inlier_mask = result.inlier_mask;
    return result;
  }
  const Estimator estimator(x1, x2);
  RansacResult<Eigen::Matrix3d> ransac = RunRansac(estimator, options);
  if constexpr (!std::is_same_v<Parameterization, NoRefinement>) {
    // The inliers of the best model include outliers that happen to lie
    // within the threshold of it, and a least-squares fit bends towards them
    // (seen: 0.3 deg of rotation from 8 such outliers among 1000 inliers),
    // into a local optimum of the MSAC cost that re-selecting the inliers
    // does not leave. So: robust (Cauchy) refinement on the inliers, keep it
    // when the MSAC cost (the RANSAC objective) decreases, re-select the
    // inliers and repeat.
    const double loss_scale = kRefineLossScale * options.max_error;
    for (int round = 0; round < kRefineRounds && ransac.report.success;
         ++round) {
      const std::vector<size_t> inliers =
          MaskIndices(ransac.report.inlier_mask);
      const Eigen::Matrix3d refined = RefineSampson<Parameterization>(
          ransac.model, x1, x2, inliers, loss_scale);
      std::vector<bool> mask;
      size_t num_inliers = 0;
      const double cost =
          MsacCost(estimator, refined, options.max_error, &mask, &num_inliers);
      const bool improved =
          cost < ransac.report.score &&
          num_inliers >= static_cast<size_t>(Estimator::kMinSampleSize);
      if (!improved) break;
      ransac.model = refined;
      ransac.report.score = cost;
      ransac.report.num_inliers = num_inliers;
      ransac.report.inlier_mask = std::move(mask);
    }
  }
  result.success = ransac.report.success;
  if (result.success) result.matrix = ransac.model;
  result.num_inliers = ransac.report.num_inliers;
  result.inlier_mask = ransac.report.inlier_mask;
  result.report = std::move(ransac.report);
  return result;
}

// --- Pose recovery ---------------------------------------------------------

// The chosen (R, t) of E, with the per-point cheirality mask and angles
// (radians; for points not in front the value is meaningless) over `indices`
// of x1n/x2n (all points when indices is null).
struct PoseRecovery {
  Rigid3 cam2_from_cam1;
  size_t num_in_front = 0;
  std::vector<bool> in_front;
  std::vector<double> angles;
};

bool InFront(const Eigen::Vector3d& X, double z2, double angle) {
  return X.allFinite() && X.z() > kMinDepth && z2 > kMinDepth &&
         X.z() < kMaxDepthBaselines && z2 < kMaxDepthBaselines &&
         angle >= kMinTriAngleRad;
}

PoseRecovery RecoverPose(const Eigen::Matrix3d& E, const Points2D& x1n,
                         const Points2D& x2n,
                         const std::vector<size_t>* indices) {
  PoseRecovery best;
  const size_t n = indices ? indices->size() : x1n.size();
  best.in_front.assign(n, false);
  best.angles.assign(n, 0.0);
  if (!E.allFinite() || !(E.norm() > 0.0)) return best;
  Eigen::Matrix3d R[2];
  Eigen::Vector3d t;
  DecomposeEssential(E, &R[0], &R[1], &t);

  bool have_best = false;
  std::vector<bool> mask_plus(n), mask_minus(n);
  std::vector<double> angles(n);
  for (const Eigen::Matrix3d& rotation : R) {
    const Rigid3 plus(Eigen::Quaterniond(rotation).normalized(), t);
    size_t count_plus = 0, count_minus = 0;
    for (size_t k = 0; k < n; ++k) {
      const size_t i = indices ? (*indices)[k] : k;
      // The point for (R, -t) is -X: same angle, both depths negated.
      const Eigen::Vector3d X = TriangulatePoint(plus, x1n[i], x2n[i]);
      const double z2 = (plus * X).z();
      const double angle = X.allFinite() ? TriangulationAngle(plus, X) : 0.0;
      angles[k] = angle;
      mask_plus[k] = InFront(X, z2, angle);
      mask_minus[k] = InFront(-X, -z2, angle);
      count_plus += mask_plus[k];
      count_minus += mask_minus[k];
    }
    for (int sign = 1; sign >= -1; sign -= 2) {
      const size_t count = sign > 0 ? count_plus : count_minus;
      if (have_best && count <= best.num_in_front) continue;
      have_best = true;
      best.num_in_front = count;
      best.cam2_from_cam1 = Rigid3(plus.rotation, sign * t);
      best.in_front = sign > 0 ? mask_plus : mask_minus;
      best.angles = angles;
    }
  }
  return best;
}


// Rotation R minimising sum |f2 - R f1|^2 over unit bearings (Kabsch).
Eigen::Quaterniond RotationFromBearings(const Points2D& x1n,
                                        const Points2D& x2n,
                                        const std::vector<size_t>& indices) {
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  for (size_t i : indices) {
    const Eigen::Vector3d f1 =
        Eigen::Vector3d(x1n[i].x(), x1n[i].y(), 1.0).normalized();
    const Eigen::Vector3d f2 =
        Eigen::Vector3d(x2n[i].x(), x2n[i].y(), 1.0).normalized();
    M += f2 * f1.transpose();
  }
  return Eigen::Quaterniond(NearestRotation(M)).normalized();
}

std::string FormatDouble(double v, int precision = 3) {
  std::ostringstream s;
  s.precision(precision);
  s << std::fixed << v;
  return s.str();
}

std::string FormatValue(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

}  // namespace

// --- Solvers ----------------------------------------------------------------

std::vector<Eigen::Matrix3d> FundamentalSevenPoint(const Points2D& x1,
                                                   const Points2D& x2) {
  std::vector<Eigen::Matrix3d> solutions;
  Eigen::Matrix3d T1, T2;
  RowsX9 A;
  if (!NormalizedEpipolarSystem(x1, x2, 7, nullptr, &T1, &T2, &A)) return solutions;
  const Eigen::JacobiSVD<RowsX9> svd(A, Eigen::ComputeFullV);
  const auto& s = svd.singularValues();
  if (!(s(6) > kRankTolerance * s(0))) return solutions;  // null space > 2
  const Eigen::Matrix3d F1 = FromRowMajor(svd.matrixV().col(8));
  const Eigen::Matrix3d F2 = FromRowMajor(svd.matrixV().col(7));
  // F(a) = F2 + a (F1 - F2); det(A + a B) = det A + a tr(adj(A) B)
  //   + a^2 tr(adj(B) A) + a^3 det B for 3x3 matrices.
  const Eigen::Matrix3d D = F1 - F2;
  const double c0 = F2.determinant();
  const double c1 = (Adjugate(F2).cwiseProduct(D.transpose())).sum();
  const double c2 = (Adjugate(D).cwiseProduct(F2.transpose())).sum();
  const double c3 = D.determinant();
  std::vector<Eigen::Matrix3d> normalized;
  for (double a : RealPolynomialRoots({c3, c2, c1, c0}))
    normalized.push_back(F2 + a * D);
  const double scale =
      std::max({std::abs(c0), std::abs(c1), std::abs(c2), std::abs(c3)});
  if (std::abs(c3) <= 1e-14 * scale)
    normalized.push_back(D);  // the root at infinity
  for (const Eigen::Matrix3d& Fn : normalized) {
    const Eigen::Matrix3d F = T2.transpose() * Fn * T1;
    const double norm = F.norm();
    if (!(norm > 0.0) || !std::isfinite(norm)) continue;
    solutions.push_back(F / norm);
  }
  return solutions;
}

bool FundamentalEightPoint(const Points2D& x1, const Points2D& x2,
                           Eigen::Matrix3d* F) {
  return WeightedEightPoint(x1, x2, nullptr, F);
}

bool HomographyDlt(const Points2D& x1, const Points2D& x2, Eigen::Matrix3d* H) {
  if (x1.size() != x2.size() || x1.size() < 4 || !AllFinite(x1) ||
      !AllFinite(x2))
    return false;
  Eigen::Matrix3d T1, T2;
  if (!NormalizationTransform(x1, &T1) || !NormalizationTransform(x2, &T2))
    return false;
  const Eigen::Index n = static_cast<Eigen::Index>(x1.size());
  RowsX9 A(2 * n, 9);
  for (Eigen::Index i = 0; i < n; ++i) {
    const size_t k = static_cast<size_t>(i);
    const Eigen::Vector2d a = ApplyNormalization(T1, x1[k]);
    const Eigen::Vector2d b = ApplyNormalization(T2, x2[k]);
    // b x (H a) = 0: two independent rows.
    A.row(2 * i) << -a.x(), -a.y(), -1.0, 0.0, 0.0, 0.0, b.x() * a.x(),
        b.x() * a.y(), b.x();
    A.row(2 * i + 1) << 0.0, 0.0, 0.0, -a.x(), -a.y(), -1.0, b.y() * a.x(),
        b.y() * a.y(), b.y();
  }
  Vector9 h;
  if (!SolveNullVector(A, &h)) return false;
  const Eigen::Matrix3d Hn = FromRowMajor(h);
  // A homography is invertible; a (near) singular one comes from collinear
  // points.
  const Eigen::JacobiSVD<Eigen::Matrix3d> hsvd(Hn);
  if (!(hsvd.singularValues()(2) > 1e-10 * hsvd.singularValues()(0)))
    return false;
  Eigen::Matrix3d result = T2.inverse() * Hn * T1;
  if (std::abs(result(2, 2)) > 1e-12 * result.norm()) {
    result /= result(2, 2);
  } else {
    result /= result.norm();
  }
  if (!result.allFinite()) return false;
  *H = result;
  return true;
}

double SampsonErrorSquared(const Eigen::Matrix3d& F, const Eigen::Vector2d& x1,
                           const Eigen::Vector2d& x2) {
  return SampsonSquared(F, x1, x2);
}

double HomographyErrorSquared(const Eigen::Matrix3d& H,
                              const Eigen::Vector2d& x1,
                              const Eigen::Vector2d& x2) {
  return TransferSquared(H, x1, x2);
}

// --- Decomposition, pose and triangulation
// ------------------------------------

void DecomposeEssential(const Eigen::Matrix3d& E, Eigen::Matrix3d* R1,
                        Eigen::Matrix3d* R2, Eigen::Vector3d* t) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(
      E, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d U = svd.matrixU();
  Eigen::Matrix3d V = svd.matrixV();
  // E is defined up to sign, so U and V may be flipped to rotations.
  if (U.determinant() < 0.0) U = -U;
  if (V.determinant() < 0.0) V = -V;
  Eigen::Matrix3d W;
  W << 0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0;
  *R1 = U * W * V.transpose();
  *R2 = U * W.transpose() * V.transpose();
  *t = U.col(2).normalized();
}

size_t RecoverPoseFromEssential(const Eigen::Matrix3d& E, const Points2D& x1n,
                                const Points2D& x2n, Rigid3* cam2_from_cam1,
                                std::vector<bool>* in_front) {
  if (x1n.size() != x2n.size()) {
    if (in_front) in_front->assign(x1n.size(), false);
    return 0;
  }
  PoseRecovery pose = RecoverPose(E, x1n, x2n, nullptr);
  if (cam2_from_cam1) *cam2_from_cam1 = pose.cam2_from_cam1;
  if (in_front) *in_front = std::move(pose.in_front);
  return pose.num_in_front;
}

Eigen::Vector3d TriangulatePoint(const Rigid3& cam2_from_cam1,
                                 const Eigen::Vector2d& x1n,
                                 const Eigen::Vector2d& x2n) {
  const Eigen::Matrix<double, 3, 4> P2 = cam2_from_cam1.Matrix();
  Eigen::Matrix4d A;
  A.row(0) << -1.0, 0.0, x1n.x(), 0.0;
  A.row(1) << 0.0, -1.0, x1n.y(), 0.0;
  A.row(2) = x2n.x() * P2.row(2) - P2.row(0);
  A.row(3) = x2n.y() * P2.row(2) - P2.row(1);
  if (!A.allFinite())
    return Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  const Eigen::JacobiSVD<Eigen::Matrix4d> svd(A, Eigen::ComputeFullV);
  const Eigen::Vector4d X = svd.matrixV().col(3);
  return X.head<3>() / X(3);  // infinite for a point at infinity
}

double TriangulationAngle(const Rigid3& cam2_from_cam1,
                          const Eigen::Vector3d& point_cam1) {
  const Eigen::Vector3d ray1 = point_cam1;
  const Eigen::Vector3d ray2 = point_cam1 - cam2_from_cam1.Center();
  const double sine = ray1.cross(ray2).norm();
  const double cosine = ray1.dot(ray2);
  if (!(sine > 0.0) && !(std::abs(cosine) > 0.0)) return 0.0;
  return std::atan2(sine, cosine);
}

// --- RANSAC
// ---------------------------------------------------------------------

TwoViewModelResult EstimateEssentialRansac(const Points2D& x1n,
                                           const Points2D& x2n,
                                           const RansacOptions& options) {
  return RunTwoViewRansac<EssentialEstimator, EssentialParameterization>(
      x1n, x2n, options);
}

TwoViewModelResult EstimateFundamentalRansac(const Points2D& x1,
                                             const Points2D& x2,
                                             const RansacOptions& options) {
  return RunTwoViewRansac<FundamentalEstimator, FundamentalParameterization>(
      x1, x2, options);
}

TwoViewModelResult EstimateHomographyRansac(const Points2D& x1,
                                            const Points2D& x2,
                                            const RansacOptions& options) {
  return RunTwoViewRansac<HomographyEstimator>(x1, x2, options);
}

// --- Model selection
// ----------------------------------------------------------

const char* TwoViewConfigName(TwoViewConfig config) {
  switch (config) {
    case TwoViewConfig::kUnverified:
      return "unverified";
    case TwoViewConfig::kDegenerate:
      return "degenerate";
    case TwoViewConfig::kCalibrated:
      return "calibrated";
    case TwoViewConfig::kUncalibrated:
      return "uncalibrated";
    case TwoViewConfig::kPlanar:
      return "planar";
    case TwoViewConfig::kPanoramic:
      return "panoramic";
    case TwoViewConfig::kPlanarOrPanoramic:
      return "planar_or_panoramic";
  }
  return "unknown";
}

Status TwoViewOptions::Check() const {
  if (min_inliers < 1) {
    return InvalidArgument("TwoViewOptions.min_inliers must be >= 1, got " +
                           std::to_string(min_inliers));
  }
  if (!(std::isfinite(max_error_px) && max_error_px > 0.0)) {
    return InvalidArgument(
        "TwoViewOptions.max_error_px (the RANSAC inlier threshold in pixels) "
        "must be a finite "
        "number > 0, got " +
        FormatValue(max_error_px));
  }
  if (!(confidence > 0.0 && confidence <= 1.0)) {
    return InvalidArgument("TwoViewOptions.confidence must be in (0, 1], got " +
                           FormatValue(confidence));
  }
  if (max_iterations < 1) {
    return InvalidArgument("TwoViewOptions.max_iterations must be >= 1, got " +
                           std::to_string(max_iterations));
  }
  if (!(std::isfinite(max_h_inlier_ratio) && max_h_inlier_ratio >= 0.0)) {
    return InvalidArgument(
        "TwoViewOptions.max_h_inlier_ratio (H inliers / E or F inliers above "
        "which the pair "
        "is planar or panoramic) must be a finite number >= 0, got " +
        FormatValue(max_h_inlier_ratio));
  }
  if (!(min_tri_angle_deg >= 0.0 && min_tri_angle_deg < 180.0)) {
    return InvalidArgument(
        "TwoViewOptions.min_tri_angle_deg must be in [0, 180), got " +
        FormatValue(min_tri_angle_deg));
  }
  if (!(min_e_f_inlier_ratio >= 0.0 && min_e_f_inlier_ratio <= 1.0)) {
    return InvalidArgument(
        "TwoViewOptions.min_e_f_inlier_ratio must be in [0, 1], got " +
        FormatValue(min_e_f_inlier_ratio));
  }
  return Status::Ok();
}

namespace {

Status CheckCamera(const Camera& camera, const char* name) {
  const Status status = camera.Check();
  if (!status.ok())
    return InvalidArgument(std::string(name) + ": " + status.message());
  for (double p : camera.params) {
    if (!std::isfinite(p)) {
      return InvalidArgument(std::string(name) +
                             ": camera parameters must be finite, got " +
                             FormatValue(p));
    }
  }
  const double focal = camera.MeanFocal();
  if (!(focal > 0.0)) {
    return InvalidArgument(std::string(name) +
                           ": the focal length must be > 0, got " +
                           FormatValue(focal));
  }
  return Status::Ok();
}

double MedianDisplacement(const Points2D& x1, const Points2D& x2,
                          const std::vector<size_t>& indices) {
  std::vector<double> d;
  d.reserve(indices.size());
  for (size_t i : indices) d.push_back((x2[i] - x1[i]).norm());
  return Median(std::move(d));
}

std::string Plural(size_t n, const char* singular, const char* plural) {
  return std::to_string(n) + " " + (n == 1 ? singular : plural);
}

}  // namespace

TwoViewGeometry EstimateTwoViewGeometry(const Points2D& x1, const Points2D& x2,
                                        const Camera* camera1,
                                        const Camera* camera2,
                                        const TwoViewOptions& options) {
  TwoViewGeometry g;
  const auto finish = [&g](TwoViewConfig config, std::string reason) {
    g.config = config;
    g.reason = std::move(reason);
    if (config == TwoViewConfig::kUnverified ||
        config == TwoViewConfig::kDegenerate) {
      g.inliers.clear();
      g.cam2_from_cam1 = Rigid3();
      g.median_tri_angle_deg = 0.0;
    }
    return g;
  };

  if (const Status s = options.Check(); !s.ok())
    return finish(TwoViewConfig::kUnverified, s.message());
  if (x1.size() != x2.size()) {
    return finish(TwoViewConfig::kUnverified,
                  "x1 has " + Plural(x1.size(), "point", "points") +
                      " but x2 has " + Plural(x2.size(), "point", "points") +
                      "; they must correspond one to one");
  }
  if (x1.empty()) return finish(TwoViewConfig::kUnverified, "no matches");
  const bool calibrated = camera1 != nullptr && camera2 != nullptr;
  double mean_focal = 0.0;
  if (calibrated) {
    if (const Status s = CheckCamera(*camera1, "camera1"); !s.ok())
      return finish(TwoViewConfig::kUnverified, s.message());
    if (const Status s = CheckCamera(*camera2, "camera2"); !s.ok())
      return finish(TwoViewConfig::kUnverified, s.message());
    mean_focal = 0.5 * (camera1->MeanFocal() + camera2->MeanFocal());
  }

  // Usable matches: finite pixels (and finite normalized coordinates).
  std::vector<uint32_t> original;  // index into x1/x2 of each usable match
  Points2D p1, p2, n1, n2;
  original.reserve(x1.size());
  p1.reserve(x1.size());
  p2.reserve(x1.size());
  for (size_t i = 0; i < x1.size(); ++i) {
    if (!IsFinite(x1[i]) || !IsFinite(x2[i])) continue;
    Eigen::Vector2d a, b;
    if (calibrated) {
      NormalizedFromImage(camera1->model, camera1->params.data(), x1[i].x(),
                          x1[i].y(), &a.x(), &a.y());
      NormalizedFromImage(camera2->model, camera2->params.data(), x2[i].x(),
                          x2[i].y(), &b.x(), &b.y());
      if (!IsFinite(a) || !IsFinite(b)) continue;
      n1.push_back(a);
      n2.push_back(b);
    }
    original.push_back(static_cast<uint32_t>(i));
    p1.push_back(x1[i]);
    p2.push_back(x2[i]);
  }
  const size_t num_usable = original.size();
  const size_t num_dropped = x1.size() - num_usable;
  const std::string dropped_note =
      num_dropped == 0 ? ""
                       : " (" + std::to_string(num_dropped) + " of " +
                             std::to_string(x1.size()) +
                             " dropped for non-finite coordinates)";
  const size_t min_sample = calibrated ? 5 : 7;
  if (num_usable < min_sample) {
    return finish(
        TwoViewConfig::kUnverified,
        Plural(num_usable, "usable match", "usable matches") + dropped_note +
            ", fewer than the " + std::to_string(min_sample) + " " +
            (calibrated ? "an essential" : "a fundamental") + " matrix needs");
  }
  const size_t min_inliers = static_cast<size_t>(options.min_inliers);
  if (num_usable < min_inliers) {
    return finish(TwoViewConfig::kUnverified,
                  Plural(num_usable, "match", "matches") + dropped_note +
                      ", below min_inliers " + std::to_string(min_inliers));
  }

  std::vector<size_t> all(num_usable);
  for (size_t i = 0; i < num_usable; ++i) all[i] = i;
  const double displacement = MedianDisplacement(p1, p2, all);
  if (!(displacement >= kMinMedianDisplacementPx)) {
    return finish(TwoViewConfig::kDegenerate,
                  "median displacement of the matches is " +
                      FormatDouble(displacement) + " px (below " +
                      FormatDouble(kMinMedianDisplacementPx, 1) +
                      " px): no camera motion (identical images?)");
  }

  RansacOptions ransac;
  ransac.confidence = options.confidence;
  ransac.max_iterations = options.max_iterations;
  ransac.min_iterations = 0;
  ransac.max_error = options.max_error_px;

  RansacOptions f_options = ransac;
  f_options.seed = options.seed + 1;
  const TwoViewModelResult F = EstimateFundamentalRansac(p1, p2, f_options);
  TwoViewModelResult E;
  if (calibrated) {
    RansacOptions e_options = ransac;
    e_options.seed = options.seed;
    e_options.max_error = 0.5 * (options.max_error_px / camera1->MeanFocal() +
                                 options.max_error_px / camera2->MeanFocal());
    if (const Status s = e_options.Check(); !s.ok()) {
      return finish(
          TwoViewConfig::kUnverified,
          "the focal lengths (mean " + FormatValue(mean_focal) +
              ") give an unusable threshold in normalized coordinates: " +
              s.message());
    }
    E = EstimateEssentialRansac(n1, n2, e_options);
  }
  const size_t num_e = E.success ? E.num_inliers : 0;
  const size_t num_f = F.success ? F.num_inliers : 0;

  // H only decides when it has more than max_h_inlier_ratio times the E or F
  // inliers (or, without a usable E or F, min_inliers). Its RANSAC runs just
  // long enough to find such a plane with the wanted confidence: on
  // non-planar scenes it would otherwise always run max_iterations, and
  // num_h (hence h_f_inlier_ratio) is then a lower bound.
  const size_t num_epipolar = calibrated ? std::min(num_e, num_f) : num_f;
  const size_t h_needed =
      num_epipolar >= min_inliers
          ? static_cast<size_t>(std::floor(options.max_h_inlier_ratio *
                                           static_cast<double>(num_epipolar))) +
                1
          : min_inliers;
  RansacOptions h_options = ransac;
  h_options.seed = options.seed + 2;
  h_options.max_iterations = static_cast<int>(
      RansacRequiredTrials(h_needed, num_usable, 4, options.confidence,
                           static_cast<size_t>(options.max_iterations)));
  const TwoViewModelResult H = EstimateHomographyRansac(p1, p2, h_options);
  const size_t num_h = H.success ? H.num_inliers : 0;
  if (E.success) g.E = E.matrix;
  if (F.success) g.F = F.matrix;
  if (H.success) g.H = H.matrix;

  const auto ratio = [](size_t a, size_t b) {
    return b == 0 ? 0.0 : static_cast<double>(a) / static_cast<double>(b);
  };
  const bool e_consistent_with_f =
      num_f == 0 || ratio(num_e, num_f) >= options.min_e_f_inlier_ratio;

  std::vector<size_t> selected;  // indices into the usable matches
  if (calibrated && num_e >= min_inliers && e_consistent_with_f) {
    g.h_f_inlier_ratio = ratio(num_h, num_e);
    const std::vector<size_t> e_inliers = MaskIndices(E.inlier_mask);
    const PoseRecovery pose = RecoverPose(E.matrix, n1, n2, &e_inliers);
    std::vector<double> angles;
    for (size_t k = 0; k < e_inliers.size(); ++k)
      if (pose.in_front[k]) angles.push_back(pose.angles[k]);
    g.median_tri_angle_deg = Median(std::move(angles)) * kRadToDeg;
    g.cam2_from_cam1 = pose.cam2_from_cam1;
    selected = e_inliers;
    if (g.h_f_inlier_ratio > options.max_h_inlier_ratio) {
      if (g.median_tri_angle_deg < options.min_tri_angle_deg) {
        // Pure rotation: every E = [t]x R fits, so E's inliers include
        // outliers near arbitrary epipolar lines; H's are the clean set.
        g.config = TwoViewConfig::kPanoramic;
        selected = MaskIndices(H.inlier_mask);
        g.cam2_from_cam1 = Rigid3(RotationFromBearings(n1, n2, selected),
                                  Eigen::Vector3d::Zero());
      } else {
        g.config = TwoViewConfig::kPlanar;
        if (num_h > num_e) selected = MaskIndices(H.inlier_mask);
      }
    } else {
      g.config = TwoViewConfig::kCalibrated;
    }
  } else if (num_f >= min_inliers) {
    g.h_f_inlier_ratio = ratio(num_h, num_f);
    selected = MaskIndices(F.inlier_mask);
    if (g.h_f_inlier_ratio > options.max_h_inlier_ratio) {
      g.config = TwoViewConfig::kPlanarOrPanoramic;
      if (num_h > num_f) selected = MaskIndices(H.inlier_mask);
    } else {
      g.config = TwoViewConfig::kUncalibrated;
    }
  } else if (num_h >= min_inliers) {
    g.h_f_inlier_ratio = ratio(num_h, std::max(num_e, num_f));
    selected = MaskIndices(H.inlier_mask);
    g.config = TwoViewConfig::kPlanarOrPanoramic;
  } else {
    const size_t best = std::max({num_e, num_f, num_h});
    return finish(TwoViewConfig::kUnverified,
                  Plural(best, "inlier", "inliers") + ", below min_inliers " +
                      std::to_string(min_inliers));
  }

  // Identical images with outliers: the zero-motion matches win RANSAC.
  const double inlier_displacement = MedianDisplacement(p1, p2, selected);
  if (!(inlier_displacement >= kMinMedianDisplacementPx)) {
    return finish(TwoViewConfig::kDegenerate,
                  "median displacement of the " +
                      Plural(selected.size(), "inlier", "inliers") + " is " +
                      FormatDouble(inlier_displacement) + " px (below " +
                      FormatDouble(kMinMedianDisplacementPx, 1) +
                      " px): no camera motion (identical images?)");
  }
  g.inliers.reserve(selected.size());
  for (size_t i : selected) g.inliers.push_back(original[i]);
  return g;
}

}  // namespace percept::geometry
