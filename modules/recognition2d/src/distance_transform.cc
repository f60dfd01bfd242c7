#include "percept/recognition2d/distance_transform.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "percept/core/parallel.h"

namespace percept::recognition2d {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr double kInfD = std::numeric_limits<double>::infinity();

}  // namespace

void DistanceTransform1D(const float* f, int n, int f_stride, QuadraticCost cost,
                         float* d, int d_stride, int* arg, int arg_stride,
                         EnvelopeWork* work) {
  if (n <= 0) return;
  std::vector<int>& v = work->v;
  std::vector<double>& z = work->z;
  if (static_cast<int>(v.size()) < n) v.resize(n);
  if (static_cast<int>(z.size()) < n + 1) z.resize(n + 1);
  const double a = cost.a;
  const double b = cost.b;
  // h(q) = f(q) + a q^2 - b q: the q-dependent part of each parabola, so that
  // two parabolas q < r meet at s = (h(r) - h(q)) / (2 a (r - q)).
  auto h = [&](int q) {
    return static_cast<double>(f[q * f_stride]) + a * q * q - b * q;
  };
  int k = -1;
  for (int q = 0; q < n; ++q) {
    if (!(f[q * f_stride] < kInf)) continue;  // +inf never lies on the envelope
    const double hq = h(q);
    double s = -kInfD;
    while (k >= 0) {
      const int r = v[k];
      s = (hq - h(r)) / (2.0 * a * (q - r));
      if (s > z[k]) break;
      --k;
    }
    ++k;
    v[k] = q;
    z[k] = k == 0 ? -kInfD : s;
    z[k + 1] = kInfD;
  }
  if (k < 0) {
    for (int p = 0; p < n; ++p) {
      d[p * d_stride] = kInf;
      if (arg) arg[p * arg_stride] = -1;
    }
    return;
  }
  int j = 0;
  for (int p = 0; p < n; ++p) {
    while (z[j + 1] < p) ++j;
    const int q = v[j];
    const double t = p - q;
    d[p * d_stride] = static_cast<float>(f[q * f_stride] + a * t * t + b * t);
    if (arg) arg[p * arg_stride] = q;
  }
}

namespace {

// Shared 2D driver: columns first (into `tmp`, minimiser rows in `col_arg`),
// then rows. With arg_x / arg_y null only values are written.
void Transform2D(const Grid& f, QuadraticCost cx, QuadraticCost cy, Grid* value,
                 IndexGrid* arg_x, IndexGrid* arg_y) {
  const int h = static_cast<int>(f.rows());
  const int w = static_cast<int>(f.cols());
  Grid tmp(h, w);
  IndexGrid col_arg;
  if (arg_y) col_arg.resize(h, w);
  EnvelopeWork work;
  for (int x = 0; x < w; ++x) {
    DistanceTransform1D(f.data() + x, h, w, cy, tmp.data() + x, w,
                        arg_y ? col_arg.data() + x : nullptr, w, &work);
  }
  value->resize(h, w);
  if (arg_x) arg_x->resize(h, w);
  for (int y = 0; y < h; ++y) {
    DistanceTransform1D(tmp.data() + y * w, w, 1, cx, value->data() + y * w, 1,
                        arg_x ? arg_x->data() + y * w : nullptr, 1, &work);
  }
  if (arg_y) {
    arg_y->resize(h, w);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const int qx = (*arg_x)(y, x);
        (*arg_y)(y, x) = qx < 0 ? -1 : col_arg(y, qx);
      }
    }
  }
}

}  // namespace

DistanceTransformResult DistanceTransform2D(const Grid& f, QuadraticCost cost_x,
                                            QuadraticCost cost_y) {
  DistanceTransformResult r;
  Transform2D(f, cost_x, cost_y, &r.value, &r.arg_x, &r.arg_y);
  return r;
}

void DistanceTransform2D(const Grid& f, QuadraticCost cost_x, QuadraticCost cost_y,
                         Grid* out) {
  Transform2D(f, cost_x, cost_y, out, nullptr, nullptr);
}

Grid SquaredEuclideanDistanceTransform(const Mask& points, int threads) {
  const int h = static_cast<int>(points.rows());
  const int w = static_cast<int>(points.cols());
  Grid col(h, w);
  Grid out(h, w);
  if (h == 0 || w == 0) return out;
  const int workers = ResolveThreads(threads, static_cast<size_t>(std::max(h, w)));
  // Columns in blocks of 64, swept down and up a whole block at a time so the
  // row-major memory is read in cache lines.
  constexpr int kBlock = 64;
  const int blocks = (w + kBlock - 1) / kBlock;
  const float big = static_cast<float>(h + w) * static_cast<float>(h + w);
  Status ignored = ParallelFor(static_cast<size_t>(blocks), workers, [&](size_t bi, int) {
    const int x0 = static_cast<int>(bi) * kBlock;
    const int x1 = std::min(w, x0 + kBlock);
    // Downward sweep: distance to the nearest point at or above.
    for (int y = 0; y < h; ++y) {
      const uint8_t* m = points.data() + y * w;
      float* c = col.data() + y * w;
      const float* up = y > 0 ? col.data() + (y - 1) * w : nullptr;
      for (int x = x0; x < x1; ++x) {
        c[x] = m[x] ? 0.f : (up ? up[x] + 1.f : big);
      }
    }
    // Upward sweep: nearest point at or below.
    for (int y = h - 2; y >= 0; --y) {
      float* c = col.data() + y * w;
      const float* down = col.data() + (y + 1) * w;
      for (int x = x0; x < x1; ++x) c[x] = std::min(c[x], down[x] + 1.f);
    }
    for (int y = 0; y < h; ++y) {
      float* c = col.data() + y * w;
      for (int x = x0; x < x1; ++x) c[x] = c[x] >= big ? kInf : c[x] * c[x];
    }
    return Status::Ok();
  });
  (void)ignored;
  std::vector<EnvelopeWork> works(static_cast<size_t>(workers));
  ignored = ParallelFor(static_cast<size_t>(h), workers, [&](size_t y, int worker) {
    DistanceTransform1D(col.data() + y * w, w, 1, QuadraticCost{1.0, 0.0},
                        out.data() + y * w, 1, nullptr, 1, &works[static_cast<size_t>(worker)]);
    return Status::Ok();
  });
  return out;
}

Grid EuclideanDistanceTransform(const Mask& points, int threads) {
  Grid d = SquaredEuclideanDistanceTransform(points, threads);
  d = d.sqrt();
  return d;
}

Grid L1DistanceTransform(const Mask& points) {
  const int h = static_cast<int>(points.rows());
  const int w = static_cast<int>(points.cols());
  Grid d(h, w);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      float v = points(y, x) ? 0.f : kInf;
      if (x > 0) v = std::min(v, d(y, x - 1) + 1.f);
      if (y > 0) v = std::min(v, d(y - 1, x) + 1.f);
      d(y, x) = v;
    }
  }
  for (int y = h - 1; y >= 0; --y) {
    for (int x = w - 1; x >= 0; --x) {
      float v = d(y, x);
      if (x + 1 < w) v = std::min(v, d(y, x + 1) + 1.f);
      if (y + 1 < h) v = std::min(v, d(y + 1, x) + 1.f);
      d(y, x) = v;
    }
  }
  return d;
}

namespace {

// The distance value under one template point, +inf outside the grid.
inline float ValueAt(const Grid& distance, const Eigen::Vector2i& p) {
  if (p.x() < 0 || p.y() < 0 || p.x() >= distance.cols() || p.y() >= distance.rows())
    return kInf;
  return distance(p.y(), p.x());
}

}  // namespace

double ChamferScore(const Grid& distance, const TemplatePoints& points,
                    const Eigen::Vector2i& offset) {
  if (points.empty()) return 0.0;
  double sum = 0.0;
  for (const Eigen::Vector2i& p : points) {
    const float v = ValueAt(distance, p + offset);
    if (!(v < kInf)) return kInfD;
    sum += v;
  }
  return sum / static_cast<double>(points.size());
}

Grid ChamferMap(const Grid& distance, const TemplatePoints& points) {
  Grid out(distance.rows(), distance.cols());
  for (int y = 0; y < out.rows(); ++y) {
    for (int x = 0; x < out.cols(); ++x) {
      out(y, x) = static_cast<float>(ChamferScore(distance, points, Eigen::Vector2i(x, y)));
    }
  }
  return out;
}

double PartialHausdorff(const Grid& distance, const TemplatePoints& points,
                        const Eigen::Vector2i& offset, double fraction) {
  if (points.empty()) return 0.0;
  fraction = std::clamp(fraction, 1e-12, 1.0);
  std::vector<float> values;
  values.reserve(points.size());
  for (const Eigen::Vector2i& p : points) values.push_back(ValueAt(distance, p + offset));
  const size_t k = static_cast<size_t>(
      std::max(1.0, std::ceil(fraction * static_cast<double>(values.size()) - 1e-9)));
  std::nth_element(values.begin(), values.begin() + static_cast<long>(k - 1), values.end());
  return values[k - 1];
}

}  // namespace percept::recognition2d
