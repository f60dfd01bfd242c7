#include "percept/recognition2d/shape.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include <Eigen/Eigenvalues>

#include "percept/core/atomic_file.h"

namespace percept::recognition2d {

Shape Similarity::Apply(const Shape& s) const {
  Shape out(s.rows(), 2);
  for (Eigen::Index i = 0; i < s.rows(); ++i) {
    out(i, 0) = a * s(i, 0) - b * s(i, 1) + tx;
    out(i, 1) = b * s(i, 0) + a * s(i, 1) + ty;
  }
  return out;
}

Similarity Similarity::Inverse() const {
  const double d = a * a + b * b;
  Similarity inv;
  inv.a = a / d;
  inv.b = -b / d;
  inv.tx = -(inv.a * tx - inv.b * ty);
  inv.ty = -(inv.b * tx + inv.a * ty);
  return inv;
}

double Similarity::scale() const { return std::sqrt(a * a + b * b); }

Similarity Compose(const Similarity& outer, const Similarity& inner) {
  Similarity c;
  c.a = outer.a * inner.a - outer.b * inner.b;
  c.b = outer.b * inner.a + outer.a * inner.b;
  c.tx = outer.a * inner.tx - outer.b * inner.ty + outer.tx;
  c.ty = outer.b * inner.tx + outer.a * inner.ty + outer.ty;
  return c;
}

Similarity AlignSimilarity(const Shape& from, const Shape& to, const std::vector<int>& rows,
                           const std::vector<double>& weights) {
  const int n = rows.empty() ? static_cast<int>(from.rows()) : static_cast<int>(rows.size());
  auto row = [&](int k) { return rows.empty() ? k : rows[static_cast<size_t>(k)]; };
  auto weight = [&](int k) { return weights.empty() ? 1.0 : weights[static_cast<size_t>(k)]; };
  double sw = 0;
  Eigen::Vector2d mf(0, 0), mt(0, 0);
  for (int k = 0; k < n; ++k) {
    const double w = weight(k);
    sw += w;
    mf += w * from.row(row(k)).transpose();
    mt += w * to.row(row(k)).transpose();
  }
  Similarity s;
  if (sw <= 0) return s;
  mf /= sw;
  mt /= sw;
  double sxx = 0, num_a = 0, num_b = 0;
  for (int k = 0; k < n; ++k) {
    const double w = weight(k);
    const Eigen::Vector2d p = from.row(row(k)).transpose() - mf;
    const Eigen::Vector2d q = to.row(row(k)).transpose() - mt;
    sxx += w * p.squaredNorm();
    num_a += w * (p.x() * q.x() + p.y() * q.y());
    num_b += w * (p.x() * q.y() - p.y() * q.x());
  }
  if (sxx <= 0) {
    s.tx = mt.x() - mf.x();
    s.ty = mt.y() - mf.y();
    return s;
  }
  s.a = num_a / sxx;
  s.b = num_b / sxx;
  s.tx = mt.x() - (s.a * mf.x() - s.b * mf.y());
  s.ty = mt.y() - (s.b * mf.x() + s.a * mf.y());
  return s;
}

Shape MirrorIbug68(const Shape& shape, int width) {
  // Mirror partners: jaw 0-16, brows 17-26, nose 27-35, eyes 36-47, mouth 48-67.
  static constexpr int kPartner[68] = {
      16, 15, 14, 13, 12, 11, 10, 9,  8,  7,  6,  5,  4,  3,  2,  1,  0,  26, 25, 24, 23, 22, 21,
      20, 19, 18, 17, 27, 28, 29, 30, 35, 34, 33, 32, 31, 45, 44, 43, 42, 47, 46, 39, 38, 37, 36,
      41, 40, 54, 53, 52, 51, 50, 49, 48, 59, 58, 57, 56, 55, 64, 63, 62, 61, 60, 67, 66, 65};
  Shape out(68, 2);
  for (int i = 0; i < 68; ++i) {
    out(kPartner[i], 0) = width - 1 - shape(i, 0);
    out(kPartner[i], 1) = shape(i, 1);
  }
  return out;
}

StatusOr<Shape> ReadPts(const std::string& path, int expected) {
  std::ifstream in(path);
  if (!in) return NotFound(path + ": cannot open the landmark file");
  std::vector<Eigen::Vector2d> pts;
  std::string line;
  int line_no = 0;
  bool ibug = false, in_block = false;
  while (std::getline(in, line)) {
    ++line_no;
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos) continue;
    const std::string t = line.substr(first);
    if (t.rfind("version", 0) == 0 || t.rfind("n_points", 0) == 0) {
      ibug = true;
      continue;
    }
    if (t[0] == '{') {
      in_block = true;
      continue;
    }
    if (t[0] == '}') break;
    std::istringstream ss(t);
    double x, y;
    if (!(ss >> x >> y) || !std::isfinite(x) || !std::isfinite(y)) {
      return ParseError(path + ":" + std::to_string(line_no) + ":" + std::to_string(first + 1) +
                        ": expected two numbers \"x y\"");
    }
    pts.emplace_back(x, y);
  }
  (void)in_block;
  if (static_cast<int>(pts.size()) != expected) {
    return ParseError(path + ":" + std::to_string(line_no) + ": expected " +
                      std::to_string(expected) + " points, found " + std::to_string(pts.size()));
  }
  Shape s(expected, 2);
  for (int i = 0; i < expected; ++i) {
    s(i, 0) = pts[static_cast<size_t>(i)].x() - (ibug ? 1.0 : 0.0);
    s(i, 1) = pts[static_cast<size_t>(i)].y() - (ibug ? 1.0 : 0.0);
  }
  return s;
}

Status WritePts(const std::string& path, const Shape& shape) {
  std::ostringstream o;
  o.setf(std::ios::fixed);
  o.precision(4);
  for (Eigen::Index i = 0; i < shape.rows(); ++i) o << shape(i, 0) << " " << shape(i, 1) << "\n";
  return WriteFileAtomic(path, o.str());
}

namespace {

// Centre and scale a shape so that its bounding box's longer side is `size`
// and its centroid sits at `centre`.
Shape Normalise(const Shape& s, double size, const Eigen::Vector2d& centre) {
  const Eigen::RowVector2d lo = s.colwise().minCoeff(), hi = s.colwise().maxCoeff();
  const double side = std::max(hi.x() - lo.x(), hi.y() - lo.y());
  const Eigen::RowVector2d c = s.colwise().mean();
  Shape out = (s.rowwise() - c) * (side > 0 ? size / side : 1.0);
  out.rowwise() += centre.transpose();
  return out;
}

Eigen::VectorXd Flatten(const Shape& s) {
  Eigen::VectorXd v(2 * s.rows());
  for (Eigen::Index i = 0; i < s.rows(); ++i) {
    v(2 * i) = s(i, 0);
    v(2 * i + 1) = s(i, 1);
  }
  return v;
}

Shape Unflatten(const Eigen::VectorXd& v) {
  Shape s(v.size() / 2, 2);
  for (Eigen::Index i = 0; i < s.rows(); ++i) {
    s(i, 0) = v(2 * i);
    s(i, 1) = v(2 * i + 1);
  }
  return s;
}

}  // namespace

StatusOr<ShapeModel> BuildShapeModel(const std::vector<Shape>& shapes,
                                     const ShapeModelOptions& options) {
  if (shapes.size() < 2) return InvalidArgument("a shape model needs at least two shapes");
  const Eigen::Index n = shapes[0].rows();
  for (const Shape& s : shapes) {
    if (s.rows() != n) return InvalidArgument("the training shapes differ in their number of points");
  }
  Shape mean = Normalise(shapes[0], options.size, options.centre);
  std::vector<Shape> aligned(shapes.size());
  for (int iter = 0; iter < 10; ++iter) {
    Shape sum = Shape::Zero(n, 2);
    for (size_t i = 0; i < shapes.size(); ++i) {
      aligned[i] = AlignSimilarity(shapes[i], mean).Apply(shapes[i]);
      sum += aligned[i];
    }
    const Shape next = Normalise(sum / static_cast<double>(shapes.size()), options.size, options.centre);
    const double change = (next - mean).norm();
    mean = next;
    if (change < 1e-6) break;
  }
  for (size_t i = 0; i < shapes.size(); ++i) aligned[i] = AlignSimilarity(shapes[i], mean).Apply(shapes[i]);
  const Eigen::VectorXd m = Flatten(mean);
  Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(2 * n, 2 * n);
  for (const Shape& s : aligned) {
    const Eigen::VectorXd d = Flatten(s) - m;
    cov += d * d.transpose();
  }
  cov /= static_cast<double>(shapes.size() - 1);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(cov);
  const Eigen::VectorXd values = eig.eigenvalues().reverse();
  const Eigen::MatrixXd vectors = eig.eigenvectors().rowwise().reverse();
  const double total = values.sum();
  int k = 0;
  double kept = 0;
  while (k < options.max_modes && k < values.size() && values(k) > 0 &&
         (total <= 0 || kept / total < options.variance_kept)) {
    kept += values(k);
    ++k;
  }
  ShapeModel model;
  model.mean = mean;
  model.basis = vectors.leftCols(k);
  model.variances = values.head(k);
  return model;
}

ShapeFit FitShape(const ShapeModel& model, const Shape& observed, const std::vector<int>& rows,
                  const std::vector<double>& weights, double clamp) {
  const int n = model.size();
  std::vector<int> idx = rows;
  if (idx.empty()) {
    for (int i = 0; i < n; ++i) idx.push_back(i);
  }
  const int k = static_cast<int>(model.basis.cols());
  ShapeFit fit;
  fit.coefficients = Eigen::VectorXd::Zero(k);
  Shape current = model.mean;
  // Rows of the basis and of the mean for the observed points.
  Eigen::MatrixXd p(2 * idx.size(), k);
  Eigen::VectorXd w(2 * idx.size());
  for (size_t j = 0; j < idx.size(); ++j) {
    p.row(2 * j) = model.basis.row(2 * idx[j]);
    p.row(2 * j + 1) = model.basis.row(2 * idx[j] + 1);
    const double wj = weights.empty() ? 1.0 : weights[j];
    w(2 * j) = w(2 * j + 1) = wj;
  }
  for (int iter = 0; iter < 8; ++iter) {
    fit.pose = AlignSimilarity(current, observed, idx, weights);
    const Similarity inv = fit.pose.Inverse();
    // Residual in the canonical frame.
    Eigen::VectorXd r(2 * idx.size());
    for (size_t j = 0; j < idx.size(); ++j) {
      const Eigen::Vector2d y = inv.Apply(Eigen::Vector2d(observed.row(idx[j]).transpose()));
      r(2 * j) = y.x() - model.mean(idx[j], 0);
      r(2 * j + 1) = y.y() - model.mean(idx[j], 1);
    }
    // Weighted least squares with a weak Gaussian prior on the coefficients,
    // so that a fit to a few points stays well posed.
    constexpr double kPrior = 0.1;  // in units of the observed points' weight
    Eigen::MatrixXd a = p.transpose() * w.asDiagonal() * p;
    for (int c = 0; c < k; ++c) a(c, c) += kPrior * w.mean() / std::max(model.variances(c), 1e-9);
    Eigen::VectorXd b = a.ldlt().solve(p.transpose() * w.asDiagonal() * r);
    for (int c = 0; c < k; ++c) {
      const double lim = clamp * std::sqrt(std::max(model.variances(c), 0.0));
      b(c) = std::clamp(b(c), -lim, lim);
    }
    fit.coefficients = b;
    Eigen::VectorXd flat(2 * n);
    for (int i = 0; i < n; ++i) {
      flat(2 * i) = model.mean(i, 0);
      flat(2 * i + 1) = model.mean(i, 1);
    }
    flat += model.basis * b;
    current = Unflatten(flat);
  }
  fit.pose = AlignSimilarity(current, observed, idx, weights);
  fit.shape = fit.pose.Apply(current);
  return fit;
}

}  // namespace percept::recognition2d
