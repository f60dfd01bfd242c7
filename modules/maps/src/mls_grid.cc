#include "mls_grid.h"

#include <algorithm>
#include <limits>
#include <utility>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "percept/core/atomic_file.h"

namespace percept::maps::internal {

StatusOr<Binned> BinPoints(const PointSet& points, double cell_size,
                           const HeightNoiseModel& noise,
                           const std::optional<Eigen::Vector3d>& origin) {
  PERCEPT_RETURN_IF_ERROR(points.Check());
  if (origin && !origin->allFinite()) return InvalidArgument("sensor origin is not finite");
  const size_t n = points.size();
  Binned out;
  if (n == 0) return out;
  if (n > std::numeric_limits<uint32_t>::max()) {
    return InvalidArgument("too many points in one insert (" + std::to_string(n) + ")");
  }
  const double inv = 1.0 / cell_size;
  std::vector<BinnedPoint> pts;
  std::vector<int64_t> cx, cy;
  pts.reserve(n);
  cx.reserve(n);
  cy.reserve(n);
  int64_t min_x = std::numeric_limits<int64_t>::max(), min_y = min_x;
  int64_t max_x = std::numeric_limits<int64_t>::min(), max_y = max_x;
  constexpr double kLo = static_cast<double>(std::numeric_limits<int32_t>::min());
  constexpr double kHi = static_cast<double>(std::numeric_limits<int32_t>::max());
  const bool has_origin = origin.has_value();
  const Eigen::Vector3d o = has_origin ? *origin : Eigen::Vector3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p = points.World(i);
    if (!p.allFinite()) continue;
    const double fx = std::floor(p.x() * inv), fy = std::floor(p.y() * inv);
    if (!(fx >= kLo && fx <= kHi && fy >= kLo && fy <= kHi)) {
      return InvalidArgument("point " + std::to_string(i) + " (" + std::to_string(p.x()) + ", " +
                             std::to_string(p.y()) + ") is outside the map's cell range for " +
                             "cell size " + std::to_string(cell_size) + " m");
    }
    const int64_t ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy);
    min_x = std::min(min_x, ix);
    max_x = std::max(max_x, ix);
    min_y = std::min(min_y, iy);
    max_y = std::max(max_y, iy);
    const double sigma = noise.Sigma(has_origin ? (p - o).norm() : -1.0);
    pts.push_back(BinnedPoint{p.x(), p.y(), p.z(), sigma});
    cx.push_back(ix);
    cy.push_back(iy);
  }
  const size_t m = pts.size();
  if (m == 0) return out;
  const uint64_t w = static_cast<uint64_t>(max_x - min_x + 1);
  const uint64_t h = static_cast<uint64_t>(max_y - min_y + 1);
  out.points.resize(m);
  // Dense counting sort when the box has at most a few cells per point.
  const bool dense = w <= (uint64_t{1} << 31) && h <= (uint64_t{1} << 31) &&
                     w * h <= 4 * static_cast<uint64_t>(m) + (uint64_t{1} << 16);
  if (dense) {
    std::vector<uint32_t> start(w * h + 1, 0);
    std::vector<uint32_t> id(m);
    for (size_t i = 0; i < m; ++i) {
      id[i] = static_cast<uint32_t>(static_cast<uint64_t>(cy[i] - min_y) * w +
                                    static_cast<uint64_t>(cx[i] - min_x));
      ++start[id[i] + 1];
    }
    for (size_t k = 0; k < w * h; ++k) start[k + 1] += start[k];
    std::vector<uint32_t> fill(start.begin(), start.end() - 1);
    for (size_t i = 0; i < m; ++i) out.points[fill[id[i]]++] = pts[i];
    for (size_t k = 0; k < w * h; ++k) {
      if (start[k + 1] == start[k]) continue;
      BinnedCell c;
      c.cell = CellIndex{static_cast<int32_t>(min_x + static_cast<int64_t>(k % w)),
                         static_cast<int32_t>(min_y + static_cast<int64_t>(k / w))};
      c.begin = start[k];
      c.end = start[k + 1];
      out.cells.push_back(c);
    }
  } else {
    std::vector<std::pair<uint64_t, uint32_t>> keys(m);
    for (size_t i = 0; i < m; ++i) {
      // (y, x) order, offset to unsigned so the order is numeric.
      const uint64_t ky = static_cast<uint64_t>(cy[i] - std::numeric_limits<int32_t>::min());
      const uint64_t kx = static_cast<uint64_t>(cx[i] - std::numeric_limits<int32_t>::min());
      keys[i] = {(ky << 32) | kx, static_cast<uint32_t>(i)};
    }
    std::sort(keys.begin(), keys.end());
    for (size_t i = 0; i < m; ++i) {
      out.points[i] = pts[keys[i].second];
      if (i == 0 || keys[i].first != keys[i - 1].first) {
        BinnedCell c;
        c.cell = CellIndex{static_cast<int32_t>(cx[keys[i].second]),
                           static_cast<int32_t>(cy[keys[i].second])};
        c.begin = static_cast<uint32_t>(i);
        out.cells.push_back(c);
      }
      out.cells.back().end = static_cast<uint32_t>(i + 1);
    }
  }
  for (const BinnedCell& c : out.cells) {
    std::sort(out.points.begin() + c.begin, out.points.begin() + c.end,
              [](const BinnedPoint& a, const BinnedPoint& b) { return a.z < b.z; });
  }
  return out;
}

Fused FuseRange(const BinnedPoint* begin, const BinnedPoint* end) {
  double sw = 0, swz = 0;
  for (const BinnedPoint* p = begin; p != end; ++p) {
    const double w = 1.0 / (p->sigma * p->sigma);
    sw += w;
    swz += w * p->z;
  }
  Fused f;
  if (sw > 0) {
    f.mean = swz / sw;
    f.variance = 1.0 / sw;
  }
  return f;
}

void RampColour(double t, uint8_t bgr[3]) {
  if (!(t >= 0)) t = 0;
  if (t > 1) t = 1;
  // Piecewise linear: blue -> cyan -> green -> yellow -> red.
  static const double kStops[5][3] = {
      {0, 0, 255}, {0, 255, 255}, {0, 200, 0}, {255, 255, 0}, {255, 0, 0}};  // RGB
  const double s = t * 4;
  const int i = std::min(3, static_cast<int>(s));
  const double f = s - i;
  for (int k = 0; k < 3; ++k) {
    const double v = kStops[i][k] * (1 - f) + kStops[i + 1][k] * f;
    bgr[2 - k] = static_cast<uint8_t>(std::lround(v));
  }
}

StatusOr<TopView> MakeTopView(const std::string& path, const CellIndex& lo, const CellIndex& hi,
                              int pixels_per_cell) {
  const int64_t wc = static_cast<int64_t>(hi.x) - lo.x + 1;
  const int64_t hc = static_cast<int64_t>(hi.y) - lo.y + 1;
  const int64_t ppc = pixels_per_cell;
  if (wc * ppc > (1 << 15) || hc * ppc > (1 << 15)) {
    return InvalidArgument(path + ": the map spans " + std::to_string(wc) + "x" +
                           std::to_string(hc) + " cells, too many for a PNG top view");
  }
  TopView view;
  view.width = static_cast<int>(wc * ppc);
  view.height = static_cast<int>(hc * ppc);
  view.bgr.assign(static_cast<size_t>(view.width) * view.height * 3, 40);
  return view;
}

Status WriteBgrPng(const std::string& path, int width, int height,
                   const std::vector<uint8_t>& bgr) {
  if (width <= 0 || height <= 0 || bgr.size() != static_cast<size_t>(width) * height * 3) {
    return Internal("WriteBgrPng: bad image size");
  }
  if (static_cast<int64_t>(width) * height > (int64_t{1} << 28)) {
    return InvalidArgument(path + ": top view of " + std::to_string(width) + "x" +
                           std::to_string(height) + " pixels is too large; lower " +
                           "pixels_per_cell");
  }
  const cv::Mat image(height, width, CV_8UC3, const_cast<uint8_t*>(bgr.data()));
  std::vector<uchar> buf;
  try {
    if (!cv::imencode(".png", image, buf)) return IoError(path + ": PNG encoding failed");
  } catch (const cv::Exception& e) {
    return IoError(path + ": PNG encoding failed: " + e.what());
  }
  return WriteFileAtomic(path, std::string_view(reinterpret_cast<const char*>(buf.data()),
                                                buf.size()));
}

}  // namespace percept::maps::internal
