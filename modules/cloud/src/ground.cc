// Ground extraction: a simple morphological filter on a grid of minimum
// elevations (see ground.h for the steps). Grids hold float elevations
// relative to the lowest point, so that float precision is kept whatever the
// PointSet's origin; NaN marks a cell without a value.
#include "percept/cloud/ground.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "percept/cloud/kdtree.h"
#include "percept/core/parallel.h"
#include "percept/core/strings.h"

namespace percept::cloud {
namespace {

constexpr double kMaxCells = 5e7;
constexpr float kNoValue = std::numeric_limits<float>::quiet_NaN();

struct Grid {
  int cols = 0;
  int rows = 0;
  double x0 = 0;  // the lower-left corner of cell (0, 0)
  double y0 = 0;
  double cell = 1;
  size_t size() const {
    return static_cast<size_t>(cols) * static_cast<size_t>(rows);
  }
  int Col(double x) const {
    return std::clamp(static_cast<int>((x - x0) / cell), 0, cols - 1);
  }
  int Row(double y) const {
    return std::clamp(static_cast<int>((y - y0) / cell), 0, rows - 1);
  }
};

// out[x] = the minimum (kMin) or maximum of in[x - w .. x + w], the window
// clipped to the row, by van Herk / Gil-Werman: the row padded by w on each
// side is cut into blocks of 2w + 1; a window spans at most two blocks, so
// its extreme is that of a suffix of one and a prefix of the next. Three
// comparisons per value whatever w. `prefix` and `suffix` hold at least
// n + 4w + 1 values.
template <bool kMin>
void SlidingExtreme(const float* in, int n, int w, float* out, float* prefix,
                    float* suffix) {
  if (w == 0) {
    std::copy_n(in, n, out);
    return;
  }
  auto ext = [](float a, float b) {
    return kMin ? std::min(a, b) : std::max(a, b);
  };
  const float pad = kMin ? std::numeric_limits<float>::infinity()
                         : -std::numeric_limits<float>::infinity();
  const int k = 2 * w + 1;
  const int m = (n + 2 * w + k - 1) / k * k;
  auto at = [&](int j) { return j < w || j >= n + w ? pad : in[j - w]; };
  for (int b = 0; b < m; b += k) {
    prefix[b] = at(b);
    for (int j = b + 1; j < b + k; ++j) prefix[j] = ext(prefix[j - 1], at(j));
    suffix[b + k - 1] = at(b + k - 1);
    for (int j = b + k - 2; j >= b; --j) suffix[j] = ext(suffix[j + 1], at(j));
  }
  for (int x = 0; x < n; ++x) out[x] = ext(suffix[x], prefix[x + 2 * w]);
}

// Erosion (kMin) or dilation of `in` by the disc of radius r cells: the
// disc is a stack of row segments, so each output is the extreme over 2r+1
// row-wise sliding extremes. Rows are processed in strips, each strip
// computing the sliding extremes of the rows it needs.
template <bool kMin>
void DiscFilter(const std::vector<float>& in, const Grid& g, int r, int threads,
                std::vector<float>* out) {
  std::vector<int> widths;       // distinct half widths
  std::vector<int> slot(r + 1);  // row offset -> index into widths
  for (int d = 0; d <= r; ++d) {
    const int w = static_cast<int>(
        std::floor(std::sqrt(static_cast<double>(r * r - d * d)) + 1e-9));
    auto it = std::find(widths.begin(), widths.end(), w);
    slot[d] = static_cast<int>(it - widths.begin());
    if (it == widths.end()) widths.push_back(w);
  }
  const int cols = g.cols, rows = g.rows;
  const size_t num_widths = widths.size();
  const int strip = std::max(32, 4 * r);
  const size_t strips = static_cast<size_t>((rows + strip - 1) / strip);
  const int workers = ResolveThreads(threads, strips);
  std::vector<std::vector<float>> scratch(workers);
  std::vector<std::vector<float>> buffers(
      workers, std::vector<float>(2 * (cols + 4 * r + 1)));
  out->resize(in.size());
  Status ignored = ParallelFor(strips, workers, [&](size_t s, int worker) {
    const int y0 = static_cast<int>(s) * strip, y1 = std::min(rows, y0 + strip);
    const int a = std::max(0, y0 - r), b = std::min(rows, y1 + r);
    std::vector<float>& h = scratch[worker];
    h.resize(static_cast<size_t>(b - a) * num_widths * cols);
    float* prefix = buffers[worker].data();
    float* suffix = prefix + cols + 4 * r + 1;
    auto row_of = [&](int y, int k) {
      return h.data() + (static_cast<size_t>(y - a) * num_widths + k) * cols;
    };
    for (int y = a; y < b; ++y) {
      for (size_t k = 0; k < num_widths; ++k) {
        SlidingExtreme<kMin>(in.data() + static_cast<size_t>(y) * cols, cols,
                             widths[k], row_of(y, static_cast<int>(k)), prefix,
                             suffix);
      }
    }
    for (int y = y0; y < y1; ++y) {
      float* o = out->data() + static_cast<size_t>(y) * cols;
      std::copy_n(row_of(y, slot[0]), cols, o);
      for (int d = 1; d <= r; ++d) {
        for (int yy : {y - d, y + d}) {
          if (yy < 0 || yy >= rows) continue;
          const float* src = row_of(yy, slot[d]);
          for (int x = 0; x < cols; ++x)
            o[x] = kMin ? std::min(o[x], src[x]) : std::max(o[x], src[x]);
        }
      }
    }
    return Status::Ok();
  });
  (void)ignored;  // the body never fails
}

void Open(const std::vector<float>& in, const Grid& g, int r, int threads,
          std::vector<float>* tmp, std::vector<float>* out) {
  DiscFilter<true>(in, g, r, threads, tmp);
  DiscFilter<false>(*tmp, g, r, threads, out);
}

void Close(const std::vector<float>& in, const Grid& g, int r, int threads,
           std::vector<float>* tmp, std::vector<float>* out) {
  DiscFilter<false>(in, g, r, threads, tmp);
  DiscFilter<true>(*tmp, g, r, threads, out);
}

// Gives every NaN cell the inverse-squared-distance weighted mean of its 8
// nearest cells with a value. FailedPrecondition when no cell has a value.
Status FillEmpty(const Grid& g, int threads, std::vector<float>* z) {
  std::vector<int> filled, empty;
  for (size_t i = 0; i < z->size(); ++i)
    ((std::isnan((*z)[i])) ? empty : filled).push_back(static_cast<int>(i));
  if (empty.empty()) return Status::Ok();
  if (filled.empty())
    return FailedPrecondition(
        "ExtractGround: no terrain cell left to interpolate from");
  Eigen::Matrix3Xd centres(3, filled.size());
  for (size_t k = 0; k < filled.size(); ++k) {
    centres.col(static_cast<Eigen::Index>(k)) << filled[k] % g.cols,
        filled[k] / g.cols, 0.0;
  }
  const KdTree tree(centres);
  constexpr size_t kBlock = 2048;
  const size_t blocks = (empty.size() + kBlock - 1) / kBlock;
  return ParallelFor(
      blocks, ResolveThreads(threads, blocks), [&](size_t b, int) {
        std::vector<int> nn;
        std::vector<double> d2;
        for (size_t e = b * kBlock;
             e < std::min(empty.size(), (b + 1) * kBlock); ++e) {
          const int i = empty[e];
          tree.Knn(Eigen::Vector3d(i % g.cols, i / g.cols, 0.0), 8, &nn, &d2);
          double sum = 0, weights = 0;
          for (size_t k = 0; k < nn.size(); ++k) {
            const double w = 1.0 / d2[k];  // >= 1 cell apart: never zero
            sum += w * (*z)[filled[nn[k]]];
            weights += w;
          }
          (*z)[i] = static_cast<float>(sum / weights);
        }
        return Status::Ok();
      });
}

// Bilinear interpolation between cell centres, clamped at the border.
float Bilinear(const std::vector<float>& z, const Grid& g, double x, double y) {
  const double u = std::clamp((x - g.x0) / g.cell - 0.5, 0.0,
                              static_cast<double>(g.cols - 1));
  const double v = std::clamp((y - g.y0) / g.cell - 0.5, 0.0,
                              static_cast<double>(g.rows - 1));
  const int c0 = std::min(static_cast<int>(u), std::max(0, g.cols - 2));
  const int r0 = std::min(static_cast<int>(v), std::max(0, g.rows - 2));
  const int c1 = std::min(c0 + 1, g.cols - 1),
            r1 = std::min(r0 + 1, g.rows - 1);
  const double fu = u - c0, fv = v - r0;
  auto at = [&](int c, int r) {
    return static_cast<double>(z[static_cast<size_t>(r) * g.cols + c]);
  };
  return static_cast<float>((1 - fv) *
                                ((1 - fu) * at(c0, r0) + fu * at(c1, r0)) +
                            fv * ((1 - fu) * at(c0, r1) + fu * at(c1, r1)));
}

}  // namespace

Status GroundOptions::Check() const {
  auto bad = [](const std::string& field, double value,
                const std::string& accepted) {
    return InvalidArgument("GroundOptions." + field + " = " + FormatNumber(value) +
                           ": expected " + accepted);
  };
  if (!(cell_size > 0) || !std::isfinite(cell_size))
    return bad("cell_size", cell_size, "a finite value > 0 (metres)");
  if (!(max_window >= cell_size) || !std::isfinite(max_window)) {
    return bad("max_window", max_window,
               "a finite value >= cell_size (" + FormatNumber(cell_size) + " m)");
  }
  if (max_window / cell_size > 1000) {
    return bad("max_window", max_window,
               "at most 1000 cells (cell_size " + FormatNumber(cell_size) + " m)");
  }
  if (!(slope > 0) || !std::isfinite(slope))
    return bad("slope", slope, "a finite value > 0 (rise over run)");
  if (!(elevation_threshold > 0) || !std::isfinite(elevation_threshold)) {
    return bad("elevation_threshold", elevation_threshold,
               "a finite value > 0 (metres)");
  }
  if (!(slope_scale >= 0) || !std::isfinite(slope_scale))
    return bad("slope_scale", slope_scale, "a finite value >= 0");
  if (!(low_outlier_depth > 0) || !std::isfinite(low_outlier_depth)) {
    return bad("low_outlier_depth", low_outlier_depth,
               "a finite value > 0 (metres)");
  }
  if (threads < 0)
    return bad("threads", threads, "0 (all cores) or a positive count");
  return Status::Ok();
}

StatusOr<std::vector<bool>> ExtractGround(const PointSet& points,
                                          const GroundOptions& options,
                                          GroundReport* report) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  if (points.empty())
    return InvalidArgument("ExtractGround: the point set is empty");
  const Eigen::Matrix3Xd& p = points.positions;
  const size_t n = points.size();

  // Bounding box of the finite points.
  Eigen::Vector3d lo =
      Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  std::vector<bool> finite(n);
  size_t num_finite = 0;
  for (size_t i = 0; i < n; ++i) {
    const auto q = p.col(static_cast<Eigen::Index>(i));
    if (!q.allFinite()) continue;
    finite[i] = true;
    ++num_finite;
    lo = lo.cwiseMin(q);
    hi = hi.cwiseMax(q);
  }
  if (num_finite == 0)
    return FailedPrecondition("ExtractGround: no finite point");
  Grid g;
  g.cell = options.cell_size;
  g.x0 = lo.x();
  g.y0 = lo.y();
  const double cols = std::floor((hi.x() - lo.x()) / g.cell) + 1;
  const double rows = std::floor((hi.y() - lo.y()) / g.cell) + 1;
  if (cols * rows > kMaxCells) {
    return FailedPrecondition(
        "ExtractGround: a " + FormatNumber(hi.x() - lo.x()) + " x " +
        FormatNumber(hi.y() - lo.y()) + " m extent at cell_size " + FormatNumber(g.cell) +
        " m needs " + FormatNumber(cols * rows) +
        " cells, more than 5e7: raise cell_size or split the cloud");
  }
  g.cols = static_cast<int>(cols);
  g.rows = static_cast<int>(rows);
  const double z_ref = lo.z();
  const int threads = options.threads;

  // 1. Lowest elevation per cell.
  std::vector<float> zmin(g.size(), kNoValue);
  for (size_t i = 0; i < n; ++i) {
    if (!finite[i]) continue;
    const auto q = p.col(static_cast<Eigen::Index>(i));
    float& z = zmin[static_cast<size_t>(g.Row(q.y())) * g.cols + g.Col(q.x())];
    const float zi = static_cast<float>(q.z() - z_ref);
    if (!(z <= zi)) z = zi;
  }
  std::vector<uint8_t> occupied(g.size());
  size_t empty_cells = 0;
  for (size_t i = 0; i < g.size(); ++i) {
    occupied[i] = !std::isnan(zmin[i]);
    empty_cells += !occupied[i];
  }
  std::vector<float> surface = zmin, tmp, work;
  PERCEPT_RETURN_IF_ERROR(FillEmpty(g, threads, &surface));

  // 2. Low outliers: cells far below their closing; re-interpolated.
  std::vector<uint8_t> low(g.size());
  size_t low_cells = 0;
  Close(surface, g, 1, threads, &tmp, &work);
  for (size_t i = 0; i < g.size(); ++i) {
    if (occupied[i] && work[i] - surface[i] > options.low_outlier_depth) {
      low[i] = 1;
      ++low_cells;
    }
  }
  if (low_cells > 0) {
    for (size_t i = 0; i < g.size(); ++i)
      surface[i] = occupied[i] && !low[i] ? zmin[i] : kNoValue;
    PERCEPT_RETURN_IF_ERROR(FillEmpty(g, threads, &surface));
  }

  // 3. Progressive opening with discs of growing radius.
  std::vector<uint8_t> object(g.size());
  const int max_radius =
      std::max(1, static_cast<int>(std::lround(options.max_window / g.cell)));
  for (int r = 1; r <= max_radius; ++r) {
    Open(surface, g, r, threads, &tmp, &work);
    const float threshold = static_cast<float>(options.slope * r * g.cell);
    for (size_t i = 0; i < g.size(); ++i) {
      if (surface[i] - work[i] > threshold) object[i] = 1;
    }
    surface.swap(work);
  }
  size_t object_cells = 0;
  for (size_t i = 0; i < g.size(); ++i)
    object_cells += occupied[i] && object[i];

  // 4. Provisional terrain model from the ground cells, and its slope.
  std::vector<float>& dem = surface;
  for (size_t i = 0; i < g.size(); ++i)
    dem[i] = occupied[i] && !low[i] && !object[i] ? zmin[i] : kNoValue;
  PERCEPT_RETURN_IF_ERROR(FillEmpty(g, threads, &dem));
  std::vector<float>& slope = work;
  slope.assign(g.size(), 0.0f);
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.cols; ++c) {
      auto at = [&](int cc, int rr) {
        return dem[static_cast<size_t>(rr) * g.cols + cc];
      };
      const int c0 = std::max(0, c - 1), c1 = std::min(g.cols - 1, c + 1);
      const int r0 = std::max(0, r - 1), r1 = std::min(g.rows - 1, r + 1);
      const double gx =
          c1 > c0 ? (at(c1, r) - at(c0, r)) / ((c1 - c0) * g.cell) : 0.0;
      const double gy =
          r1 > r0 ? (at(c, r1) - at(c, r0)) / ((r1 - r0) * g.cell) : 0.0;
      slope[static_cast<size_t>(r) * g.cols + c] =
          static_cast<float>(std::hypot(gx, gy));
    }
  }

  // Points against the model.
  std::vector<uint8_t> ground(n);
  constexpr size_t kBlock = 8192;
  const size_t blocks = (n + kBlock - 1) / kBlock;
  PERCEPT_RETURN_IF_ERROR(
      ParallelFor(blocks, ResolveThreads(threads, blocks), [&](size_t b, int) {
        for (size_t i = b * kBlock; i < std::min(n, (b + 1) * kBlock); ++i) {
          if (!finite[i]) continue;
          const auto q = p.col(static_cast<Eigen::Index>(i));
          const double dz = q.z() - z_ref - Bilinear(dem, g, q.x(), q.y());
          const double limit =
              options.elevation_threshold +
              options.slope_scale * Bilinear(slope, g, q.x(), q.y());
          ground[i] = std::abs(dz) <= limit;
        }
        return Status::Ok();
      }));
  std::vector<bool> result(ground.begin(), ground.end());
  if (report != nullptr) {
    *report = GroundReport();
    report->ground_points =
        static_cast<size_t>(std::count(result.begin(), result.end(), true));
    report->object_points = n - report->ground_points;
    report->grid_cols = g.cols;
    report->grid_rows = g.rows;
    report->empty_cells = empty_cells;
    report->object_cells = object_cells;
    report->low_outlier_cells = low_cells;
  }
  return result;
}

StatusOr<GroundErrors> EvaluateGround(const std::vector<bool>& is_ground,
                                      const Eigen::VectorXi& labels,
                                      int ground_label) {
  if (static_cast<Eigen::Index>(is_ground.size()) != labels.size()) {
    return InvalidArgument(
        "EvaluateGround: " + std::to_string(is_ground.size()) + " flags for " +
        std::to_string(labels.size()) + " labels: expected one flag per label");
  }
  if (is_ground.empty()) return InvalidArgument("EvaluateGround: no points");
  GroundErrors e;
  for (size_t i = 0; i < is_ground.size(); ++i) {
    const bool truth = labels(static_cast<Eigen::Index>(i)) == ground_label;
    if (truth) {
      ++e.ground;
      e.ground_as_object += !is_ground[i];
    } else {
      ++e.object;
      e.object_as_ground += is_ground[i];
    }
  }
  e.type1 = e.ground ? static_cast<double>(e.ground_as_object) / e.ground : 0.0;
  e.type2 = e.object ? static_cast<double>(e.object_as_ground) / e.object : 0.0;
  e.total = static_cast<double>(e.ground_as_object + e.object_as_ground) /
            is_ground.size();
  return e;
}

}  // namespace percept::cloud
