#include "planar.h"

namespace percept::recognition2d::internal {
namespace {

// One output row: o[0..ow) = sum over filter cells (r, c) and features d of
// w(r, c, d) * plane d, row y + r, from column c. Cloned for AVX2 + FMA and
// chosen when the program loads.
__attribute__((target_clones("avx2,fma", "default")))
void CorrelateRow(const PlanarFeatures& map, const float* filter, int fw, int fh, int y, int ow,
                  float* __restrict o) {
  const int dims = map.dims;
  for (int r = 0; r < fh; ++r) {
    for (int c = 0; c < fw; ++c) {
      const float* w = filter + (static_cast<size_t>(r) * fw + c) * dims;
      for (int d = 0; d < dims; ++d) {
        const float wd = w[d];
        if (wd == 0.f) continue;
        const float* __restrict in = map.row(d, y + r) + c;
        for (int x = 0; x < ow; ++x) o[x] += wd * in[x];
      }
    }
  }
}

}  // namespace

PlanarFeatures ToPlanar(const FeatureMap& map) {
  PlanarFeatures p;
  p.width = map.width;
  p.height = map.height;
  p.planes.resize(static_cast<size_t>(kHogDims) * map.width * map.height);
  for (int y = 0; y < map.height; ++y) {
    for (int x = 0; x < map.width; ++x) {
      const float* c = map.cell(x, y);
      for (int d = 0; d < kHogDims; ++d) {
        p.planes[(static_cast<size_t>(d) * map.height + y) * map.width + x] = c[d];
      }
    }
  }
  return p;
}

void Correlate(const PlanarFeatures& map, const float* filter, int fw, int fh, Grid* out) {
  const int ow = map.width - fw + 1;
  const int oh = map.height - fh + 1;
  if (ow <= 0 || oh <= 0 || fw <= 0 || fh <= 0) {
    out->resize(0, 0);
    return;
  }
  out->setZero(oh, ow);
  for (int y = 0; y < oh; ++y) {
    CorrelateRow(map, filter, fw, fh, y, ow, out->data() + static_cast<size_t>(y) * ow);
  }
}

void Correlate(const PlanarFeatures& map, const FeatureMap& filter, Grid* out) {
  if (filter.empty() || map.dims != kHogDims) {
    out->resize(0, 0);
    return;
  }
  Correlate(map, filter.data.data(), filter.width, filter.height, out);
}

}  // namespace percept::recognition2d::internal
