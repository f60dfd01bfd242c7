#include "percept/recognition2d/distance_transform.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <thread>
#include <vector>

#include "percept/core/parallel.h"

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace percept::recognition2d {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr double kInfD = std::numeric_limits<double>::infinity();

// Asks for transparent huge pages on a large output buffer: far fewer page
// faults on its first write. Only a hint; a no-op where unsupported.
inline void AdviseHugePages(void* data, size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  constexpr size_t kHuge = size_t{2} << 20;
  if (bytes < 2 * kHuge) return;
  const uintptr_t begin = (reinterpret_cast<uintptr_t>(data) + kHuge - 1) & ~(kHuge - 1);
  const uintptr_t end = (reinterpret_cast<uintptr_t>(data) + bytes) & ~(kHuge - 1);
  if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
#else
  (void)data;
  (void)bytes;
#endif
}

}  // namespace

void DistanceTransform1D(const float* f, int n, int f_stride, QuadraticCost cost,
                         float* d, int d_stride, int* arg, int arg_stride,
                         EnvelopeWork* work) {
  if (n <= 0) return;
  std::vector<int>& v = work->v;
  std::vector<double>& z = work->z;
  if (static_cast<int>(v.size()) < n) v.resize(n);
  if (static_cast<int>(z.size()) < n + 1) z.resize(n + 1);
  const double a = cost.a;
  const double b = cost.b;
  // h(q) = f(q) + a q^2 - b q: the q-dependent part of each parabola, so that
  // two parabolas q < r meet at s = (h(r) - h(q)) / (2 a (r - q)).
  auto h = [&](int q) {
    return static_cast<double>(f[q * f_stride]) + a * q * q - b * q;
  };
  int k = -1;
  for (int q = 0; q < n; ++q) {
    if (!(f[q * f_stride] < kInf)) continue;  // +inf never lies on the envelope
    const double hq = h(q);
    double s = -kInfD;
    while (k >= 0) {
      const int r = v[k];
      s = (hq - h(r)) / (2.0 * a * (q - r));
      if (s > z[k]) break;
      --k;
    }
    ++k;
    v[k] = q;
    z[k] = k == 0 ? -kInfD : s;
    z[k + 1] = kInfD;
  }
  if (k < 0) {
    for (int p = 0; p < n; ++p) {
      d[p * d_stride] = kInf;
      if (arg) arg[p * arg_stride] = -1;
    }
    return;
  }
  int j = 0;
  for (int p = 0; p < n; ++p) {
    while (z[j + 1] < p) ++j;
    const int q = v[j];
    const double t = p - q;
    d[p * d_stride] = static_cast<float>(f[q * f_stride] + a * t * t + b * t);
    if (arg) arg[p * arg_stride] = q;
  }
}

namespace {

// Contiguous 1D transform with exactly the arithmetic of DistanceTransform1D
// (so results are bit-identical), with h(q) computed once per sample. `hq`,
// `v`, `z` and `own` must hold n, n, n + 1 and n + 1 entries.
void Transform1DContiguous(const float* f, int n, double a, double b, float* d, int* arg,
                           double* hq, int* v, double* z, int* own) {
  int k = -1;
  for (int q = 0; q < n; ++q) {
    const float fq = f[q];
    if (!(fq < kInf)) continue;  // +inf never lies on the envelope
    const double h = static_cast<double>(fq) + a * q * q - b * q;
    hq[q] = h;
    double s = -kInfD;
    while (k >= 0) {
      const int r = v[k];
      s = (h - hq[r]) / (2.0 * a * (q - r));
      if (s > z[k]) break;
      --k;
    }
    ++k;
    v[k] = q;
    z[k] = k == 0 ? -kInfD : s;
  }
  if (k < 0) {
    for (int p = 0; p < n; ++p) {
      d[p] = kInf;
      if (arg) arg[p] = -1;
    }
    return;
  }
  z[k + 1] = kInfD;
  // Sample p belongs to the first parabola j with p <= z[j + 1], i.e. to the
  // run of samples after floor(z[j]) up to floor(z[j + 1]) (z increases).
  // Mark where every nonempty run starts and carry the owner forward: no
  // data-dependent branches.
  for (int p = 0; p < n; ++p) own[p] = -1;
  int prev_end = -1;
  for (int j = 0; j <= k; ++j) {
    const double lim = z[j + 1];
    const int end = !(lim < n - 1) ? n - 1 : (lim < 0 ? -1 : static_cast<int>(lim));
    own[end > prev_end ? prev_end + 1 : n] = j;
    prev_end = std::max(prev_end, end);
  }
  int cur = 0;
  for (int p = 0; p < n; ++p) {
    cur = std::max(cur, own[p]);
    const int q = v[cur];
    const double t = p - q;
    d[p] = static_cast<float>(f[q] + a * t * t + b * t);
    if (arg) arg[p] = q;
  }
}

// Shared 2D driver: columns first (into `tmp`, minimiser rows in `col_arg`),
// then rows. With arg_x / arg_y null only values are written. Columns are
// processed in blocks, transposed through small contiguous buffers so that
// memory is read and written in whole cache lines.
void Transform2D(const Grid& f, QuadraticCost cx, QuadraticCost cy, Grid* value,
                 IndexGrid* arg_x, IndexGrid* arg_y) {
  const int h = static_cast<int>(f.rows());
  const int w = static_cast<int>(f.cols());
  value->resize(h, w);
  if (arg_x) arg_x->resize(h, w);
  if (arg_y) arg_y->resize(h, w);
  if (h == 0 || w == 0) return;
  AdviseHugePages(value->data(), sizeof(float) * value->size());
  if (arg_x) AdviseHugePages(arg_x->data(), sizeof(int) * arg_x->size());
  if (arg_y) AdviseHugePages(arg_y->data(), sizeof(int) * arg_y->size());
  const int n = std::max(h, w);
  std::vector<double> hq(static_cast<size_t>(n));
  std::vector<int> v(static_cast<size_t>(n));
  std::vector<double> z(static_cast<size_t>(n) + 1);
  std::vector<int> own(static_cast<size_t>(n) + 1);
  constexpr int kBlock = 16;
  std::vector<float> in_t(static_cast<size_t>(kBlock) * h);
  std::vector<float> out_t(static_cast<size_t>(kBlock) * h);
  std::vector<int> arg_t(arg_y ? static_cast<size_t>(kBlock) * h : 0);
  const float* fd = f.data();
  // The column pass writes into the outputs; the row pass then works in place
  // through row buffers.
  float* td = value->data();
  int* cad = arg_y ? arg_y->data() : nullptr;
  std::vector<float> row_in(static_cast<size_t>(w));
  std::vector<int> row_arg(arg_y ? static_cast<size_t>(w) : 0);
  for (int x0 = 0; x0 < w; x0 += kBlock) {
    const int bw = std::min(kBlock, w - x0);
    for (int y = 0; y < h; ++y) {
      const float* row = fd + static_cast<size_t>(y) * w + x0;
      for (int i = 0; i < bw; ++i) in_t[static_cast<size_t>(i) * h + y] = row[i];
    }
    for (int i = 0; i < bw; ++i) {
      Transform1DContiguous(in_t.data() + static_cast<size_t>(i) * h, h, cy.a, cy.b,
                            out_t.data() + static_cast<size_t>(i) * h,
                            cad ? arg_t.data() + static_cast<size_t>(i) * h : nullptr, hq.data(),
                            v.data(), z.data(), own.data());
    }
    for (int y = 0; y < h; ++y) {
      float* row = td + static_cast<size_t>(y) * w + x0;
      for (int i = 0; i < bw; ++i) row[i] = out_t[static_cast<size_t>(i) * h + y];
      if (cad) {
        int* arow = cad + static_cast<size_t>(y) * w + x0;
        for (int i = 0; i < bw; ++i) arow[i] = arg_t[static_cast<size_t>(i) * h + y];
      }
    }
  }
  for (int y = 0; y < h; ++y) {
    const size_t off = static_cast<size_t>(y) * w;
    std::memcpy(row_in.data(), td + off, sizeof(float) * w);
    int* ax = arg_x ? arg_x->data() + off : nullptr;
    Transform1DContiguous(row_in.data(), w, cx.a, cx.b, td + off, ax, hq.data(), v.data(),
                          z.data(), own.data());
    if (arg_y) {
      int* ay = cad + off;
      std::memcpy(row_arg.data(), ay, sizeof(int) * w);
      const int* ca = row_arg.data();
      for (int x = 0; x < w; ++x) {
        const int qx = ax[x];
        ay[x] = qx < 0 ? -1 : ca[qx];
      }
    }
  }
}

}  // namespace

DistanceTransformResult DistanceTransform2D(const Grid& f, QuadraticCost cost_x,
                                            QuadraticCost cost_y) {
  DistanceTransformResult r;
  Transform2D(f, cost_x, cost_y, &r.value, &r.arg_x, &r.arg_y);
  return r;
}

void DistanceTransform2D(const Grid& f, QuadraticCost cost_x, QuadraticCost cost_y,
                         Grid* out) {
  Transform2D(f, cost_x, cost_y, out, nullptr, nullptr);
}

namespace {

// Runs `fn(worker)` on `workers` threads (the caller is worker 0).
template <typename Fn>
void RunWorkers(int workers, const Fn& fn) {
  if (workers <= 1) {
    fn(0);
    return;
  }
  std::vector<std::thread> pool;
  pool.reserve(static_cast<size_t>(workers - 1));
  for (int i = 1; i < workers; ++i) pool.emplace_back([&fn, i] { fn(i); });
  fn(0);
  for (std::thread& t : pool) t.join();
}

// Exact squared Euclidean distance transform in integer arithmetic: vertical
// distances by a downward and an upward sweep over blocks of columns, then
// Meijster et al.'s row scan (lower envelope of the parabolas
// (x - i)^2 + g(i)^2 with integer separators). A column without points has
// g = h + w, beyond any real distance, so such columns never win while any
// point exists. T must hold (h + w)^2 + w^2 without overflow. With kSqrt the
// square roots are written.
template <typename T, bool kSqrt>
Grid ExactEdt(const Mask& points, int threads) {
  const int h = static_cast<int>(points.rows());
  const int w = static_cast<int>(points.cols());
  Grid out(h, w);
  if (h == 0 || w == 0) return out;
  AdviseHugePages(out.data(), sizeof(float) * out.size());
  static_assert(sizeof(T) >= sizeof(float), "row storage reuses the output grid");
  // The column pass stores T values in the output's rows (by memcpy); with a
  // T wider than float it needs its own buffer.
  std::unique_ptr<T[]> wide;
  const bool in_place = sizeof(T) == sizeof(float);
  if (!in_place) wide.reset(new T[static_cast<size_t>(h) * w]);
  auto row_bytes = [&](int y) -> unsigned char* {
    if (in_place) return reinterpret_cast<unsigned char*>(out.data() + static_cast<size_t>(y) * w);
    return reinterpret_cast<unsigned char*>(wide.get() + static_cast<size_t>(y) * w);
  };
  const int workers = ResolveThreads(threads, static_cast<size_t>(std::max(h, w)));
  constexpr int kBlock = 64;
  constexpr int kRowBlock = 8;
  const int col_blocks = (w + kBlock - 1) / kBlock;
  const int row_blocks = (h + kRowBlock - 1) / kRowBlock;
  const T g_inf = static_cast<T>(h) + static_cast<T>(w);  // beyond any real distance
  std::atomic<int> next_col{0};
  std::atomic<int> next_row{0};
  std::atomic<int> cols_done{0};
  std::atomic<bool> any_point{false};
  RunWorkers(workers, [&](int) {
    // Column pass.
    T prev[kBlock];
    T buf[kBlock];
    for (int bi = next_col.fetch_add(1); bi < col_blocks; bi = next_col.fetch_add(1)) {
      const int x0 = bi * kBlock;
      const int bw = std::min(kBlock, w - x0);
      for (int i = 0; i < bw; ++i) prev[i] = g_inf;
      for (int y = 0; y < h; ++y) {
        const uint8_t* m = points.data() + static_cast<size_t>(y) * w + x0;
        for (int i = 0; i < bw; ++i) {
          const T up = std::min<T>(prev[i] + 1, g_inf);
          prev[i] = m[i] ? T(0) : up;
        }
        std::memcpy(row_bytes(y) + sizeof(T) * x0, prev, sizeof(T) * bw);
      }
      bool seen = false;
      for (int i = 0; i < bw; ++i) seen |= prev[i] < g_inf;
      if (seen) any_point.store(true, std::memory_order_relaxed);
      for (int i = 0; i < bw; ++i) prev[i] = g_inf;
      for (int y = h - 1; y >= 0; --y) {
        unsigned char* dst = row_bytes(y) + sizeof(T) * x0;
        std::memcpy(buf, dst, sizeof(T) * bw);
        for (int i = 0; i < bw; ++i) {
          const T g = std::min<T>(buf[i], prev[i] + 1);
          prev[i] = g;
          buf[i] = g * g;
        }
        std::memcpy(dst, buf, sizeof(T) * bw);
      }
      cols_done.fetch_add(1, std::memory_order_release);
    }
    // Rows need every column; a worker that starts late does not hold the
    // others up (it finds the column blocks taken and joins the rows).
    while (cols_done.load(std::memory_order_acquire) < col_blocks) std::this_thread::yield();
    if (!any_point.load(std::memory_order_relaxed)) {
      for (int rb = next_row.fetch_add(1); rb < row_blocks; rb = next_row.fetch_add(1)) {
        const int y1 = std::min(h, (rb + 1) * kRowBlock);
        for (int y = rb * kRowBlock; y < y1; ++y) {
          float* o = out.data() + static_cast<size_t>(y) * w;
          std::fill(o, o + w, kInf);
        }
      }
      return;
    }
    // Row pass. g2[i] = squared vertical distance of column i.
    std::vector<T> g2(static_cast<size_t>(w));
    std::vector<int> s(static_cast<size_t>(w));
    std::vector<int> t(static_cast<size_t>(w));
    T* const G = g2.data();
    int* const S = s.data();
    int* const Tt = t.data();
    for (int rb = next_row.fetch_add(1); rb < row_blocks; rb = next_row.fetch_add(1)) {
      const int y1 = std::min(h, (rb + 1) * kRowBlock);
      for (int y = rb * kRowBlock; y < y1; ++y) {
        std::memcpy(G, row_bytes(y), sizeof(T) * w);
        int q = 0;
        S[0] = 0;
        Tt[0] = 0;
        for (int u = 1; u < w; ++u) {
          const T gu = G[u];
          while (q >= 0) {
            const int sq = S[q];
            const T dq = static_cast<T>(Tt[q] - sq);
            const T du = static_cast<T>(Tt[q] - u);
            if (dq * dq + G[sq] <= du * du + gu) break;
            --q;
          }
          if (q < 0) {
            q = 0;
            S[0] = u;
          } else {
            const int sq = S[q];
            const T num = static_cast<T>(u) * u - static_cast<T>(sq) * sq + gu - G[sq];
            const T sep = 1 + num / (2 * static_cast<T>(u - sq));
            if (sep < w) {
              ++q;
              S[q] = u;
              Tt[q] = static_cast<int>(sep);
            }
          }
        }
        float* o = out.data() + static_cast<size_t>(y) * w;
        for (int u = w - 1; u >= 0; --u) {
          const int sq = S[q];
          const T du = static_cast<T>(u - sq);
          const float val = static_cast<float>(du * du + G[sq]);
          o[u] = kSqrt ? std::sqrt(val) : val;
          if (u == Tt[q]) --q;
        }
      }
    }
  });
  return out;
}

}  // namespace

Grid SquaredEuclideanDistanceTransform(const Mask& points, int threads) {
  const int64_t span = static_cast<int64_t>(points.rows()) + points.cols();
  if (span <= 30000) return ExactEdt<int32_t, false>(points, threads);
  return ExactEdt<int64_t, false>(points, threads);
}

Grid EuclideanDistanceTransform(const Mask& points, int threads) {
  const int64_t span = static_cast<int64_t>(points.rows()) + points.cols();
  if (span <= 30000) return ExactEdt<int32_t, true>(points, threads);
  return ExactEdt<int64_t, true>(points, threads);
}

Grid L1DistanceTransform(const Mask& points) {
  const int h = static_cast<int>(points.rows());
  const int w = static_cast<int>(points.cols());
  Grid d(h, w);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      float v = points(y, x) ? 0.f : kInf;
      if (x > 0) v = std::min(v, d(y, x - 1) + 1.f);
      if (y > 0) v = std::min(v, d(y - 1, x) + 1.f);
      d(y, x) = v;
    }
  }
  for (int y = h - 1; y >= 0; --y) {
    for (int x = w - 1; x >= 0; --x) {
      float v = d(y, x);
      if (x + 1 < w) v = std::min(v, d(y, x + 1) + 1.f);
      if (y + 1 < h) v = std::min(v, d(y + 1, x) + 1.f);
      d(y, x) = v;
    }
  }
  return d;
}

namespace {

// The distance value under one template point, +inf outside the grid.
inline float ValueAt(const Grid& distance, const Eigen::Vector2i& p) {
  if (p.x() < 0 || p.y() < 0 || p.x() >= distance.cols() || p.y() >= distance.rows())
    return kInf;
  return distance(p.y(), p.x());
}

}  // namespace

double ChamferScore(const Grid& distance, const TemplatePoints& points,
                    const Eigen::Vector2i& offset) {
  if (points.empty()) return 0.0;
  double sum = 0.0;
  for (const Eigen::Vector2i& p : points) {
    const float v = ValueAt(distance, p + offset);
    if (!(v < kInf)) return kInfD;
    sum += v;
  }
  return sum / static_cast<double>(points.size());
}

Grid ChamferMap(const Grid& distance, const TemplatePoints& points) {
  Grid out(distance.rows(), distance.cols());
  for (int y = 0; y < out.rows(); ++y) {
    for (int x = 0; x < out.cols(); ++x) {
      out(y, x) = static_cast<float>(ChamferScore(distance, points, Eigen::Vector2i(x, y)));
    }
  }
  return out;
}

double PartialHausdorff(const Grid& distance, const TemplatePoints& points,
                        const Eigen::Vector2i& offset, double fraction) {
  if (points.empty()) return 0.0;
  fraction = std::clamp(fraction, 1e-12, 1.0);
  std::vector<float> values;
  values.reserve(points.size());
  for (const Eigen::Vector2i& p : points) values.push_back(ValueAt(distance, p + offset));
  const size_t k = static_cast<size_t>(
      std::max(1.0, std::ceil(fraction * static_cast<double>(values.size()) - 1e-9)));
  std::nth_element(values.begin(), values.begin() + static_cast<long>(k - 1), values.end());
  return values[k - 1];
}

}  // namespace percept::recognition2d
