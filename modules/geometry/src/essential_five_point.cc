// The five-point relative pose solver (Nistér 2004, in the formulation of
// Stewénius, Engels and Nistér 2006, "Recent developments on direct relative
// orientation"):
//
//   1. The 5 epipolar constraints x2^T E x1 = 0 are linear in the 9 entries of
//      E; their null space is 4-dimensional: E = x X + y Y + z Z + W.
//   2. An essential matrix satisfies det(E) = 0 and the 9 trace constraints
//      2 E E^T E - tr(E E^T) E = 0: 10 cubic equations in (x, y, z), written
//      as a 10x20 matrix over the 20 monomials of degree <= 3.
//   3. Gauss-Jordan elimination of the 10 cubic monomials expresses each of
//      them in the 10 monomials of degree <= 2, which form a basis of the
//      quotient ring (the system has 10 complex solutions).
//   4. Multiplication by x in that basis is a 10x10 action matrix; its
//      characteristic polynomial is the degree-10 polynomial of Nistér, its
//      eigenvalues are the roots (x) and its eigenvectors the basis monomials
//      evaluated at each solution, from which (x, y, z) are read off. Finding
//      the roots as eigenvalues (Eigen's real Schur decomposition) is robust:
//      no polynomial coefficients are formed, no bracketing is needed.
//   5. A few Gauss-Newton steps on the 10 cubics polish each real solution.
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <array>
#include <cmath>
#include <complex>
#include <vector>

#include "percept/geometry/two_view.h"

namespace percept::geometry {
namespace {

// Monomials of degree <= 3 in (x, y, z), by decreasing degree; the first ten
// (the cubics) are eliminated, the last ten form the quotient-ring basis.
constexpr int kNumMonomials = 20;
constexpr int kExponents[kNumMonomials][3] = {
    {3, 0, 0}, {2, 1, 0}, {1, 2, 0},
    {0, 3, 0}, {2, 0, 1},  // x3 x2y xy2 y3 x2z
    {1, 1, 1}, {0, 2, 1}, {1, 0, 2},
    {0, 1, 2}, {0, 0, 3},  // xyz y2z xz2 yz2 z3
    {2, 0, 0}, {1, 1, 0}, {0, 2, 0},
    {1, 0, 1}, {0, 1, 1},  // x2 xy y2 xz yz
    {0, 0, 2}, {1, 0, 0}, {0, 1, 0},
    {0, 0, 1}, {0, 0, 0},  // z2 x y z 1
};
// Index of the first monomial of degree <= d.
constexpr int kFirstOfDegree[4] = {19, 16, 10, 0};

// A polynomial of degree <= 3: coefficients over the monomials above.
using Poly = std::array<double, kNumMonomials>;

struct MonomialTables {
  // product[i][j]: index of monomial_i * monomial_j, or -1 above degree 3.
  int product[kNumMonomials][kNumMonomials];

  MonomialTables() {
    int index[4][4][4];
    for (auto& a : index)
      for (auto& b : a)
        for (int& c : b) c = -1;
    for (int i = 0; i < kNumMonomials; ++i)
      index[kExponents[i][0]][kExponents[i][1]][kExponents[i][2]] = i;
    for (int i = 0; i < kNumMonomials; ++i) {
      for (int j = 0; j < kNumMonomials; ++j) {
        const int a = kExponents[i][0] + kExponents[j][0];
        const int b = kExponents[i][1] + kExponents[j][1];
        const int c = kExponents[i][2] + kExponents[j][2];
        product[i][j] = (a + b + c <= 3) ? index[a][b][c] : -1;
      }
    }
  }
};

const MonomialTables& Tables() {
  static const MonomialTables tables;
  return tables;
}

// p * q for p of degree <= dp and q of degree <= dq, dp + dq <= 3.
Poly Multiply(const Poly& p, int dp, const Poly& q, int dq) {
  const MonomialTables& t = Tables();
  Poly out{};
  for (int i = kFirstOfDegree[dp]; i < kNumMonomials; ++i) {
    if (p[i] == 0.0) continue;
    for (int j = kFirstOfDegree[dq]; j < kNumMonomials; ++j)
      out[t.product[i][j]] += p[i] * q[j];
  }
  return out;
}

void AddScaled(const Poly& p, double s, Poly* out) {
  for (int i = 0; i < kNumMonomials; ++i) (*out)[i] += s * p[i];
}

using Matrix10x20 = Eigen::Matrix<double, 10, kNumMonomials>;
using Matrix10 = Eigen::Matrix<double, 10, 10>;
using Vector9 = Eigen::Matrix<double, 9, 1>;

// The 10 cubic constraints on E = x X + y Y + z Z + W (entries row-major).
Matrix10x20 ConstraintMatrix(const Vector9& X, const Vector9& Y,
                             const Vector9& Z, const Vector9& W) {
  // E[r][c] as linear polynomials.
  Poly e[3][3];
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      const int k = 3 * r + c;
      e[r][c] = Poly{};
      e[r][c][16] = X(k);
      e[r][c][17] = Y(k);
      e[r][c][18] = Z(k);
      e[r][c][19] = W(k);
    }
  }
  // E E^T (quadratic, symmetric).
  Poly eet[3][3];
  for (int r = 0; r < 3; ++r) {
    for (int c = r; c < 3; ++c) {
      eet[r][c] = Poly{};
      for (int k = 0; k < 3; ++k)
        AddScaled(Multiply(e[r][k], 1, e[c][k], 1), 1.0, &eet[r][c]);
      if (c != r) eet[c][r] = eet[r][c];
    }
  }
  // L = 2 E E^T - tr(E E^T) I; the trace constraints are L E = 0.
  Poly trace = eet[0][0];
  AddScaled(eet[1][1], 1.0, &trace);
  AddScaled(eet[2][2], 1.0, &trace);
  Poly lhs[3][3];
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      lhs[r][c] = Poly{};
      AddScaled(eet[r][c], 2.0, &lhs[r][c]);
      if (r == c) AddScaled(trace, -1.0, &lhs[r][c]);
    }
  }

  Matrix10x20 A;
  // Row 0: det(E) by cofactors of the first row.
  {
    Poly m0 = Multiply(e[1][1], 1, e[2][2], 1);
    AddScaled(Multiply(e[1][2], 1, e[2][1], 1), -1.0, &m0);
    Poly m1 = Multiply(e[1][0], 1, e[2][2], 1);
    AddScaled(Multiply(e[1][2], 1, e[2][0], 1), -1.0, &m1);
    Poly m2 = Multiply(e[1][0], 1, e[2][1], 1);
    AddScaled(Multiply(e[1][1], 1, e[2][0], 1), -1.0, &m2);
    Poly det = Multiply(m0, 2, e[0][0], 1);
    AddScaled(Multiply(m1, 2, e[0][1], 1), -1.0, &det);
    AddScaled(Multiply(m2, 2, e[0][2], 1), 1.0, &det);
    for (int i = 0; i < kNumMonomials; ++i) A(0, i) = det[i];
  }
  // Rows 1..9: (L E)[r][c].
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      Poly p{};
      for (int k = 0; k < 3; ++k)
        AddScaled(Multiply(lhs[r][k], 2, e[k][c], 1), 1.0, &p);
      for (int i = 0; i < kNumMonomials; ++i) A(1 + 3 * r + c, i) = p[i];
    }
  }
  return A;
}

// Gauss-Jordan elimination of the first 10 columns with partial pivoting.
// On success the left block is the identity and B = A.rightCols<10>().
bool GaussJordan(Matrix10x20* A) {
  for (int r = 0; r < 10; ++r) {
    const double n = A->row(r).norm();
    if (!(n > 0.0)) return false;
    A->row(r) /= n;
  }
  for (int col = 0; col < 10; ++col) {
    int pivot = col;
    for (int r = col + 1; r < 10; ++r)
      if (std::abs((*A)(r, col)) > std::abs((*A)(pivot, col))) pivot = r;
    if (!(std::abs((*A)(pivot, col)) > 1e-13)) return false;
    if (pivot != col) A->row(pivot).swap(A->row(col));
    A->row(col) /= (*A)(col, col);
    for (int r = 0; r < 10; ++r) {
      if (r == col) continue;
      const double f = (*A)(r, col);
      if (f != 0.0) A->row(r) -= f * A->row(col);
    }
  }
  return A->allFinite();
}

// Values and gradient of the 10 cubics at (x, y, z).
void EvaluateConstraints(const Matrix10x20& A, const Eigen::Vector3d& v,
                         Eigen::Matrix<double, 10, 1>* f,
                         Eigen::Matrix<double, 10, 3>* J) {
  double pw[3][4];
  for (int k = 0; k < 3; ++k) {
    pw[k][0] = 1.0;
    for (int e = 1; e < 4; ++e) pw[k][e] = pw[k][e - 1] * v(k);
  }
  Eigen::Matrix<double, kNumMonomials, 1> m;
  Eigen::Matrix<double, kNumMonomials, 3> dm;
  for (int i = 0; i < kNumMonomials; ++i) {
    const int* e = kExponents[i];
    m(i) = pw[0][e[0]] * pw[1][e[1]] * pw[2][e[2]];
    for (int k = 0; k < 3; ++k) {
      if (e[k] == 0) {
        dm(i, k) = 0.0;
        continue;
      }
      double d = e[k] * pw[k][e[k] - 1];
      for (int o = 0; o < 3; ++o)
        if (o != k) d *= pw[o][e[o]];
      dm(i, k) = d;
    }
  }
  *f = A * m;
  *J = A * dm;
}

// Gauss-Newton on the (consistent, overdetermined) cubic system.
void Polish(const Matrix10x20& A, Eigen::Vector3d* v) {
  Eigen::Matrix<double, 10, 1> f;
  Eigen::Matrix<double, 10, 3> J;
  EvaluateConstraints(A, *v, &f, &J);
  double cost = f.squaredNorm();
  for (int iter = 0; iter < 3; ++iter) {
    const Eigen::Vector3d step =
        (J.transpose() * J).ldlt().solve(-J.transpose() * f);
    if (!step.allFinite()) return;
    const Eigen::Vector3d candidate = *v + step;
    Eigen::Matrix<double, 10, 1> f_new;
    Eigen::Matrix<double, 10, 3> J_new;
    EvaluateConstraints(A, candidate, &f_new, &J_new);
    const double new_cost = f_new.squaredNorm();
    if (!(new_cost < cost)) return;
    *v = candidate;
    f = f_new;
    J = J_new;
    cost = new_cost;
  }
}

}  // namespace

std::vector<Eigen::Matrix3d> EssentialFivePoint(const Points2D& x1,
                                                const Points2D& x2) {
  std::vector<Eigen::Matrix3d> solutions;
  if (x1.size() != x2.size() || x1.size() < 5) return solutions;
  const Eigen::Index n = static_cast<Eigen::Index>(x1.size());
  Eigen::Matrix<double, Eigen::Dynamic, 9> Q(n, 9);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector2d& a = x1[static_cast<size_t>(i)];
    const Eigen::Vector2d& b = x2[static_cast<size_t>(i)];
    if (!a.allFinite() || !b.allFinite()) return solutions;
    Q.row(i) << b.x() * a.x(), b.x() * a.y(), b.x(), b.y() * a.x(),
        b.y() * a.y(), b.y(), a.x(), a.y(), 1.0;
  }
  // The null space (the 4 right singular vectors of the smallest singular
  // values; exact for 5 points, least squares for more).
  const Eigen::JacobiSVD<Eigen::Matrix<double, Eigen::Dynamic, 9>> svd(
      Q, Eigen::ComputeFullV);
  const auto& s = svd.singularValues();
  if (!(s(4) > 1e-10 * s(0))) return solutions;  // dependent constraints
  const Eigen::Matrix<double, 9, 9>& V = svd.matrixV();
  const Vector9 X = V.col(5), Y = V.col(6), Z = V.col(7), W = V.col(8);

  const Matrix10x20 constraints = ConstraintMatrix(X, Y, Z, W);
  Matrix10x20 reduced = constraints;
  if (!GaussJordan(&reduced)) return solutions;
  const Matrix10 B = reduced.rightCols<10>();

  // Basis b = [x2 xy y2 xz yz z2 x y z 1]; M b = x b at every solution.
  Matrix10 M = Matrix10::Zero();
  constexpr int kRowOfXTimesBasis[6] = {0, 1, 2,
                                        4, 5, 7};  // x3 x2y xy2 x2z xyz xz2
  for (int i = 0; i < 6; ++i) M.row(i) = -B.row(kRowOfXTimesBasis[i]);
  M(6, 0) = 1.0;  // x * x  = x2
  M(7, 1) = 1.0;  // x * y  = xy
  M(8, 3) = 1.0;  // x * z  = xz
  M(9, 6) = 1.0;  // x * 1  = x

  const Eigen::EigenSolver<Matrix10> eig(M, /*computeEigenvectors=*/true);
  if (eig.info() != Eigen::Success) return solutions;
  const Eigen::Matrix<std::complex<double>, 10, 10> vectors =
      eig.eigenvectors();
  for (int k = 0; k < 10; ++k) {
    const std::complex<double> lambda = eig.eigenvalues()(k);
    if (std::abs(lambda.imag()) > 1e-6 * (1.0 + std::abs(lambda.real())))
      continue;
    const auto v = vectors.col(k);
    if (!(std::abs(v(9)) > 1e-12 * v.norm())) continue;  // at infinity
    Eigen::Vector3d xyz((v(6) / v(9)).real(), (v(7) / v(9)).real(),
                        (v(8) / v(9)).real());
    if (!xyz.allFinite()) continue;
    Polish(constraints, &xyz);
    const Vector9 e = xyz(0) * X + xyz(1) * Y + xyz(2) * Z + W;
    Eigen::Matrix3d E;
    E << e(0), e(1), e(2), e(3), e(4), e(5), e(6), e(7), e(8);
    const double norm = E.norm();
    if (!(norm > 0.0) || !std::isfinite(norm)) continue;
    solutions.push_back(E / norm);
  }
  return solutions;
}

}  // namespace percept::geometry
