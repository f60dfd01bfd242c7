#include "percept/cloud/normals.h"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "percept/cloud/kdtree.h"
#include "percept/core/parallel.h"
#include "symmetric_eigen.h"

namespace percept::cloud {
namespace {

constexpr size_t kBlock = 256;  // points per parallel work item
constexpr float kNanF = std::numeric_limits<float>::quiet_NaN();

// The neighbourhood of point i (at p, in the tree): kNN, or the hybrid
// radius search capped at k (Open3D's), started from the point's own leaf.
void Neighbours(const KdTree& tree, const Eigen::Vector3d& p, int i, const NormalOptions& options,
                std::vector<int>* idx, std::vector<double>* d2) {
  if (options.radius > 0) {
    tree.KnnFrom(p, i, options.k, idx, d2, options.radius * options.radius);
  } else {
    tree.KnnFrom(p, i, options.k, idx, d2);
  }
}

// Per-worker scratch vectors.
struct Scratch {
  std::vector<int> idx;
  std::vector<double> d2;
};

}  // namespace

Status NormalOptions::Check() const {
  if (k < 3) return InvalidArgument("normals: k must be >= 3 (got " + std::to_string(k) + ")");
  if (!(radius >= 0) || !std::isfinite(radius)) {
    return InvalidArgument("normals: radius must be a finite value >= 0 (0 = plain kNN), got " +
                           std::to_string(radius));
  }
  if (viewpoint && !viewpoint->allFinite()) {
    return InvalidArgument("normals: the viewpoint must be finite");
  }
  if (threads < 0) {
    return InvalidArgument("normals: threads must be >= 0 (0 = all cores), got " +
                           std::to_string(threads));
  }
  return Status::Ok();
}

Status EstimateNormals(PointSet* points, const NormalOptions& options,
                       Eigen::VectorXf* surface_variation) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  PERCEPT_RETURN_IF_ERROR(points->Check());
  const size_t n = points->size();
  points->normals.resize(3, static_cast<Eigen::Index>(n));
  if (surface_variation != nullptr) surface_variation->resize(static_cast<Eigen::Index>(n));
  if (n == 0) return Status::Ok();
  const KdTree tree(points->positions);
  // The viewpoint in the cloud's local frame.
  const Eigen::Vector3d view = options.viewpoint.value_or(Eigen::Vector3d::Zero()) - points->origin;
  const size_t blocks = (n + kBlock - 1) / kBlock;
  const int threads = ResolveThreads(options.threads, blocks);
  std::vector<Scratch> scratch(static_cast<size_t>(threads));
  const Eigen::Matrix3Xd& pos = points->positions;
  return ParallelFor(blocks, threads, [&](size_t b, int worker) {
    Scratch& s = scratch[static_cast<size_t>(worker)];
    const size_t end = std::min(n, (b + 1) * kBlock);
    for (size_t i = b * kBlock; i < end; ++i) {
      const Eigen::Index ii = static_cast<Eigen::Index>(i);
      Eigen::Vector3f normal = Eigen::Vector3f::Constant(kNanF);
      float variation = kNanF;
      const Eigen::Vector3d p = pos.col(ii);
      if (p.allFinite()) {
        Neighbours(tree, p, static_cast<int>(i), options, &s.idx, &s.d2);
        if (s.idx.size() >= 3) {
          // Covariance about the neighbourhood mean, relative to p (exact
          // for large coordinates).
          Eigen::Vector3d sum = Eigen::Vector3d::Zero();
          Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();
          for (int j : s.idx) {
            const Eigen::Vector3d d = pos.col(j) - p;
            sum += d;
            outer.noalias() += d * d.transpose();
          }
          const double m = static_cast<double>(s.idx.size());
          const Eigen::Vector3d mean = sum / m;
          const Eigen::Matrix3d cov = outer / m - mean * mean.transpose();
          Eigen::Vector3d evals;
          Eigen::Matrix3d evecs;
          SymmetricEigen3(cov, &evals, &evecs);
          const double total = evals.sum();
          if (total > 0 && evals(1) > 0) {
            Eigen::Vector3d nd = evecs.col(0);
            if (nd.dot(view - p) < 0) nd = -nd;
            normal = nd.normalized().cast<float>();
            variation = static_cast<float>(std::max(0.0, evals(0)) / total);
          }
        }
      }
      points->normals.col(ii) = normal;
      if (surface_variation != nullptr) (*surface_variation)(ii) = variation;
    }
    return Status::Ok();
  });
}

StatusOr<Curvatures> PrincipalCurvatures(const PointSet& points, const NormalOptions& options) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  PERCEPT_RETURN_IF_ERROR(points.Check());
  if (!points.HasNormals()) {
    return FailedPrecondition(
        "principal curvatures need normals: the cloud has none (run EstimateNormals first)");
  }
  const size_t n = points.size();
  const Eigen::Index nn = static_cast<Eigen::Index>(n);
  Curvatures out;
  out.k1.setConstant(nn, kNanF);
  out.k2.setConstant(nn, kNanF);
  out.gaussian.setConstant(nn, kNanF);
  out.mean.setConstant(nn, kNanF);
  out.direction1.setConstant(3, nn, kNanF);
  if (n == 0) return out;
  const KdTree tree(points.positions);
  const size_t blocks = (n + kBlock - 1) / kBlock;
  const int threads = ResolveThreads(options.threads, blocks);
  std::vector<Scratch> scratch(static_cast<size_t>(threads));
  const Eigen::Matrix3Xd& pos = points.positions;
  Status status = ParallelFor(blocks, threads, [&](size_t b, int worker) {
    Scratch& s = scratch[static_cast<size_t>(worker)];
    const size_t end = std::min(n, (b + 1) * kBlock);
    for (size_t i = b * kBlock; i < end; ++i) {
      const Eigen::Index ii = static_cast<Eigen::Index>(i);
      const Eigen::Vector3d p = pos.col(ii);
      const Eigen::Vector3d nz = points.normals.col(ii).cast<double>();
      if (!p.allFinite() || !nz.allFinite() || !(nz.norm() > 0.5)) continue;
      Neighbours(tree, p, static_cast<int>(i), options, &s.idx, &s.d2);
      if (s.idx.size() < 6) continue;
      // Tangent frame (u, v, w): w is the normal.
      const Eigen::Vector3d w = nz.normalized();
      Eigen::Vector3d u = std::abs(w.x()) < 0.9 ? Eigen::Vector3d::UnitX().cross(w)
                                                : Eigen::Vector3d::UnitY().cross(w);
      u.normalize();
      const Eigen::Vector3d v = w.cross(u);
      // Scale of the neighbourhood, for conditioning.
      double h2 = 0;
      for (double d : s.d2) h2 = std::max(h2, d);
      if (!(h2 > 0)) continue;
      const double h = std::sqrt(h2);
      // Least squares: z = a x^2 + b x y + c y^2 + d x + e y + f, with x, y
      // scaled by 1/h; the linear and constant terms absorb a slightly
      // tilted or offset normal.
      Eigen::Matrix<double, 6, 6> ata = Eigen::Matrix<double, 6, 6>::Zero();
      Eigen::Matrix<double, 6, 1> atb = Eigen::Matrix<double, 6, 1>::Zero();
      for (int j : s.idx) {
        const Eigen::Vector3d d = pos.col(j) - p;
        const double x = d.dot(u) / h, y = d.dot(v) / h, z = d.dot(w) / h;
        Eigen::Matrix<double, 6, 1> row;
        row << x * x, x * y, y * y, x, y, 1.0;
        ata.selfadjointView<Eigen::Upper>().rankUpdate(row);
        atb += row * z;
      }
      const Eigen::Matrix<double, 6, 6> full = ata.selfadjointView<Eigen::Upper>();
      const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(full);
      if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) continue;
      const Eigen::Matrix<double, 6, 1> c = ldlt.solve(atb);
      // Well-posed only when the fit is not rank deficient (collinear
      // neighbours): check the smallest pivot against the largest.
      const auto diag = ldlt.vectorD();
      if (!(diag.minCoeff() > 1e-12 * diag.maxCoeff())) continue;
      // Derivatives of z(x, y) in metres at (0, 0).
      const double fx = c(3), fy = c(4);
      const double fxx = 2 * c(0) / h, fxy = c(1) / h, fyy = 2 * c(2) / h;
      const double wn = std::sqrt(1 + fx * fx + fy * fy);
      // First and second fundamental forms of (x, y, z(x, y)); the second
      // with the sign that makes a surface bending away from its normal
      // positive.
      Eigen::Matrix2d first;
      first << 1 + fx * fx, fx * fy, fx * fy, 1 + fy * fy;
      Eigen::Matrix2d second;
      second << -fxx / wn, -fxy / wn, -fxy / wn, -fyy / wn;
      // Generalised symmetric eigenproblem second x = k first x through the
      // Cholesky factor of the first form: L^-1 second L^-T.
      const Eigen::LLT<Eigen::Matrix2d> llt(first);
      const Eigen::Matrix2d l = llt.matrixL();
      const Eigen::Matrix2d li = l.inverse();
      const Eigen::Matrix2d m = li * second * li.transpose();
      // Closed form 2x2 symmetric eigen decomposition.
      const double tr = m(0, 0) + m(1, 1);
      const double half_diff = 0.5 * (m(0, 0) - m(1, 1));
      const double disc = std::sqrt(half_diff * half_diff + m(0, 1) * m(0, 1));
      const double k1 = 0.5 * tr + disc, k2 = 0.5 * tr - disc;
      // Eigenvector of k1 in the whitened coordinates.
      Eigen::Vector2d e;
      if (half_diff >= 0) {
        e = Eigen::Vector2d(half_diff + disc, m(0, 1));
      } else {
        e = Eigen::Vector2d(m(0, 1), disc - half_diff);
      }
      if (!(e.norm() > 0)) e = Eigen::Vector2d(1, 0);  // umbilic: any direction
      const Eigen::Vector2d param = li.transpose() * e;
      // Tangent vector param.x * r_x + param.y * r_y, r_x = (1, 0, fx).
      const Eigen::Vector3d dir =
          (param.x() * u + param.y() * v + (param.x() * fx + param.y() * fy) * w).normalized();
      out.k1(ii) = static_cast<float>(k1);
      out.k2(ii) = static_cast<float>(k2);
      out.gaussian(ii) = static_cast<float>(k1 * k2);
      out.mean(ii) = static_cast<float>(0.5 * (k1 + k2));
      out.direction1.col(ii) = dir.cast<float>();
    }
    return Status::Ok();
  });
  PERCEPT_RETURN_IF_ERROR(status);
  return out;
}

}  // namespace percept::cloud
