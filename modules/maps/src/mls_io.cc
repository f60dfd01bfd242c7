// MLS map files: the binary format (docs/mls_format.md), PLY boxes and the
// PNG top view.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "mls_grid.h"
#include "percept/core/atomic_file.h"
#include "percept/core/binary_io.h"
#include "percept/maps/mls_map.h"

namespace percept::maps {

namespace {

constexpr char kMagic[8] = {'P', 'C', 'P', 'T', 'M', 'L', 'S', '\0'};
constexpr uint32_t kVersion = 1;
constexpr size_t kCellHeaderBytes = 12;  // int32 x, int32 y, uint32 patches
constexpr size_t kPatchBytes = 45;       // 5 doubles, uint32, uint8

}  // namespace

std::string MlsMap::Serialize() const {
  BinaryWriter w;
  w.PutBytes(kMagic, sizeof(kMagic));
  w.Put<uint32_t>(kVersion);
  w.Put<double>(options_.cell_size);
  w.Put<double>(options_.gap);
  w.Put<double>(options_.vertical_depth_threshold);
  w.Put<double>(options_.max_step);
  w.Put<double>(options_.max_slope_deg);
  w.Put<double>(options_.noise.sigma);
  w.Put<double>(options_.noise.sigma_per_metre);
  const std::vector<CellIndex> cells = Cells();
  w.Put<uint64_t>(cells.size());
  for (const CellIndex& c : cells) {
    const std::vector<MlsPatch>& patches = *Patches(c);
    w.Put<int32_t>(c.x);
    w.Put<int32_t>(c.y);
    w.Put<uint32_t>(static_cast<uint32_t>(patches.size()));
    for (const MlsPatch& p : patches) {
      w.Put<double>(p.mean);
      w.Put<double>(p.variance);
      w.Put<double>(p.depth);
      w.Put<double>(p.x);
      w.Put<double>(p.y);
      w.Put<uint32_t>(p.count);
      w.Put<uint8_t>(static_cast<uint8_t>(p.cls));
    }
  }
  return w.data();
}

StatusOr<MlsMap> MlsMap::Deserialize(const std::string& data, const std::string& name) {
  BinaryReader r(name, data);
  char magic[8];
  PERCEPT_RETURN_IF_ERROR(r.GetBytes(magic, sizeof(magic), "the magic \"PCPTMLS\\0\""));
  if (std::memcmp(magic, kMagic, sizeof(kMagic)) != 0) {
    return r.Error(0, "expected the magic \"PCPTMLS\\0\" of a percept MLS map, found other bytes");
  }
  uint32_t version = 0;
  const size_t version_at = r.offset();
  PERCEPT_RETURN_IF_ERROR(r.Get(&version, "the format version"));
  if (version != kVersion) {
    return r.Error(version_at, "unsupported MLS map format version " + std::to_string(version) +
                                   "; this build reads version " + std::to_string(kVersion));
  }
  MlsMapOptions o;
  const size_t options_at = r.offset();
  PERCEPT_RETURN_IF_ERROR(r.Get(&o.cell_size, "cell_size"));
  PERCEPT_RETURN_IF_ERROR(r.Get(&o.gap, "gap"));
  PERCEPT_RETURN_IF_ERROR(r.Get(&o.vertical_depth_threshold, "vertical_depth_threshold"));
  PERCEPT_RETURN_IF_ERROR(r.Get(&o.max_step, "max_step"));
  PERCEPT_RETURN_IF_ERROR(r.Get(&o.max_slope_deg, "max_slope_deg"));
  PERCEPT_RETURN_IF_ERROR(r.Get(&o.noise.sigma, "noise sigma"));
  PERCEPT_RETURN_IF_ERROR(r.Get(&o.noise.sigma_per_metre, "noise sigma_per_metre"));
  const Status options_ok = o.Check();
  if (!options_ok.ok()) {
    return r.Error(options_at, "invalid map options: " + options_ok.message());
  }
  MlsMap map(o);
  uint64_t num_cells = 0;
  PERCEPT_RETURN_IF_ERROR(r.Get(&num_cells, "the cell count"));
  PERCEPT_RETURN_IF_ERROR(r.CheckCount(num_cells, kCellHeaderBytes + kPatchBytes, "cells"));
  map.cells_.reserve(static_cast<size_t>(num_cells));
  bool have_prev = false;
  CellIndex prev;
  for (uint64_t i = 0; i < num_cells; ++i) {
    const size_t cell_at = r.offset();
    CellIndex c;
    uint32_t n = 0;
    PERCEPT_RETURN_IF_ERROR(r.Get(&c.x, "a cell's x index"));
    PERCEPT_RETURN_IF_ERROR(r.Get(&c.y, "a cell's y index"));
    PERCEPT_RETURN_IF_ERROR(r.Get(&n, "a cell's patch count"));
    if (have_prev && !(c.y > prev.y || (c.y == prev.y && c.x > prev.x))) {
      return r.Error(cell_at, "expected cells in increasing (y, x) order, cell (" +
                                  std::to_string(c.x) + ", " + std::to_string(c.y) +
                                  ") follows (" + std::to_string(prev.x) + ", " +
                                  std::to_string(prev.y) + ")");
    }
    if (n == 0) return r.Error(cell_at + 8, "expected a patch count >= 1, got 0");
    PERCEPT_RETURN_IF_ERROR(r.CheckCount(n, kPatchBytes, "patches"));
    std::vector<MlsPatch> patches(n);
    for (MlsPatch& p : patches) {
      const size_t patch_at = r.offset();
      uint8_t cls = 0;
      PERCEPT_RETURN_IF_ERROR(r.Get(&p.mean, "a patch mean"));
      PERCEPT_RETURN_IF_ERROR(r.Get(&p.variance, "a patch variance"));
      PERCEPT_RETURN_IF_ERROR(r.Get(&p.depth, "a patch depth"));
      PERCEPT_RETURN_IF_ERROR(r.Get(&p.x, "a patch x"));
      PERCEPT_RETURN_IF_ERROR(r.Get(&p.y, "a patch y"));
      PERCEPT_RETURN_IF_ERROR(r.Get(&p.count, "a patch count"));
      PERCEPT_RETURN_IF_ERROR(r.Get(&cls, "a patch class"));
      if (!std::isfinite(p.mean) || !std::isfinite(p.x) || !std::isfinite(p.y) ||
          !(p.variance >= 0) || !std::isfinite(p.variance) || !(p.depth >= 0) ||
          !std::isfinite(p.depth)) {
        return r.Error(patch_at, "expected a patch with finite mean, x, y and variance, depth "
                                 ">= 0");
      }
      if (cls > static_cast<uint8_t>(PatchClass::kVertical)) {
        return r.Error(patch_at + 44, "expected a patch class 0..3, got " + std::to_string(cls));
      }
      p.cls = static_cast<PatchClass>(cls);
    }
    map.cells_[internal::PackCell(c.x, c.y)] = std::move(patches);
    prev = c;
    have_prev = true;
  }
  PERCEPT_RETURN_IF_ERROR(r.ExpectEnd());
  return map;
}

Status MlsMap::Write(const std::string& path) const { return WriteFileAtomic(path, Serialize()); }

StatusOr<MlsMap> MlsMap::Read(const std::string& path) {
  PERCEPT_ASSIGN_OR_RETURN(std::string data, ReadFile(path));
  return Deserialize(data, path);
}

namespace {

void ClassColour(PatchClass c, uint8_t rgb[3]) {
  switch (c) {
    case PatchClass::kTraversable: rgb[0] = 40; rgb[1] = 200; rgb[2] = 40; return;
    case PatchClass::kNonTraversable: rgb[0] = 220; rgb[1] = 30; rgb[2] = 30; return;
    case PatchClass::kVertical: rgb[0] = 40; rgb[1] = 80; rgb[2] = 230; return;
    case PatchClass::kUnknown: break;
  }
  rgb[0] = rgb[1] = rgb[2] = 150;
}

}  // namespace

Status MlsMap::WritePly(const std::string& path) const {
  const std::vector<CellIndex> cells = Cells();
  const size_t n = num_patches();
  std::string out;
  out += "ply\nformat binary_little_endian 1.0\n";
  out += "comment percept MLS map: " + std::to_string(n) + " patches, cell size " +
         std::to_string(options_.cell_size) + " m\n";
  out += "comment colours: traversable green, non-traversable red, vertical blue, unknown grey\n";
  out += "element vertex " + std::to_string(8 * n) + "\n";
  out += "property double x\nproperty double y\nproperty double z\n";
  out += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  out += "element face " + std::to_string(12 * n) + "\n";
  out += "property list uchar int vertex_indices\nend_header\n";
  BinaryWriter v, f;
  static const int kFaces[12][3] = {{0, 2, 1}, {0, 3, 2}, {4, 5, 6}, {4, 6, 7},
                                    {0, 1, 5}, {0, 5, 4}, {1, 2, 6}, {1, 6, 5},
                                    {2, 3, 7}, {2, 7, 6}, {3, 0, 4}, {3, 4, 7}};
  const double s = options_.cell_size;
  int32_t base = 0;
  for (const CellIndex& c : cells) {
    const double x0 = c.x * s, x1 = (c.x + 1) * s, y0 = c.y * s, y1 = (c.y + 1) * s;
    for (const MlsPatch& p : *Patches(c)) {
      const double z1 = p.mean;
      const double z0 =
          p.IsVertical() ? p.Bottom() : p.mean - std::max(2 * std::sqrt(p.variance), s / 20);
      uint8_t rgb[3];
      ClassColour(p.cls, rgb);
      const double xs[4] = {x0, x1, x1, x0}, ys[4] = {y0, y0, y1, y1};
      for (int level = 0; level < 2; ++level) {
        for (int k = 0; k < 4; ++k) {
          v.Put<double>(xs[k]);
          v.Put<double>(ys[k]);
          v.Put<double>(level == 0 ? z0 : z1);
          v.PutBytes(rgb, 3);
        }
      }
      for (const auto& tri : kFaces) {
        f.Put<uint8_t>(3);
        for (int k = 0; k < 3; ++k) f.Put<int32_t>(base + tri[k]);
      }
      base += 8;
    }
  }
  out += v.data();
  out += f.data();
  return WriteFileAtomic(path, out);
}

Status MlsMap::WritePng(const std::string& path, const MlsPngOptions& options) const {
  if (options.pixels_per_cell < 1) {
    return InvalidArgument("pixels_per_cell must be >= 1, got " +
                           std::to_string(options.pixels_per_cell));
  }
  CellIndex lo, hi;
  if (!Bounds(&lo, &hi)) return internal::WriteBgrPng(path, 1, 1, std::vector<uint8_t>(3, 40));
  PERCEPT_ASSIGN_OR_RETURN(internal::TopView view,
                           internal::MakeTopView(path, lo, hi, options.pixels_per_cell));
  const int64_t ppc = options.pixels_per_cell;
  const int w = view.width, h = view.height;
  std::vector<uint8_t>& img = view.bgr;
  auto chosen = [&](const std::vector<MlsPatch>& ps) -> const MlsPatch& {
    return options.lowest_level ? ps.front() : ps.back();
  };
  double zmin = std::numeric_limits<double>::infinity(), zmax = -zmin;
  for (const auto& kv : cells_) {
    const double z = chosen(kv.second).mean;
    zmin = std::min(zmin, z);
    zmax = std::max(zmax, z);
  }
  const double range = zmax > zmin ? zmax - zmin : 1.0;
  for (const auto& kv : cells_) {
    const CellIndex c = internal::UnpackCell(kv.first);
    const MlsPatch& p = chosen(kv.second);
    uint8_t bgr[3];
    if (options.colour == MlsPngOptions::Colour::kClass) {
      uint8_t rgb[3];
      ClassColour(p.cls, rgb);
      bgr[0] = rgb[2];
      bgr[1] = rgb[1];
      bgr[2] = rgb[0];
    } else {
      internal::RampColour((p.mean - zmin) / range, bgr);
    }
    const int px = static_cast<int>((c.x - lo.x) * ppc);
    const int py = static_cast<int>((hi.y - c.y) * ppc);
    for (int vv = 0; vv < ppc; ++vv) {
      for (int u = 0; u < ppc; ++u) {
        uint8_t* q = &img[(static_cast<size_t>(py + vv) * w + px + u) * 3];
        q[0] = bgr[0];
        q[1] = bgr[1];
        q[2] = bgr[2];
      }
    }
  }
  return internal::WriteBgrPng(path, w, h, img);
}

}  // namespace percept::maps
