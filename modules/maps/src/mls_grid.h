// Private helpers shared by the elevation and MLS maps: cell keys, binning of
// points into cells (sorted by z within a cell), colours and PNG encoding.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "percept/core/point_set.h"
#include "percept/core/status.h"
#include "percept/maps/elevation_map.h"

namespace percept::maps::internal {

inline uint64_t PackCell(int32_t x, int32_t y) {
  return (static_cast<uint64_t>(static_cast<uint32_t>(x)) << 32) |
         static_cast<uint64_t>(static_cast<uint32_t>(y));
}
inline CellIndex UnpackCell(uint64_t key) {
  return CellIndex{static_cast<int32_t>(static_cast<uint32_t>(key >> 32)),
                   static_cast<int32_t>(static_cast<uint32_t>(key & 0xffffffffu))};
}

// The keys of a cell map (PackCell -> anything) as cells sorted by (y, x).
template <class CellMap>
std::vector<CellIndex> SortedCells(const CellMap& cells) {
  std::vector<CellIndex> out;
  out.reserve(cells.size());
  for (const auto& kv : cells) out.push_back(UnpackCell(kv.first));
  std::sort(out.begin(), out.end(), [](const CellIndex& a, const CellIndex& b) {
    return a.y != b.y ? a.y < b.y : a.x < b.x;
  });
  return out;
}

// The bounding cells of a cell map; false when it is empty.
template <class CellMap>
bool CellBounds(const CellMap& cells, CellIndex* lo, CellIndex* hi) {
  if (cells.empty()) return false;
  CellIndex l{std::numeric_limits<int32_t>::max(), std::numeric_limits<int32_t>::max()};
  CellIndex h{std::numeric_limits<int32_t>::min(), std::numeric_limits<int32_t>::min()};
  for (const auto& kv : cells) {
    const CellIndex c = UnpackCell(kv.first);
    l.x = std::min(l.x, c.x);
    l.y = std::min(l.y, c.y);
    h.x = std::max(h.x, c.x);
    h.y = std::max(h.y, c.y);
  }
  *lo = l;
  *hi = h;
  return true;
}

// A top-view image of the cells lo..hi, `pixels_per_cell` on a side, dark
// grey: the size checks both maps' WritePng share.
struct TopView {
  int width = 0, height = 0;
  std::vector<uint8_t> bgr;
};
StatusOr<TopView> MakeTopView(const std::string& path, const CellIndex& lo, const CellIndex& hi,
                              int pixels_per_cell);

struct BinnedPoint {
  double x, y, z;
  double sigma;
};

struct BinnedCell {
  CellIndex cell;
  uint32_t begin = 0;  // into Binned::points
  uint32_t end = 0;
};

// Points grouped by cell; each cell's points sorted by z (ascending).
struct Binned {
  std::vector<BinnedPoint> points;
  std::vector<BinnedCell> cells;
};

// Bins the finite points of `points` (world coordinates) into cells of
// `cell_size`. Sigma per point from `noise` (range from `origin` if given).
// O(n) with a counting sort over the bounding box when it is dense enough,
// else a sort by cell key. A point outside the int32 cell range, or a
// non-finite origin, is an error.
StatusOr<Binned> BinPoints(const PointSet& points, double cell_size,
                           const HeightNoiseModel& noise,
                           const std::optional<Eigen::Vector3d>& origin);

// Inverse-variance (Kalman) fusion of measurements z_i with sigma_i.
struct Fused {
  double mean = 0;
  double variance = 0;
};
Fused FuseRange(const BinnedPoint* begin, const BinnedPoint* end);
// Kalman update of estimate (m, v) with a measurement (z, r).
inline Fused KalmanUpdate(const Fused& a, const Fused& b) {
  const double s = a.variance + b.variance;
  if (!(s > 0)) return Fused{0.5 * (a.mean + b.mean), 0};
  Fused out;
  out.mean = (b.variance * a.mean + a.variance * b.mean) / s;
  out.variance = a.variance * b.variance / s;
  return out;
}

// A colour ramp (blue, cyan, green, yellow, red) for t in [0, 1]: BGR.
void RampColour(double t, uint8_t bgr[3]);

// Encodes a BGR image (row-major, width * height * 3 bytes) as PNG and
// writes it atomically.
Status WriteBgrPng(const std::string& path, int width, int height,
                   const std::vector<uint8_t>& bgr);

}  // namespace percept::maps::internal
