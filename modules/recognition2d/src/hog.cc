#include "percept/recognition2d/hog.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <memory>

#include <immintrin.h>

#include "percept/core/parallel.h"
#include "opencv_image.h"
#include "planar.h"
#include "pool.h"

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

// One image row's gradients: per pixel x in [1, width - 2] the orientation
// bin (0..17) and magnitude of the strongest channel's gradient (first
// channel on ties). The orientation snap runs 4 pixels at a time in SSE with
// the scalar code's products and sums (no FMA), so results are identical.
template <int C>
void GradientRowC(const float* __restrict row, int width, int stride, float* __restrict bdx,
                  float* __restrict bdy, int32_t* __restrict ori, float* __restrict mag) {
  static const Orientations kOri;
  for (int x = 1; x < width - 1; ++x) {
    const float* s = row + x * C;
    float best_dx = s[C] - s[-C];
    float best_dy = s[stride] - s[-stride];
    float best_v = best_dx * best_dx + best_dy * best_dy;
    for (int c = 1; c < C; ++c) {
      const float dx = s[C + c] - s[-C + c];
      const float dy = s[stride + c] - s[-stride + c];
      const float vv = dx * dx + dy * dy;
      if (vv > best_v) {
        best_v = vv;
        best_dx = dx;
        best_dy = dy;
      }
    }
    bdx[x] = best_dx;
    bdy[x] = best_dy;
    mag[x] = best_v;
  }
  int x = 1;
  const __m128 sign = _mm_set1_ps(-0.f);
  for (; x + 4 <= width - 1; x += 4) {
    const __m128 dx = _mm_loadu_ps(bdx + x);
    const __m128 dy = _mm_loadu_ps(bdy + x);
    __m128 best_dot = _mm_setzero_ps();
    __m128i best_o = _mm_setzero_si128();
    for (int o = 0; o < 9; ++o) {
      const __m128 dot = _mm_add_ps(_mm_mul_ps(_mm_set1_ps(kOri.u[o]), dx),
                                    _mm_mul_ps(_mm_set1_ps(kOri.v[o]), dy));
      const __m128 ndot = _mm_xor_ps(dot, sign);
      const __m128 pos = _mm_cmpgt_ps(dot, best_dot);
      const __m128 neg = _mm_andnot_ps(pos, _mm_cmpgt_ps(ndot, best_dot));
      best_dot = _mm_or_ps(_mm_and_ps(pos, dot), _mm_andnot_ps(pos, best_dot));
      best_dot = _mm_or_ps(_mm_and_ps(neg, ndot), _mm_andnot_ps(neg, best_dot));
      const __m128i ipos = _mm_castps_si128(pos), ineg = _mm_castps_si128(neg);
      best_o = _mm_or_si128(_mm_and_si128(ipos, _mm_set1_epi32(o)), _mm_andnot_si128(ipos, best_o));
      best_o = _mm_or_si128(_mm_and_si128(ineg, _mm_set1_epi32(o + 9)), _mm_andnot_si128(ineg, best_o));
    }
    _mm_storeu_si128(reinterpret_cast<__m128i*>(ori + x), best_o);
    // sqrtps is IEEE-exact, as std::sqrt.
    _mm_storeu_ps(mag + x, _mm_sqrt_ps(_mm_loadu_ps(mag + x)));
  }
  for (; x < width - 1; ++x) {
    float best_dot = 0.f;
    int32_t best_o = 0;
    for (int o = 0; o < 9; ++o) {
      const float dot = kOri.u[o] * bdx[x] + kOri.v[o] * bdy[x];
      if (dot > best_dot) {
        best_dot = dot;
        best_o = o;
      } else if (-dot > best_dot) {
        best_dot = -dot;
        best_o = o + 9;
      }
    }
    ori[x] = best_o;
    mag[x] = std::sqrt(mag[x]);
  }
}

// bdx / bdy: scratch of `width` floats.
void GradientRow(const float* row, int width, int channels, int stride, float* bdx, float* bdy,
                 int32_t* ori, float* mag) {
  switch (channels) {
    case 1: GradientRowC<1>(row, width, stride, bdx, bdy, ori, mag); break;
    case 2: GradientRowC<2>(row, width, stride, bdx, bdy, ori, mag); break;
    case 3: GradientRowC<3>(row, width, stride, bdx, bdy, ori, mag); break;
    default: GradientRowC<4>(row, width, stride, bdx, bdy, ori, mag); break;
  }
}

// The histograms of one cell size, filled row by row.
class HogAccumulator {
 public:
  // `hist` holds the histograms (its capacity is reused).
  HogAccumulator(int width, int height, int sbin, std::vector<float>* hist)
      : sbin_(sbin), hist_(*hist) {
    bw_ = static_cast<int>(std::lround(static_cast<double>(width) / sbin));
    bh_ = static_cast<int>(std::lround(static_cast<double>(height) / sbin));
    vis_w_ = bw_ * sbin;
    vis_h_ = bh_ * sbin;
    ok_ = bw_ - 2 > 0 && bh_ - 2 > 0 && width >= 3 && height >= 3;
    if (!ok_) return;
    hist_.assign(static_cast<size_t>(bw_) * bh_ * 18, 0.f);
    // Per column: the sampled pixel, the left cell and the weights.
    col_sx_.resize(static_cast<size_t>(vis_w_));
    col_ix_.resize(static_cast<size_t>(vis_w_));
    col_v0_.resize(static_cast<size_t>(vis_w_));
    col_v1_.resize(static_cast<size_t>(vis_w_));
    for (int x = 1; x < vis_w_ - 1; ++x) {
      col_sx_[static_cast<size_t>(x)] = std::min(x, width - 2);
      const double xp = (x + 0.5) / sbin - 0.5;
      const int ixp = static_cast<int>(std::floor(xp));
      col_ix_[static_cast<size_t>(x)] = ixp;
      col_v0_[static_cast<size_t>(x)] = static_cast<float>(xp - ixp);
      col_v1_[static_cast<size_t>(x)] = 1.f - static_cast<float>(xp - ixp);
    }
  }
  bool ok() const { return ok_; }
  // Rows y = 1 .. last_row() sample image rows min(y, height - 2).
  int last_row() const { return ok_ ? vis_h_ - 2 : 0; }

  // Adds visible row y, whose sampled image row has gradients ori / mag.
  void AddRow(int y, const int32_t* ori, const float* mag) {
    const int bw = bw_;
    const double yp = (y + 0.5) / sbin_ - 0.5;
    const int iyp = static_cast<int>(std::floor(yp));
    const float vy0 = static_cast<float>(yp - iyp);
    const float vy1 = 1.f - vy0;
    float* row0 = iyp >= 0 ? hist_.data() + static_cast<size_t>(iyp) * bw * 18 : nullptr;
    float* row1 = iyp + 1 < bh_ ? hist_.data() + static_cast<size_t>(iyp + 1) * bw * 18 : nullptr;
    for (int x = 1; x < vis_w_ - 1; ++x) {
      const size_t xi = static_cast<size_t>(x);
      const int sx = col_sx_[xi];
      const int best_o = ori[sx];
      const float m = mag[sx];
      const int ixp = col_ix_[xi];
      const float vx0 = col_v0_[xi];
      const float vx1 = col_v1_[xi];
      const bool left = ixp >= 0;
      const bool right = ixp + 1 < bw;
      const ptrdiff_t off = static_cast<ptrdiff_t>(ixp) * 18 + best_o;
      if (row0) {
        if (left) row0[off] += (vx1 * vy1) * m;
        if (right) row0[off + 18] += (vx0 * vy1) * m;
      }
      if (row1) {
        if (left) row1[off] += (vx1 * vy0) * m;
        if (right) row1[off + 18] += (vx0 * vy0) * m;
      }
    }
  }

  // The features, padded by pad_x / pad_y cells (zero, truncation feature 1),
  // into *map_out, whose storage is reused: every value is written.
  void Finish(int pad_x, int pad_y, FeatureMap* map_out) const {
    const int out_w = std::max(bw_ - 2, 0);
    const int out_h = std::max(bh_ - 2, 0);
    FeatureMap& out = *map_out;
    out.width = out_w + 2 * pad_x;
    out.height = out_h + 2 * pad_y;
    out.data.resize(static_cast<size_t>(out.width) * out.height * kHogDims);
    for (int y = 0; y < out.height; ++y) {
      const bool inside_y = ok_ && y >= pad_y && y < pad_y + out_h;
      for (int x = 0; x < out.width; ++x) {
        if (!inside_y || x < pad_x || x >= pad_x + out_w) {
          float* c = out.cell(x, y);
          std::fill(c, c + kHogDims, 0.f);
          c[kHogTruncation] = 1.f;
        }
      }
    }
    if (!ok_) {
      // No interior cells computed: zero them (without padding, all cells).
      for (int y = pad_y; y < pad_y + out_h; ++y)
        for (int x = pad_x; x < pad_x + out_w; ++x) std::fill(out.cell(x, y), out.cell(x, y) + kHogDims, 0.f);
      return;
    }
    const int bw = bw_;
    // Energy of each cell: the squared contrast-insensitive histogram.
    std::vector<float> norm(static_cast<size_t>(bw) * bh_, 0.f);
    for (size_t i = 0; i < norm.size(); ++i) {
      const float* h = hist_.data() + i * 18;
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
        const float* h = hist_.data() + (static_cast<size_t>(y + 1) * bw + (x + 1)) * 18;
        float* dst = out.cell(x + pad_x, y + pad_y);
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
  }

 private:
  int sbin_;
  std::vector<float>& hist_;
  int bw_ = 0, bh_ = 0, vis_w_ = 0, vis_h_ = 0;
  bool ok_ = false;
  std::vector<int> col_sx_, col_ix_;
  std::vector<float> col_v0_, col_v1_;
};

// The HOG of an image (samples interleaved, `channels` per pixel) for each
// of `n` cell sizes, padded: the gradients of each image row are computed
// once, for every cell size.
// `hists` (n buffers) keep their capacity between calls.
void ComputeHogs(const float* data, int width, int height, int channels, const int* sbins, int n,
                 int pad_x, int pad_y, std::vector<float>* hists, FeatureMap* const* out) {
  std::vector<HogAccumulator> acc;
  acc.reserve(static_cast<size_t>(n));
  int last = 0;
  for (int k = 0; k < n; ++k) {
    acc.emplace_back(width, height, sbins[k], &hists[k]);
    last = std::max(last, acc.back().last_row());
  }
  std::vector<int32_t> ori(static_cast<size_t>(std::max(width, 1)), 0);
  std::vector<float> mag(static_cast<size_t>(std::max(width, 1)), 0.f);
  std::vector<float> bdx(mag.size()), bdy(mag.size());
  const int stride = width * channels;
  int computed = -1;
  for (int y = 1; y <= last; ++y) {
    const int sy = std::min(y, height - 2);
    if (sy != computed) {
      GradientRow(data + static_cast<size_t>(sy) * stride, width, channels, stride, bdx.data(),
                  bdy.data(), ori.data(), mag.data());
      computed = sy;
    }
    for (HogAccumulator& a : acc) {
      if (a.ok() && y <= a.last_row()) a.AddRow(y, ori.data(), mag.data());
    }
  }
  for (int k = 0; k < n; ++k) acc[static_cast<size_t>(k)].Finish(pad_x, pad_y, out[k]);
}

// Buffers kept between pyramid builds, per job (scale): the resized image
// and the histograms, so repeated builds do not page in fresh memory.
struct PyramidScratch {
  std::vector<cv::Mat> resized;
  std::vector<std::array<std::vector<float>, 3>> hists;
};

internal::Pool<PyramidScratch> g_scratch(2);

}  // namespace

FeatureMap ComputeHog(const Image& image, int sbin) {
  FeatureMap out;
  FeatureMap* outs[1] = {&out};
  std::vector<float> hist;
  ComputeHogs(image.data.data(), image.width, image.height, image.channels, &sbin, 1, 0, 0, &hist,
              outs);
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
  internal::BuildPyramidInto(image, options, &pyramid);
  return pyramid;
}

namespace internal {

namespace {

Pool<FeaturePyramid> g_pyramids(2);

}  // namespace

Pool<FeaturePyramid>& PyramidPool() { return g_pyramids; }

void BuildPyramidInto(const Image& image, const PyramidOptions& options, FeaturePyramid* out) {
  FeaturePyramid& pyramid = *out;
  // The levels' storage is reused: every value is rewritten below.
  pyramid.interval = options.interval;
  pyramid.pad_x = options.pad_x;
  pyramid.pad_y = options.pad_y;
  pyramid.image_width = image.width;
  pyramid.image_height = image.height;
  const int interval = std::max(1, options.interval);
  const double sc = std::pow(2.0, 1.0 / interval);
  const int min_side = std::min(image.width, image.height);
  const int sbin = options.sbin;
  if (min_side < options.min_cells * sbin) {
    pyramid.levels.clear();
    return;
  }
  const int max_scale =
      1 + static_cast<int>(std::floor(std::log(static_cast<double>(min_side) /
                                               (options.min_cells * sbin)) /
                                      std::log(sc)));
  // Leading octaves: sbin / 4 (extra_octave) at levels [0, quarter), then
  // sbin / 2 (part_octave) at [quarter, extra).
  const int quarter = options.part_octave && options.extra_octave ? interval : 0;
  const int extra = (options.part_octave ? interval : 0) + quarter;
  const int n = max_scale + extra;
  pyramid.levels.resize(static_cast<size_t>(n));
  // Scale i: the image scaled by 2^(-i / interval); as OpenCV's and
  // voc-release's pyramids, the first octave (i < interval) is resized from
  // the image bilinearly and each later one halves the scale an octave
  // finer (bilinear at a factor of two: 2x2 averages), sizes rounded half to
  // even (cvRound). Its gradients are computed once, and from them level
  // i + extra at sbin and, for i < interval, the part octave's level
  // i + quarter at sbin / 2 and the extra octave's level i at sbin / 4.
  // One job per chain of scales i, i + interval, ...; finest chains first.
  std::unique_ptr<PyramidScratch> scratch = g_scratch.Acquire();
  if (scratch->resized.size() < static_cast<size_t>(max_scale)) {
    scratch->resized.resize(static_cast<size_t>(max_scale));
    scratch->hists.resize(static_cast<size_t>(max_scale));
  }
  const int chains = std::min(interval, max_scale);
  Status ignored = ParallelFor(static_cast<size_t>(chains),
                               ResolveThreads(options.threads, static_cast<size_t>(chains)),
                               [&](size_t c, int) {
    for (int i = static_cast<int>(c); i < max_scale; i += interval) {
      const size_t j = static_cast<size_t>(i);
      const double scale = std::pow(sc, -i);
      cv::Mat& resized = scratch->resized[j];  // reused when the size matches
      const float* data = image.data.data();
      int w = image.width, h = image.height;
      if (i != 0) {
        const cv::Mat src =
            i < interval ? internal::AsMat(image) : scratch->resized[j - static_cast<size_t>(interval)];
        const double f = i < interval ? scale : 0.5;
        w = std::max(1, static_cast<int>(std::lrint(src.cols * f)));
        h = std::max(1, static_cast<int>(std::lrint(src.rows * f)));
        cv::resize(src, resized, cv::Size(w, h), 0, 0, cv::INTER_LINEAR);
        if (!resized.isContinuous()) resized = resized.clone();
        data = resized.ptr<float>(0);
      } else if (interval < max_scale) {
        resized = internal::AsMat(image);  // the next octave halves it (no copy)
      }
      const int half = std::max(2, sbin / 2), fourth = std::max(1, sbin / 4);
      const int sbins[3] = {sbin, half, fourth};
      const int count = i < extra - quarter ? (quarter > 0 ? 3 : 2) : 1;
      PyramidLevel& level = pyramid.levels[static_cast<size_t>(i + extra)];
      PyramidLevel& part = pyramid.levels[static_cast<size_t>(std::min(i + quarter, n - 1))];
      PyramidLevel& fine = pyramid.levels[static_cast<size_t>(i)];
      FeatureMap* maps[3] = {&level.features, &part.features, &fine.features};
      ComputeHogs(data, w, h, image.channels, sbins, count, options.pad_x, options.pad_y,
                  scratch->hists[j].data(), maps);
      level.cell_pixels = sbin / scale;
      if (count >= 2) part.cell_pixels = half / scale;
      if (count == 3) fine.cell_pixels = fourth / scale;
    }
    return Status::Ok();
  });
  (void)ignored;
  if (!scratch->resized.empty()) scratch->resized[0].release();  // a header on the image
  g_scratch.Release(std::move(scratch));
}

}  // namespace internal

Grid FilterResponse(const FeatureMap& map, const FeatureMap& filter) {
  Grid out;
  internal::Correlate(internal::ToPlanar(map), filter, &out);
  return out;
}

}  // namespace percept::recognition2d
