#include "percept/recognition2d/hog.h"

#include <algorithm>
#include <cmath>

#include "percept/core/parallel.h"
#include "planar.h"

namespace percept::recognition2d {
namespace {

// Unit vectors of the 9 orientations 0, 20, ..., 160 degrees (x right, y down).
struct Orientations {
  float u[9];
  float v[9];
  Orientations() {
    for (int o = 0; o < 9; ++o) {
      const double t = o * M_PI / 9.0;
      u[o] = static_cast<float>(std::cos(t));
      v[o] = static_cast<float>(std::sin(t));
    }
  }
};

constexpr float kEps = 0.0001f;
constexpr float kClip = 0.2f;
constexpr float kTextureWeight = 0.2357f;

}  // namespace

FeatureMap ComputeHog(const Image& image, int sbin) {
  static const Orientations kOri;
  const int bw = static_cast<int>(std::lround(static_cast<double>(image.width) / sbin));
  const int bh = static_cast<int>(std::lround(static_cast<double>(image.height) / sbin));
  const int out_w = std::max(bw - 2, 0);
  const int out_h = std::max(bh - 2, 0);
  FeatureMap out(out_w, out_h);
  if (out_w == 0 || out_h == 0 || image.width < 3 || image.height < 3) return out;

  // Orientation histograms (18 per cell) and block energies.
  std::vector<float> hist(static_cast<size_t>(bw) * bh * 18, 0.f);
  const int vis_w = bw * sbin;
  const int vis_h = bh * sbin;
  const int C = image.channels;
  const int stride = image.width * C;
  for (int y = 1; y < vis_h - 1; ++y) {
    const int sy = std::min(y, image.height - 2);
    const float* row = image.data.data() + static_cast<size_t>(sy) * stride;
    const double yp = (y + 0.5) / sbin - 0.5;
    const int iyp = static_cast<int>(std::floor(yp));
    const float vy0 = static_cast<float>(yp - iyp);
    const float vy1 = 1.f - vy0;
    for (int x = 1; x < vis_w - 1; ++x) {
      const int sx = std::min(x, image.width - 2);
      const float* s = row + sx * C;
      float best_dx = 0.f, best_dy = 0.f, best_v = -1.f;
      for (int c = 0; c < C; ++c) {
        const float dx = s[C + c] - s[-C + c];
        const float dy = s[stride + c] - s[-stride + c];
        const float v = dx * dx + dy * dy;
        if (v > best_v) {
          best_v = v;
          best_dx = dx;
          best_dy = dy;
        }
      }
      // Snap to one of 18 orientations.
      float best_dot = 0.f;
      int best_o = 0;
      for (int o = 0; o < 9; ++o) {
        const float dot = kOri.u[o] * best_dx + kOri.v[o] * best_dy;
        if (dot > best_dot) {
          best_dot = dot;
          best_o = o;
        } else if (-dot > best_dot) {
          best_dot = -dot;
          best_o = o + 9;
        }
      }
      const double xp = (x + 0.5) / sbin - 0.5;
      const int ixp = static_cast<int>(std::floor(xp));
      const float vx0 = static_cast<float>(xp - ixp);
      const float vx1 = 1.f - vx0;
      const float mag = std::sqrt(best_v);
      auto add = [&](int cx, int cy, float w) {
        hist[(static_cast<size_t>(cy) * bw + cx) * 18 + best_o] += w * mag;
      };
      if (ixp >= 0 && iyp >= 0) add(ixp, iyp, vx1 * vy1);
      if (ixp + 1 < bw && iyp >= 0) add(ixp + 1, iyp, vx0 * vy1);
      if (ixp >= 0 && iyp + 1 < bh) add(ixp, iyp + 1, vx1 * vy0);
      if (ixp + 1 < bw && iyp + 1 < bh) add(ixp + 1, iyp + 1, vx0 * vy0);
    }
  }
  // Energy of each cell: the squared contrast-insensitive histogram.
  std::vector<float> norm(static_cast<size_t>(bw) * bh, 0.f);
  for (size_t i = 0; i < norm.size(); ++i) {
    const float* h = hist.data() + i * 18;
    float e = 0.f;
    for (int o = 0; o < 9; ++o) e += (h[o] + h[o + 9]) * (h[o] + h[o + 9]);
    norm[i] = e;
  }
  auto block = [&](int x, int y) {  // 2x2 cells with top-left (x, y)
    const float* p = norm.data() + static_cast<size_t>(y) * bw + x;
    return 1.f / std::sqrt(p[0] + p[1] + p[bw] + p[bw + 1] + kEps);
  };
  for (int y = 0; y < out_h; ++y) {
    for (int x = 0; x < out_w; ++x) {
      // The cell is (x + 1, y + 1) in the histogram grid; its four blocks.
      const float n1 = block(x + 1, y + 1);
      const float n2 = block(x + 1, y);
      const float n3 = block(x, y + 1);
      const float n4 = block(x, y);
      const float* h = hist.data() + (static_cast<size_t>(y + 1) * bw + (x + 1)) * 18;
      float* dst = out.cell(x, y);
      float t1 = 0.f, t2 = 0.f, t3 = 0.f, t4 = 0.f;
      for (int o = 0; o < 18; ++o) {
        const float h1 = std::min(h[o] * n1, kClip);
        const float h2 = std::min(h[o] * n2, kClip);
        const float h3 = std::min(h[o] * n3, kClip);
        const float h4 = std::min(h[o] * n4, kClip);
        dst[kHogSigned + o] = 0.5f * (h1 + h2 + h3 + h4);
        t1 += h1;
        t2 += h2;
        t3 += h3;
        t4 += h4;
      }
      for (int o = 0; o < 9; ++o) {
        const float sum = h[o] + h[o + 9];
        const float h1 = std::min(sum * n1, kClip);
        const float h2 = std::min(sum * n2, kClip);
        const float h3 = std::min(sum * n3, kClip);
        const float h4 = std::min(sum * n4, kClip);
        dst[kHogUnsigned + o] = 0.5f * (h1 + h2 + h3 + h4);
      }
      dst[kHogTexture + 0] = kTextureWeight * t1;
      dst[kHogTexture + 1] = kTextureWeight * t2;
      dst[kHogTexture + 2] = kTextureWeight * t3;
      dst[kHogTexture + 3] = kTextureWeight * t4;
      dst[kHogTruncation] = 0.f;
    }
  }
  return out;
}

FeatureMap FlipHog(const FeatureMap& map) {
  // Mirroring maps angle t to 180 - t: signed bin o -> (9 - o) mod 18, unsigned
  // o -> (9 - o) mod 9; the right blocks (n1, n2) trade places with the left.
  int perm[kHogDims];
  for (int o = 0; o < 18; ++o) perm[kHogSigned + o] = kHogSigned + (18 + 9 - o) % 18;
  for (int o = 0; o < 9; ++o) perm[kHogUnsigned + o] = kHogUnsigned + (9 - o) % 9;
  perm[kHogTexture + 0] = kHogTexture + 2;
  perm[kHogTexture + 1] = kHogTexture + 3;
  perm[kHogTexture + 2] = kHogTexture + 0;
  perm[kHogTexture + 3] = kHogTexture + 1;
  perm[kHogTruncation] = kHogTruncation;
  FeatureMap out(map.width, map.height);
  for (int y = 0; y < map.height; ++y) {
    for (int x = 0; x < map.width; ++x) {
      const float* src = map.cell(map.width - 1 - x, y);
      float* dst = out.cell(x, y);
      for (int d = 0; d < kHogDims; ++d) dst[d] = src[perm[d]];
    }
  }
  return out;
}

FeatureMap PadFeatures(const FeatureMap& map, int pad_x, int pad_y) {
  FeatureMap out(map.width + 2 * pad_x, map.height + 2 * pad_y);
  for (int y = 0; y < out.height; ++y) {
    for (int x = 0; x < out.width; ++x) {
      const int sx = x - pad_x;
      const int sy = y - pad_y;
      float* dst = out.cell(x, y);
      if (sx >= 0 && sy >= 0 && sx < map.width && sy < map.height) {
        std::copy_n(map.cell(sx, sy), kHogDims, dst);
      } else {
        dst[kHogTruncation] = 1.f;
      }
    }
  }
  return out;
}

FeaturePyramid BuildPyramid(const Image& image, const PyramidOptions& options) {
  FeaturePyramid pyramid;
  pyramid.interval = options.interval;
  pyramid.pad_x = options.pad_x;
  pyramid.pad_y = options.pad_y;
  pyramid.image_width = image.width;
  pyramid.image_height = image.height;
  const int interval = std::max(1, options.interval);
  const double sc = std::pow(2.0, 1.0 / interval);
  const int min_side = std::min(image.width, image.height);
  const int sbin = options.sbin;
  if (min_side < options.min_cells * sbin) return pyramid;
  const int max_scale =
      1 + static_cast<int>(std::floor(std::log(static_cast<double>(min_side) /
                                               (options.min_cells * sbin)) /
                                      std::log(sc)));
  const int extra = options.part_octave ? interval : 0;
  const int n = max_scale + extra;
  pyramid.levels.resize(static_cast<size_t>(n));
  // Each level: the image scaled by 2^(-i / interval), i = (level - extra).
  // The part octave reuses the image of level i + interval at half the sbin.
  struct Job {
    int level;
    int i;
    int bin;
  };
  std::vector<Job> jobs;
  for (int i = 0; i < max_scale; ++i) jobs.push_back({i + extra, i, sbin});
  for (int i = 0; i < extra; ++i) jobs.push_back({i, i, std::max(2, sbin / 2)});
  Status ignored = ParallelFor(jobs.size(), ResolveThreads(options.threads, jobs.size()),
                               [&](size_t j, int) {
    const Job& job = jobs[j];
    const double scale = std::pow(sc, -job.i);
    const int w = std::max(1, static_cast<int>(std::lround(image.width * scale)));
    const int h = std::max(1, static_cast<int>(std::lround(image.height * scale)));
    const Image scaled = job.i == 0 ? image : ResizeImage(image, w, h);
    PyramidLevel& level = pyramid.levels[static_cast<size_t>(job.level)];
    level.features = PadFeatures(ComputeHog(scaled, job.bin), options.pad_x, options.pad_y);
    level.cell_pixels = job.bin / scale;
    return Status::Ok();
  });
  (void)ignored;
  return pyramid;
}

Grid FilterResponse(const FeatureMap& map, const FeatureMap& filter) {
  Grid out;
  internal::Correlate(internal::ToPlanar(map), filter, &out);
  return out;
}

}  // namespace percept::recognition2d
