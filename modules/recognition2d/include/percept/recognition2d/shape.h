// Point shapes (e.g. the 68 iBUG face landmarks), similarity alignment,
// generalized Procrustes analysis and the PCA shape model with the
// regularising projection X = S(Xm + P P^T (S^-1 Y - Xm)) of deformable
// landmark models, on any subset of the points.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "percept/core/status.h"

namespace percept::recognition2d {

// n points, one per row: (x, y) in pixels, 0-based, pixel centres at integers.
using Shape = Eigen::Matrix<double, Eigen::Dynamic, 2>;

// A 2D similarity y = s R x + t, with (a, b) = s (cos t, sin t).
struct Similarity {
  double a = 1.0, b = 0.0, tx = 0.0, ty = 0.0;
  Eigen::Vector2d Apply(const Eigen::Vector2d& p) const {
    return {a * p.x() - b * p.y() + tx, b * p.x() + a * p.y() + ty};
  }
  Shape Apply(const Shape& s) const;
  Similarity Inverse() const;
  double scale() const;
};

// outer o inner: first `inner`, then `outer`.
Similarity Compose(const Similarity& outer, const Similarity& inner);

// The similarity taking `from` onto `to` in least squares over the rows in
// `rows` (all rows when empty), with optional per-row weights.
Similarity AlignSimilarity(const Shape& from, const Shape& to, const std::vector<int>& rows = {},
                           const std::vector<double>& weights = {});

// The shape of the horizontally mirrored image (`width` pixels wide) in the
// iBUG 68-point markup: x -> width - 1 - x, and each point swapped with its
// mirror partner (the subject's right eye becomes the left one, ...).
// `shape` must have 68 points.
Shape MirrorIbug68(const Shape& shape, int width);

// Reads a .pts file: `expected` lines "x y" (0-based), or the iBUG format with
// its "version / n_points / { }" header (1-based, converted). Errors name the
// file and line:col.
StatusOr<Shape> ReadPts(const std::string& path, int expected);
// Writes `n` lines "x y" with 4 decimals, atomically.
Status WritePts(const std::string& path, const Shape& shape);

struct ShapeModel {
  Shape mean;                 // canonical frame
  Eigen::MatrixXd basis;      // 2n x k, orthonormal columns; rows (x0, y0, x1, y1, ...)
  Eigen::VectorXd variances;  // k eigenvalues
  int size() const { return static_cast<int>(mean.rows()); }
};

struct ShapeModelOptions {
  double variance_kept = 0.97;  // share of the aligned shapes' variance kept
  int max_modes = 24;
  // Canonical frame: the mean shape centred at `centre`, its bounding box's
  // longer side `size` pixels.
  double size = 120.0;
  Eigen::Vector2d centre{100.0, 100.0};
};

// Generalized Procrustes analysis then PCA. At least two shapes, all of one size.
StatusOr<ShapeModel> BuildShapeModel(const std::vector<Shape>& shapes,
                                     const ShapeModelOptions& options);

struct ShapeFit {
  Similarity pose;            // canonical -> observation frame
  Eigen::VectorXd coefficients;
  Shape shape;                // all points in the observation frame
};

// Fits pose and shape coefficients to the observed rows `rows` of `observed`
// (all when empty; weights optional), coefficients clamped to +-clamp
// standard deviations, and reconstructs every point: the model's
// regularising projection.
ShapeFit FitShape(const ShapeModel& model, const Shape& observed, const std::vector<int>& rows = {},
                  const std::vector<double>& weights = {}, double clamp = 3.0);

}  // namespace percept::recognition2d
