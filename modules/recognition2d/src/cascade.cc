#include "cascade.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>

#include "percept/core/parallel.h"
#include "pool.h"

namespace percept::recognition2d::internal {
namespace {

constexpr double kNegInf = -std::numeric_limits<double>::infinity();

// sum_i a[i] * b[i], inlined into callers cloned for AVX2 + FMA.
__attribute__((always_inline)) inline float Dot(const float* __restrict a,
                                                const float* __restrict b,
                                                int n) {
  // Eight partial sums so the loop vectorises without -ffast-math.
  float s[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  int i = 0;
  for (; i + 8 <= n; i += 8) {
    for (int k = 0; k < 8; ++k) s[k] += a[i + k] * b[i + k];
  }
  float t = 0.f;
  for (; i < n; ++i) t += a[i] * b[i];
  return ((s[0] + s[4]) + (s[1] + s[5])) + ((s[2] + s[6]) + (s[3] + s[7])) + t;
}

// Response of a filter of fw x fh cells at top-left (x, y) of an interleaved
// map `w` cells wide with `dims` values per cell: one dot product per row.
__attribute__((always_inline)) inline float Response(const float* map,
                                                     int map_w, int dims,
                                                     const float* filter,
                                                     int fw, int fh, int x,
                                                     int y) {
  const int row = fw * dims;
  float s = 0.f;
  for (int r = 0; r < fh; ++r) {
    s += Dot(map + (static_cast<size_t>(y + r) * map_w + x) * dims,
             filter + static_cast<size_t>(r) * row, row);
  }
  return s;
}

// Lazily evaluated responses of one filter over one level: v[i] is valid
// when stamp[i] == gen, so a reset costs nothing but a generation.
struct ResponseCache {
  int width = 0;  // positions (map width - filter width + 1)
  int height = 0;
  std::vector<float> v;
  std::vector<uint32_t> stamp;
  uint32_t gen = 0;
  void Reset(int w, int h) {
    width = std::max(0, w);
    height = std::max(0, h);
    const size_t n = static_cast<size_t>(width) * height;
    if (v.size() < n) {
      v.resize(n);
      stamp.assign(n, 0);
      gen = 0;
    }
    if (++gen == 0) {
      std::fill(stamp.begin(), stamp.end(), 0u);
      gen = 1;
    }
  }
};

// Buffers kept between calls (the PCA pyramid, the response caches per
// worker), so repeated detections do not page in fresh memory.
struct Scratch {
  std::vector<PcaLevel> pca;
  std::vector<std::vector<ResponseCache>> caches;  // per worker
};

Pool<Scratch> g_scratch(4);

// What a part needs during the stage loop.
struct PartState {
  int level = 0;
  const float* map = nullptr;      // full features of the part's level
  const float* pca_map = nullptr;  // PCA features of the part's level
  int map_w = 0;
  const float* filter = nullptr;
  const float* pca_filter = nullptr;
  int fw = 0, fh = 0;
  std::vector<double> def_x, def_y;  // -deformation for t = -W .. W
  ResponseCache* full = nullptr;     // per worker, reused across jobs
  ResponseCache* pca = nullptr;
};

struct PartResult {
  double score = kNegInf;
  int x = -1, y = -1;
};

// max over the window around the anchored position (X, Y) of response +
// deformation score; placements with deformation score below def_threshold
// are not evaluated (unless already cached). First maximum in y-then-x order.
// Cloned for AVX2 + FMA, chosen when the program loads.
__attribute__((target_clones("avx2,fma", "default"))) PartResult ScorePart(
    PartState* p, bool use_pca, int X, int Y, int window, double def_threshold,
    int dims) {
  ResponseCache& cache = use_pca ? *p->pca : *p->full;
  const int xs = std::max(X - window, 0),
            xe = std::min(X + window, cache.width - 1);
  const int ys = std::max(Y - window, 0),
            ye = std::min(Y + window, cache.height - 1);
  PartResult best;
  for (int y = ys; y <= ye; ++y) {
    const double dy = p->def_y[static_cast<size_t>(Y - y + window)];
    float* row = cache.v.data() + static_cast<size_t>(y) * cache.width;
    uint32_t* stamp = cache.stamp.data() + static_cast<size_t>(y) * cache.width;
    for (int x = xs; x <= xe; ++x) {
      const double def = dy + p->def_x[static_cast<size_t>(X - x + window)];
      float r;
      if (stamp[x] == cache.gen) {
        r = row[x];
      } else {
        if (def < def_threshold) continue;
        r = use_pca ? Response(p->pca_map, p->map_w, dims, p->pca_filter, p->fw,
                               p->fh, x, y)
                    : Response(p->map, p->map_w, kHogDims, p->filter, p->fw,
                               p->fh, x, y);
        row[x] = r;
        stamp[x] = cache.gen;
      }
      const double v = r + def;
      if (v > best.score) {
        best.score = v;
        best.x = x;
        best.y = y;
      }
    }
  }
  return best;
}

__attribute__((target_clones("avx2,fma", "default"))) float RootResponse(
    const FeatureMap& map, const FeatureMap& filter, int x, int y) {
  return Response(map.data.data(), map.width, kHogDims, filter.data.data(),
                  filter.width, filter.height, x, y);
}


// The cascade for one component with its root at `level`.
void CascadeLevel(const PartModel& model, int ci, const FeaturePyramid& pyramid,
                  const std::vector<PcaLevel>& pca, int level,
                  const DetectOptions& options, double threshold,
                  std::vector<ResponseCache>* caches,
                  std::vector<Detection>* out) {
  const Component& comp = model.components[static_cast<size_t>(ci)];
  const ComponentCascade& cc = comp.cascade;
  const int np = static_cast<int>(comp.parts.size());
  const int dims = model.pca_dims;
  const int window = std::max(0, options.cascade_window);
  const FeatureMap& root_map =
      pyramid.levels[static_cast<size_t>(level)].features;
  if (root_map.width < comp.root.width || root_map.height < comp.root.height)
    return;
  std::vector<PartState> parts(static_cast<size_t>(np));
  if (caches->size() < 2 * static_cast<size_t>(np))
    caches->resize(2 * static_cast<size_t>(np));
  for (int i = 0; i < np; ++i) {
    const Part& part = comp.parts[static_cast<size_t>(i)];
    PartState& s = parts[static_cast<size_t>(i)];
    s.level = level - part.level_offset;
    if (s.level < 0) return;
    const FeatureMap& m = pyramid.levels[static_cast<size_t>(s.level)].features;
    const PcaLevel& pl = pca[static_cast<size_t>(s.level)];
    if (pl.width != m.width || pl.height != m.height ||
        m.width < part.filter.width || m.height < part.filter.height)
      return;
    s.map = m.data.data();
    s.pca_map = pl.cells.data();
    s.map_w = m.width;
    s.filter = part.filter.data.data();
    s.pca_filter = cc.parts[static_cast<size_t>(i)].data.data();
    s.fw = part.filter.width;
    s.fh = part.filter.height;
    s.def_x.resize(static_cast<size_t>(2 * window + 1));
    s.def_y.resize(static_cast<size_t>(2 * window + 1));
    const std::array<double, 4>& d = part.deformation;
    for (int t = -window; t <= window; ++t) {
      s.def_x[static_cast<size_t>(t + window)] = -(d[0] * t * t + d[1] * t);
      s.def_y[static_cast<size_t>(t + window)] = -(d[2] * t * t + d[3] * t);
    }
    s.full = &(*caches)[2 * static_cast<size_t>(i)];
    s.pca = &(*caches)[2 * static_cast<size_t>(i) + 1];
    s.full->Reset(m.width - s.fw + 1, m.height - s.fh + 1);
    s.pca->Reset(m.width - s.fw + 1, m.height - s.fh + 1);
  }
  Grid root_pca;
  Correlate(pca[static_cast<size_t>(level)].planar, cc.root.data.data(),
            cc.root.width, cc.root.height, &root_pca);
  if (root_pca.size() == 0) return;
  const int octave = level / std::max(1, pyramid.interval);
  const double bias =
      comp.bias + (octave < static_cast<int>(comp.octave_bias.size())
                       ? comp.octave_bias[static_cast<size_t>(octave)]
                       : 0.0);
  const int stages = 2 * np + 2;
  std::vector<double> thr(static_cast<size_t>(2 * stages), kNegInf);
  if (options.cascade_prune) {
    for (size_t k = 0; k < thr.size() && k < cc.thresholds.size(); ++k)
      thr[k] = cc.thresholds[k];
  }
  std::vector<double> pca_score(static_cast<size_t>(np + 1));
  std::vector<PartResult> placed(static_cast<size_t>(np));
  std::vector<Eigen::Vector2i> anchors(static_cast<size_t>(np));
  for (int ry = 0; ry < root_pca.rows(); ++ry) {
    for (int rx = 0; rx < root_pca.cols(); ++rx) {
      // As exact inference: every anchor on its part's response map.
      bool inside = true;
      for (int i = 0; i < np && inside; ++i) {
        const Part& part = comp.parts[static_cast<size_t>(i)];
        const PartState& s = parts[static_cast<size_t>(i)];
        const Eigen::Vector2i a = PartAnchor(part, rx, ry, pyramid.pad_x, pyramid.pad_y);
        inside = a.x() >= 0 && a.y() >= 0 && a.x() < s.full->width &&
                 a.y() < s.full->height;
        anchors[static_cast<size_t>(i)] = a;
      }
      if (!inside) continue;
      pca_score[0] = root_pca(ry, rx);
      double score = pca_score[0] + bias;
      int stage = 1;
      for (; stage < stages; ++stage) {
        if (score < thr[static_cast<size_t>(2 * stage - 1)]) break;
        const bool use_pca = stage < np + 1;
        const int p = cc.order[static_cast<size_t>(stage)];
        if (p < 0) {
          if (!use_pca) {
            score += RootResponse(root_map, comp.root, rx, ry) - pca_score[0];
          }
          continue;
        }
        PartState& s = parts[static_cast<size_t>(p)];
        const double def_thr = thr[static_cast<size_t>(2 * stage)] - score;
        const Eigen::Vector2i& a = anchors[static_cast<size_t>(p)];
        const PartResult r =
            ScorePart(&s, use_pca, a.x(), a.y(), window, def_thr, dims);
        if (use_pca) {
          pca_score[static_cast<size_t>(p + 1)] = r.score;
          score += r.score;
        } else {
          score += r.score - pca_score[static_cast<size_t>(p + 1)];
          placed[static_cast<size_t>(p)] = r;
        }
        // -inf - -inf: the hypothesis is lost.
        if (std::isnan(score)) score = kNegInf;
      }
      if (stage < stages || !(score > threshold)) continue;
      Detection det;
      det.score = score;
      det.component = ci;
      det.level = level;
      det.box =
          PyramidCellBox(pyramid, level, rx, ry, comp.root.width, comp.root.height);
      det.parts.resize(static_cast<size_t>(np));
      for (int i = 0; i < np; ++i) {
        const PartResult& r = placed[static_cast<size_t>(i)];
        const PartState& s = parts[static_cast<size_t>(i)];
        det.parts[static_cast<size_t>(i)].score = r.score;
        det.parts[static_cast<size_t>(i)].box =
            PyramidCellBox(pyramid, s.level, r.x, r.y, s.fw, s.fh);
      }
      out->push_back(std::move(det));
    }
  }
}

}  // namespace

namespace {

typedef float Float8 __attribute__((vector_size(32)));

// Projects n cells of kHogDims features onto dims <= 8 columns: coeff8 holds
// kHogDims rows of 8 (zero-padded) columns. Cloned for AVX2 + FMA.
__attribute__((target_clones("avx2,fma", "default"))) void ProjectCells8(
    const float* __restrict f, size_t n, const Float8* __restrict coeff8,
    int dims, float* __restrict out) {
  for (size_t i = 0; i < n; ++i, f += kHogDims, out += dims) {
    Float8 acc = {0, 0, 0, 0, 0, 0, 0, 0};
    for (int r = 0; r < kHogDims; ++r) acc += f[r] * coeff8[r];
    for (int c = 0; c < dims; ++c) out[c] = acc[c];
  }
}

}  // namespace

void ProjectFeatures(const FeatureMap& map, const std::vector<float>& coeff,
                     int dims, bool interleaved, bool planar, PcaLevel* out) {
  out->width = map.width;
  out->height = map.height;
  out->dims = dims;
  const size_t n = static_cast<size_t>(map.width) * map.height;
  // Reuses the buffers' capacity (every value is written).
  std::vector<float>& cells = out->cells;
  cells.resize(n * dims);
  if (dims <= 8) {
    Float8 coeff8[kHogDims];
    for (int r = 0; r < kHogDims; ++r) {
      for (int c = 0; c < 8; ++c)
        coeff8[r][c] =
            c < dims ? coeff[static_cast<size_t>(r) * dims + c] : 0.f;
    }
    ProjectCells8(map.data.data(), n, coeff8, dims, cells.data());
  } else {
    for (size_t i = 0; i < n; ++i) {
      const float* f = map.data.data() + i * kHogDims;
      float* p = cells.data() + i * dims;
      for (int c = 0; c < dims; ++c) p[c] = 0.f;
      for (int r = 0; r < kHogDims; ++r) {
        const float* w = coeff.data() + static_cast<size_t>(r) * dims;
        for (int c = 0; c < dims; ++c) p[c] += f[r] * w[c];
      }
    }
  }
  if (planar) {
    out->planar.width = map.width;
    out->planar.height = map.height;
    out->planar.dims = dims;
    out->planar.planes.resize(n * dims);
    for (int c = 0; c < dims; ++c) {
      float* dst = out->planar.planes.data() + static_cast<size_t>(c) * n;
      for (size_t i = 0; i < n; ++i) dst[i] = cells[i * dims + c];
    }
  }
  (void)interleaved;  // kept either way: scratch
}

std::vector<Detection> DetectCascade(const PartModel& model,
                                     const FeaturePyramid& pyramid,
                                     const DetectOptions& options,
                                     double threshold) {
  const int nlevels = static_cast<int>(pyramid.levels.size());
  if (nlevels == 0 || !model.HasCascade()) return {};
  const int max_offset = model.MaxLevelOffset();
  const int first = max_offset > 0 ? pyramid.interval : 0;
  // Part levels need the interleaved projection, root levels the planar one.
  std::vector<bool> part_level(static_cast<size_t>(nlevels), false);
  for (const Component& c : model.components) {
    for (const Part& p : c.parts) {
      for (int l = first; l < nlevels; ++l) {
        if (l - p.level_offset >= 0)
          part_level[static_cast<size_t>(l - p.level_offset)] = true;
      }
    }
  }
  std::unique_ptr<Scratch> scratch = g_scratch.Acquire();
  std::vector<PcaLevel>& pca = scratch->pca;
  if (pca.size() < static_cast<size_t>(nlevels))
    pca.resize(static_cast<size_t>(nlevels));
  for (PcaLevel& l : pca) l.width = l.height = 0;
  Status ignored = ParallelFor(
      static_cast<size_t>(nlevels),
      ResolveThreads(options.threads, static_cast<size_t>(nlevels)),
      [&](size_t l, int) {
        const bool root = static_cast<int>(l) >= first;
        if (root || part_level[l]) {
          ProjectFeatures(pyramid.levels[l].features, model.pca_coeff,
                          model.pca_dims, part_level[l], root, &pca[l]);
        }
        return Status::Ok();
      });
  struct Job {
    int comp;
    int level;
  };
  // Finest (largest) levels first: better balance over the workers.
  std::vector<Job> jobs;
  for (int l = first; l < nlevels; ++l) {
    for (int c = 0; c < static_cast<int>(model.components.size()); ++c)
      jobs.push_back({c, l});
  }
  std::vector<std::vector<Detection>> found(jobs.size());
  const int threads = ResolveThreads(options.threads, jobs.size());
  // Response caches per worker: the first (largest) job sizes them.
  std::vector<std::vector<ResponseCache>>& caches = scratch->caches;
  if (caches.size() < static_cast<size_t>(threads))
    caches.resize(static_cast<size_t>(threads));
  ignored = ParallelFor(jobs.size(), threads, [&](size_t j, int worker) {
    CascadeLevel(model, jobs[j].comp, pyramid, pca, jobs[j].level, options,
                 threshold, &caches[static_cast<size_t>(worker)], &found[j]);
    return Status::Ok();
  });
  (void)ignored;
  g_scratch.Release(std::move(scratch));
  std::vector<Detection> all;
  for (std::vector<Detection>& f : found) {
    for (Detection& d : f) all.push_back(std::move(d));
  }
  return all;
}

}  // namespace percept::recognition2d::internal
