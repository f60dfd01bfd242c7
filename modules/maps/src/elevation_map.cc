#include "percept/maps/elevation_map.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "mls_grid.h"

namespace percept::maps {

using internal::BinnedPoint;
using internal::Fused;
using internal::PackCell;

Status HeightNoiseModel::Check() const {
  if (!(sigma > 0) || !std::isfinite(sigma)) {
    return InvalidArgument("noise.sigma must be > 0 (metres), got " + std::to_string(sigma));
  }
  if (!(sigma_per_metre >= 0) || !std::isfinite(sigma_per_metre)) {
    return InvalidArgument("noise.sigma_per_metre must be >= 0, got " +
                           std::to_string(sigma_per_metre));
  }
  return Status::Ok();
}

Status ElevationMapOptions::Check() const {
  if (!(cell_size > 0) || !std::isfinite(cell_size)) {
    return InvalidArgument("cell_size must be > 0 (metres), got " + std::to_string(cell_size));
  }
  if (!(gap > 0) || !std::isfinite(gap)) {
    return InvalidArgument("gap must be > 0 (metres), got " + std::to_string(gap));
  }
  if (!(max_step > 0) || !std::isfinite(max_step)) {
    return InvalidArgument("max_step must be > 0 (metres), got " + std::to_string(max_step));
  }
  return noise.Check();
}

ElevationMap::ElevationMap(ElevationMapOptions options) : options_(std::move(options)) {}

namespace {

// Fuses the floor measurements [begin, end) into the cell's floor estimate.
void UpdateFloor(const BinnedPoint* begin, const BinnedPoint* end, ElevationCell* c) {
  if (begin == end) return;
  const Fused f = internal::FuseRange(begin, end);
  if (c->floor_count == 0) {
    c->floor_mean = f.mean;
    c->floor_variance = f.variance;
    c->floor_min = begin->z;
    c->floor_max = (end - 1)->z;
  } else {
    const Fused u = internal::KalmanUpdate({c->floor_mean, c->floor_variance}, f);
    c->floor_mean = u.mean;
    c->floor_variance = u.variance;
    c->floor_min = std::min(c->floor_min, begin->z);
    c->floor_max = std::max(c->floor_max, (end - 1)->z);
  }
  c->floor_count += static_cast<uint32_t>(end - begin);
}

void MarkGap(double z, ElevationCell* c) {
  c->gap_top = c->has_gap ? std::min(c->gap_top, z) : z;
  c->has_gap = true;
}

}  // namespace

Status ElevationMap::Insert(const PointSet& points,
                            const std::optional<Eigen::Vector3d>& sensor_origin) {
  PERCEPT_RETURN_IF_ERROR(options_.Check());
  PERCEPT_ASSIGN_OR_RETURN(internal::Binned binned,
                           internal::BinPoints(points, options_.cell_size, options_.noise,
                                               sensor_origin));
  for (const internal::BinnedCell& bc : binned.cells) {
    const BinnedPoint* b = binned.points.data() + bc.begin;
    const BinnedPoint* e = binned.points.data() + bc.end;
    ElevationCell& c = cells_[PackCell(bc.cell.x, bc.cell.y)];
    // Plain map: every measurement.
    const Fused all = internal::FuseRange(b, e);
    if (c.count == 0) {
      c.mean = all.mean;
      c.variance = all.variance;
      c.min_z = b->z;
      c.max_z = (e - 1)->z;
    } else {
      const Fused u = internal::KalmanUpdate({c.mean, c.variance}, all);
      c.mean = u.mean;
      c.variance = u.variance;
      c.min_z = std::min(c.min_z, b->z);
      c.max_z = std::max(c.max_z, (e - 1)->z);
    }
    c.count += static_cast<uint32_t>(e - b);
    // Extended map: the batch's lowest interval (below its first gap).
    const BinnedPoint* split = e;
    for (const BinnedPoint* p = b + 1; p < e; ++p) {
      if (p->z - (p - 1)->z > options_.gap) {
        split = p;
        break;
      }
    }
    if (c.floor_count == 0) {
      UpdateFloor(b, split, &c);
      if (split != e) MarkGap(split->z, &c);
    } else if ((split - 1)->z < c.floor_min - options_.gap) {
      // A floor below what was seen so far (e.g. the road after the deck):
      // the old floor is above a gap now.
      MarkGap(c.floor_min, &c);
      c.floor_count = 0;
      UpdateFloor(b, split, &c);
      if (split != e) MarkGap(split->z, &c);
    } else if (b->z > c.floor_max + options_.gap) {
      MarkGap(b->z, &c);  // the whole batch is above the known floor
    } else {
      UpdateFloor(b, split, &c);
      if (split != e) MarkGap(split->z, &c);
    }
  }
  return Status::Ok();
}

CellIndex ElevationMap::CellOf(double x, double y) const {
  return CellIndex{static_cast<int32_t>(std::floor(x / options_.cell_size)),
                   static_cast<int32_t>(std::floor(y / options_.cell_size))};
}

Eigen::Vector2d ElevationMap::CellCenter(const CellIndex& c) const {
  return Eigen::Vector2d((c.x + 0.5) * options_.cell_size, (c.y + 0.5) * options_.cell_size);
}

const ElevationCell* ElevationMap::Cell(const CellIndex& c) const {
  const auto it = cells_.find(PackCell(c.x, c.y));
  return it == cells_.end() ? nullptr : &it->second;
}

std::vector<CellIndex> ElevationMap::Cells() const { return internal::SortedCells(cells_); }

bool ElevationMap::Bounds(CellIndex* lo, CellIndex* hi) const {
  return internal::CellBounds(cells_, lo, hi);
}

double ElevationMap::MaxStep(const CellIndex& c, bool extended) const {
  const ElevationCell* cell = Cell(c);
  if (cell == nullptr) return 0;
  const double h = Height(*cell, extended);
  double step = 0;
  for (int dy = -1; dy <= 1; ++dy) {
    for (int dx = -1; dx <= 1; ++dx) {
      const int64_t nx = static_cast<int64_t>(c.x) + dx, ny = static_cast<int64_t>(c.y) + dy;
      if ((dx == 0 && dy == 0) || nx != static_cast<int32_t>(nx) ||
          ny != static_cast<int32_t>(ny)) {
        continue;
      }
      const ElevationCell* n = Cell(CellIndex{static_cast<int32_t>(nx), static_cast<int32_t>(ny)});
      if (n == nullptr) continue;
      step = std::max(step, std::abs(Height(*n, extended) - h));
    }
  }
  return step;
}

bool ElevationMap::IsObstacle(const CellIndex& c, bool extended) const {
  return MaxStep(c, extended) > options_.max_step;
}

bool ElevationMap::HasGap(const CellIndex& c) const {
  const ElevationCell* cell = Cell(c);
  return cell != nullptr && cell->has_gap;
}

Status ElevationMap::WritePng(const std::string& path,
                              const ElevationPngOptions& options) const {
  if (options.pixels_per_cell < 1) {
    return InvalidArgument("pixels_per_cell must be >= 1, got " +
                           std::to_string(options.pixels_per_cell));
  }
  CellIndex lo, hi;
  if (!Bounds(&lo, &hi)) {
    return internal::WriteBgrPng(path, 1, 1, std::vector<uint8_t>(3, 40));
  }
  PERCEPT_ASSIGN_OR_RETURN(internal::TopView view,
                           internal::MakeTopView(path, lo, hi, options.pixels_per_cell));
  const int64_t ppc = options.pixels_per_cell;
  const int w = view.width, h = view.height;
  std::vector<uint8_t>& img = view.bgr;
  double zmin = std::numeric_limits<double>::infinity(), zmax = -zmin;
  for (const auto& kv : cells_) {
    const double z = Height(kv.second, options.extended);
    zmin = std::min(zmin, z);
    zmax = std::max(zmax, z);
  }
  const double range = zmax > zmin ? zmax - zmin : 1.0;
  for (const auto& kv : cells_) {
    const CellIndex c = internal::UnpackCell(kv.first);
    uint8_t bgr[3];
    internal::RampColour((Height(kv.second, options.extended) - zmin) / range, bgr);
    if (options.mark_obstacles && IsObstacle(c, options.extended)) {
      bgr[0] = 0;
      bgr[1] = 0;
      bgr[2] = 230;
    }
    const int px = static_cast<int>((c.x - lo.x) * ppc);
    const int py = static_cast<int>((hi.y - c.y) * ppc);
    for (int v = 0; v < ppc; ++v) {
      for (int u = 0; u < ppc; ++u) {
        uint8_t* q = &img[(static_cast<size_t>(py + v) * w + px + u) * 3];
        q[0] = bgr[0];
        q[1] = bgr[1];
        q[2] = bgr[2];
      }
    }
    if (options.extended && options.mark_gaps && kv.second.has_gap) {
      uint8_t* q = &img[(static_cast<size_t>(py + ppc / 2) * w + px + ppc / 2) * 3];
      q[0] = q[1] = q[2] = 255;
    }
  }
  return internal::WriteBgrPng(path, w, h, img);
}

}  // namespace percept::maps
