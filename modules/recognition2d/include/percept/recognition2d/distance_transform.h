// Generalized distance transforms (Felzenszwalb & Huttenlocher, "Distance
// Transforms of Sampled Functions", 2012) and the matching measures built on
// them: Chamfer scores and the partial Hausdorff distance.
//
// The 1D transform is the exact lower envelope of parabolas, O(n), with the
// minimiser of every output tracked:
//   d(p) = min_q  f(q) + a (p - q)^2 + b (p - q),     a > 0,
// and the 2D transform applies it along columns (y), then along rows (x).
// f may hold +infinity (a forbidden location); NaN is not allowed. A line whose
// values are all +infinity transforms to +infinity with minimiser -1.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "percept/recognition2d/grid.h"

namespace percept::recognition2d {

// The cost of a displacement t = p - q along one axis: a t^2 + b t.
struct QuadraticCost {
  double a = 1.0;  // > 0
  double b = 0.0;
};

// 1D transform of n samples read with stride `f_stride`, written with stride
// `d_stride` (and `arg_stride` into `arg`, which may be null). `work` holds the
// envelope; it is resized as needed, so one vector serves many calls.
struct EnvelopeWork {
  std::vector<int> v;
  std::vector<double> z;
};
void DistanceTransform1D(const float* f, int n, int f_stride, QuadraticCost cost,
                         float* d, int d_stride, int* arg, int arg_stride,
                         EnvelopeWork* work);

struct DistanceTransformResult {
  Grid value;         // d(x, y)
  IndexGrid arg_x;    // minimiser's column
  IndexGrid arg_y;    // minimiser's row
};

// d(x, y) = min_{qx, qy} f(qx, qy) + cost_x(x - qx) + cost_y(y - qy).
DistanceTransformResult DistanceTransform2D(const Grid& f, QuadraticCost cost_x,
                                            QuadraticCost cost_y);
// The same without minimisers, written into `out` (may alias nothing in f).
void DistanceTransform2D(const Grid& f, QuadraticCost cost_x, QuadraticCost cost_y,
                         Grid* out);

// Squared Euclidean distance from every pixel to the nearest nonzero pixel of
// `points` (+infinity when there is none). Column pass by two sweeps, row pass
// by the parabola envelope; rows and columns are split over `threads`
// (0 = all cores).
Grid SquaredEuclideanDistanceTransform(const Mask& points, int threads = 1);
// Its square root.
Grid EuclideanDistanceTransform(const Mask& points, int threads = 1);
// City-block (L1) distance by the classic two passes; exact for L1.
Grid L1DistanceTransform(const Mask& points);

// A template for Chamfer and Hausdorff matching: pixel offsets from its origin.
using TemplatePoints = std::vector<Eigen::Vector2i>;  // (x, y)

// Mean distance-transform value under the template placed with its origin at
// `offset`. A template point outside the grid scores +infinity.
double ChamferScore(const Grid& distance, const TemplatePoints& points,
                    const Eigen::Vector2i& offset);
// ChamferScore for every offset (x, y) of the grid: a grid of distance's size.
Grid ChamferMap(const Grid& distance, const TemplatePoints& points);

// Partial directed Hausdorff distance (Huttenlocher et al. 1993): the k-th
// smallest distance-transform value under the template, k = ceil(fraction * n)
// (fraction 1 gives the directed Hausdorff distance). fraction in (0, 1].
// Template points outside the grid count as +infinity.
double PartialHausdorff(const Grid& distance, const TemplatePoints& points,
                        const Eigen::Vector2i& offset, double fraction);

}  // namespace percept::recognition2d
