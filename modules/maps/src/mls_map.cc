#include "percept/maps/mls_map.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include <Eigen/Dense>

#include "mls_grid.h"

namespace percept::maps {

using internal::BinnedPoint;
using internal::Fused;
using internal::PackCell;

const char* PatchClassName(PatchClass c) {
  switch (c) {
    case PatchClass::kUnknown: return "unknown";
    case PatchClass::kTraversable: return "traversable";
    case PatchClass::kNonTraversable: return "non_traversable";
    case PatchClass::kVertical: return "vertical";
  }
  return "invalid";
}

Status MlsMapOptions::Check() const {
  auto positive = [](double v) { return v > 0 && std::isfinite(v); };
  if (!positive(cell_size)) {
    return InvalidArgument("cell_size must be > 0 (metres), got " + std::to_string(cell_size));
  }
  if (!positive(gap)) {
    return InvalidArgument("gap must be > 0 (metres), got " + std::to_string(gap));
  }
  if (!positive(vertical_depth_threshold) || vertical_depth_threshold >= gap) {
    return InvalidArgument("vertical_depth_threshold must be > 0 and < gap (" +
                           std::to_string(gap) + " m), got " +
                           std::to_string(vertical_depth_threshold));
  }
  if (!positive(max_step)) {
    return InvalidArgument("max_step must be > 0 (metres), got " + std::to_string(max_step));
  }
  if (!(max_slope_deg > 0 && max_slope_deg < 90)) {
    return InvalidArgument("max_slope_deg must be in (0, 90), got " +
                           std::to_string(max_slope_deg));
  }
  return noise.Check();
}

MlsMap::MlsMap(MlsMapOptions options) : options_(std::move(options)) {}

namespace {

// The patch of the interval [b, e) (sorted by z).
MlsPatch IntervalPatch(const BinnedPoint* b, const BinnedPoint* e, double vertical_threshold) {
  MlsPatch p;
  const double lo = b->z, hi = (e - 1)->z;
  const double extent = hi - lo;
  p.count = static_cast<uint32_t>(e - b);
  double sx = 0, sy = 0;
  size_t n = 0;
  if (extent > vertical_threshold) {
    p.mean = hi;
    p.variance = (e - 1)->sigma * (e - 1)->sigma;
    p.depth = extent;
    // The vertical surface: the middle 60 % of the height.
    const double z0 = lo + 0.2 * extent, z1 = hi - 0.2 * extent;
    for (const BinnedPoint* q = b; q != e; ++q) {
      if (q->z < z0 || q->z > z1) continue;
      sx += q->x;
      sy += q->y;
      ++n;
    }
  } else {
    const Fused f = internal::FuseRange(b, e);
    p.mean = f.mean;
    p.variance = f.variance;
    p.depth = 0;
  }
  if (n == 0) {
    for (const BinnedPoint* q = b; q != e; ++q) {
      sx += q->x;
      sy += q->y;
    }
    n = static_cast<size_t>(e - b);
  }
  p.x = sx / static_cast<double>(n);
  p.y = sy / static_cast<double>(n);
  return p;
}

// Vertical distance between the extents of two patches (0 when they overlap).
double ExtentDistance(const MlsPatch& a, const MlsPatch& b) {
  return std::max({0.0, a.Bottom() - b.mean, b.Bottom() - a.mean});
}

MlsPatch MergePatches(const MlsPatch& a, const MlsPatch& b, double vertical_threshold) {
  MlsPatch out;
  const double bottom = std::min(a.Bottom(), b.Bottom());
  const double top = std::max(a.mean, b.mean);
  const double wa = a.count, wb = b.count, w = std::max(1.0, wa + wb);
  out.count = a.count + b.count;
  if (!a.IsVertical() && !b.IsVertical() && top - bottom <= vertical_threshold) {
    const Fused f = internal::KalmanUpdate({a.mean, a.variance}, {b.mean, b.variance});
    out.mean = f.mean;
    out.variance = f.variance;
    out.depth = 0;
    out.x = (wa * a.x + wb * b.x) / w;
    out.y = (wa * a.y + wb * b.y) / w;
    return out;
  }
  out.mean = top;
  if (a.mean > b.mean) {
    out.variance = a.variance;
  } else if (b.mean > a.mean) {
    out.variance = b.variance;
  } else {
    out.variance = std::min(a.variance, b.variance);
  }
  out.depth = top - bottom;
  if (a.IsVertical() != b.IsVertical()) {
    const MlsPatch& v = a.IsVertical() ? a : b;  // the vertical surface's position
    out.x = v.x;
    out.y = v.y;
  } else {
    out.x = (wa * a.x + wb * b.x) / w;
    out.y = (wa * a.y + wb * b.y) / w;
  }
  return out;
}

void SortPatches(std::vector<MlsPatch>* patches) {
  std::sort(patches->begin(), patches->end(), [](const MlsPatch& a, const MlsPatch& b) {
    return a.mean != b.mean ? a.mean < b.mean : a.depth < b.depth;
  });
}

}  // namespace

Status MlsMap::Insert(const PointSet& points,
                      const std::optional<Eigen::Vector3d>& sensor_origin) {
  PERCEPT_RETURN_IF_ERROR(options_.Check());
  PERCEPT_ASSIGN_OR_RETURN(internal::Binned binned,
                           internal::BinPoints(points, options_.cell_size, options_.noise,
                                               sensor_origin));
  const double gap = options_.gap;
  const double vt = options_.vertical_depth_threshold;
  for (const internal::BinnedCell& bc : binned.cells) {
    const BinnedPoint* b = binned.points.data() + bc.begin;
    const BinnedPoint* e = binned.points.data() + bc.end;
    std::vector<MlsPatch>& patches = cells_[PackCell(bc.cell.x, bc.cell.y)];
    const BinnedPoint* start = b;
    for (const BinnedPoint* p = b + 1; p <= e; ++p) {
      if (p != e && p->z - (p - 1)->z <= gap) continue;
      MlsPatch cand = IntervalPatch(start, p, vt);
      start = p;
      // Merge with every existing patch within the gap (repeatedly: a merge
      // can grow the extent towards another patch).
      for (bool merged = true; merged;) {
        merged = false;
        for (size_t k = 0; k < patches.size(); ++k) {
          if (ExtentDistance(cand, patches[k]) <= gap) {
            cand = MergePatches(cand, patches[k], vt);
            patches.erase(patches.begin() + static_cast<std::ptrdiff_t>(k));
            merged = true;
            break;
          }
        }
      }
      patches.push_back(cand);
    }
    SortPatches(&patches);
  }
  return Status::Ok();
}

void MlsMap::Classify() {
  const double gap = options_.gap;
  const double max_step = options_.max_step;
  const double max_slope = std::tan(options_.max_slope_deg * M_PI / 180.0);
  for (auto& kv : cells_) {
    const CellIndex c = internal::UnpackCell(kv.first);
    std::vector<const std::vector<MlsPatch>*> neighbours;
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        const int64_t nx = static_cast<int64_t>(c.x) + dx, ny = static_cast<int64_t>(c.y) + dy;
        if ((dx == 0 && dy == 0) || nx != static_cast<int32_t>(nx) ||
            ny != static_cast<int32_t>(ny)) {
          continue;
        }
        const std::vector<MlsPatch>* n =
            Patches(CellIndex{static_cast<int32_t>(nx), static_cast<int32_t>(ny)});
        if (n != nullptr) neighbours.push_back(n);
      }
    }
    for (MlsPatch& p : kv.second) {
      if (p.IsVertical()) {  // depth > 0: Insert makes depths 0 or > vt
        p.cls = PatchClass::kVertical;
        continue;
      }
      double step = 0;
      // Plane fit z = a (x - px) + b (y - py) + c: normal equations.
      Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
      Eigen::Vector3d atb = Eigen::Vector3d::Zero();
      auto add = [&](double x, double y, double z) {
        const Eigen::Vector3d r(x - p.x, y - p.y, 1.0);
        ata += r * r.transpose();
        atb += r * (z - p.mean);
      };
      add(p.x, p.y, p.mean);
      int plane_points = 1;
      for (const std::vector<MlsPatch>* n : neighbours) {
        const MlsPatch* best = nullptr;
        double best_d = std::numeric_limits<double>::infinity();
        for (const MlsPatch& q : *n) {
          const double d = std::max({0.0, q.Bottom() - p.mean, p.mean - q.mean});
          if (d < best_d) {
            best_d = d;
            best = &q;
          }
        }
        if (best == nullptr || best_d > gap) continue;  // nothing at this level
        if (best->IsVertical()) {
          step = std::max({step, best->mean - p.mean, p.mean - best->Bottom()});
        } else {
          step = std::max(step, std::abs(best->mean - p.mean));
          add(best->x, best->y, best->mean);
          ++plane_points;
        }
      }
      bool steep = false;
      if (plane_points >= 3) {
        // Collinear centres leave the plane undefined: no slope then.
        const Eigen::LDLT<Eigen::Matrix3d> ldlt(ata);
        const double min_det = 1e-12 * std::pow(options_.cell_size, 4);
        if (ldlt.info() == Eigen::Success && ata.determinant() > min_det) {
          const Eigen::Vector3d abc = ldlt.solve(atb);
          steep = std::hypot(abc.x(), abc.y()) > max_slope;
        }
      }
      p.cls = (step > max_step || steep) ? PatchClass::kNonTraversable : PatchClass::kTraversable;
    }
  }
}

bool MlsMap::classified() const {
  for (const auto& kv : cells_) {
    for (const MlsPatch& p : kv.second) {
      if (p.cls == PatchClass::kUnknown) return false;
    }
  }
  return true;
}

size_t MlsMap::num_patches() const {
  size_t n = 0;
  for (const auto& kv : cells_) n += kv.second.size();
  return n;
}

size_t MlsMap::CountByClass(PatchClass c) const {
  size_t n = 0;
  for (const auto& kv : cells_) {
    for (const MlsPatch& p : kv.second) n += p.cls == c ? 1 : 0;
  }
  return n;
}

CellIndex MlsMap::CellOf(double x, double y) const {
  return CellIndex{static_cast<int32_t>(std::floor(x / options_.cell_size)),
                   static_cast<int32_t>(std::floor(y / options_.cell_size))};
}

Eigen::Vector2d MlsMap::CellCenter(const CellIndex& c) const {
  return Eigen::Vector2d((c.x + 0.5) * options_.cell_size, (c.y + 0.5) * options_.cell_size);
}

const std::vector<MlsPatch>* MlsMap::Patches(const CellIndex& c) const {
  const auto it = cells_.find(PackCell(c.x, c.y));
  return it == cells_.end() ? nullptr : &it->second;
}

std::vector<CellIndex> MlsMap::Cells() const { return internal::SortedCells(cells_); }

bool MlsMap::Bounds(CellIndex* lo, CellIndex* hi) const {
  return internal::CellBounds(cells_, lo, hi);
}

void MlsMap::SetPatches(const CellIndex& c, std::vector<MlsPatch> patches) {
  if (patches.empty()) {
    cells_.erase(PackCell(c.x, c.y));
    return;
  }
  SortPatches(&patches);
  cells_[PackCell(c.x, c.y)] = std::move(patches);
}

}  // namespace percept::maps
