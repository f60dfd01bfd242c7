// Generalized distance transforms against brute force (exact equality) and
// the binary Euclidean transform against OpenCV's precise distanceTransform.
#include "percept/recognition2d/distance_transform.h"

#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

namespace percept::recognition2d {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// min_q f(q) + a (p - q)^2 + b (p - q), evaluated as the transform evaluates
// its output (double arithmetic, then float).
float BruteForce1D(const std::vector<float>& f, int p, QuadraticCost c, int* arg) {
  double best = std::numeric_limits<double>::infinity();
  *arg = -1;
  for (int q = 0; q < static_cast<int>(f.size()); ++q) {
    if (!(f[q] < kInf)) continue;
    const double t = p - q;
    const double v = static_cast<double>(f[q]) + c.a * t * t + c.b * t;
    if (v < best) {
      best = v;
      *arg = q;
    }
  }
  return static_cast<float>(best);
}

TEST(DistanceTransform1D, EqualsBruteForceOnRandomFunctionsAndWeights) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> val(-50.f, 50.f);
  std::uniform_real_distribution<double> wa(0.01, 5.0), wb(-3.0, 3.0);
  EnvelopeWork work;
  for (int trial = 0; trial < 500; ++trial) {
    const int n = 1 + trial % 61;
    std::vector<float> f(n);
    for (float& v : f) v = val(rng);
    // Some forbidden locations.
    for (int i = 0; i < n; ++i) if (rng() % 7 == 0) f[i] = kInf;
    const QuadraticCost c{wa(rng), trial % 3 == 0 ? 0.0 : wb(rng)};
    std::vector<float> d(n);
    std::vector<int> arg(n);
    DistanceTransform1D(f.data(), n, 1, c, d.data(), 1, arg.data(), 1, &work);
    for (int p = 0; p < n; ++p) {
      int barg;
      const float b = BruteForce1D(f, p, c, &barg);
      ASSERT_EQ(d[p], b) << "trial " << trial << " p " << p;
      if (barg < 0) {
        EXPECT_EQ(arg[p], -1);
      } else {
        // The minimiser attains the minimum (ties may pick another q).
        const double t = p - arg[p];
        EXPECT_EQ(static_cast<float>(f[arg[p]] + c.a * t * t + c.b * t), b);
      }
    }
  }
}

TEST(DistanceTransform1D, AllForbiddenGivesInfinityAndNoMinimiser) {
  std::vector<float> f(5, kInf), d(5);
  std::vector<int> arg(5, 7);
  EnvelopeWork work;
  DistanceTransform1D(f.data(), 5, 1, QuadraticCost{}, d.data(), 1, arg.data(), 1, &work);
  for (int p = 0; p < 5; ++p) {
    EXPECT_EQ(d[p], kInf);
    EXPECT_EQ(arg[p], -1);
  }
}

TEST(DistanceTransform2D, EqualsBruteForceWithMinimisers) {
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> val(0.f, 20.f);
  std::uniform_real_distribution<double> wa(0.05, 3.0), wb(-2.0, 2.0);
  for (int trial = 0; trial < 40; ++trial) {
    const int h = 1 + trial % 13, w = 1 + (trial * 7) % 17;
    Grid f(h, w);
    for (int i = 0; i < f.size(); ++i) f.data()[i] = rng() % 9 == 0 ? kInf : val(rng);
    const QuadraticCost cx{wa(rng), wb(rng)}, cy{wa(rng), wb(rng)};
    const DistanceTransformResult r = DistanceTransform2D(f, cx, cy);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        // Brute force over all (qx, qy), separably as the transform sums it:
        // columns first, then rows.
        double best = std::numeric_limits<double>::infinity();
        for (int qx = 0; qx < w; ++qx) {
          double col = std::numeric_limits<double>::infinity();
          for (int qy = 0; qy < h; ++qy) {
            if (!(f(qy, qx) < kInf)) continue;
            const double ty = y - qy;
            col = std::min(col, static_cast<double>(static_cast<float>(
                                    f(qy, qx) + cy.a * ty * ty + cy.b * ty)));
          }
          const double tx = x - qx;
          best = std::min(best, static_cast<double>(static_cast<float>(col + cx.a * tx * tx + cx.b * tx)));
        }
        ASSERT_EQ(r.value(y, x), static_cast<float>(best)) << trial << " " << x << "," << y;
        if (best < kInf) {
          const int qx = r.arg_x(y, x), qy = r.arg_y(y, x);
          ASSERT_GE(qx, 0);
          ASSERT_GE(qy, 0);
          const double tx = x - qx, ty = y - qy;
          const double v = f(qy, qx) + cx.a * tx * tx + cx.b * tx + cy.a * ty * ty + cy.b * ty;
          EXPECT_NEAR(v, best, 1e-4 * (1.0 + std::abs(best)));
        }
      }
    }
  }
}

Mask RandomPoints(int h, int w, double density, std::mt19937* rng) {
  Mask m = Mask::Zero(h, w);
  std::uniform_real_distribution<double> u(0, 1);
  for (int i = 0; i < m.size(); ++i) m.data()[i] = u(*rng) < density ? 1 : 0;
  return m;
}

TEST(BinaryDistanceTransform, SquaredEuclideanEqualsBruteForce) {
  std::mt19937 rng(3);
  for (int trial = 0; trial < 20; ++trial) {
    const int h = 3 + trial * 3, w = 70 + trial * 5;  // crosses the 64-column block
    const Mask m = RandomPoints(h, w, trial % 4 == 0 ? 0.002 : 0.03, &rng);
    const Grid d = SquaredEuclideanDistanceTransform(m, trial % 2 ? 2 : 1);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        float best = kInf;
        for (int qy = 0; qy < h; ++qy)
          for (int qx = 0; qx < w; ++qx)
            if (m(qy, qx)) best = std::min(best, static_cast<float>((x - qx) * (x - qx) + (y - qy) * (y - qy)));
        ASSERT_EQ(d(y, x), best) << trial << " " << x << "," << y;
      }
    }
  }
}

TEST(BinaryDistanceTransform, EuclideanMatchesOpenCvPrecise) {
  std::mt19937 rng(4);
  const Mask m = RandomPoints(240, 320, 0.001, &rng);
  const Grid d = EuclideanDistanceTransform(m, 2);
  // OpenCV measures the distance to the nearest zero pixel.
  cv::Mat src(240, 320, CV_8U);
  for (int y = 0; y < 240; ++y)
    for (int x = 0; x < 320; ++x) src.at<uint8_t>(y, x) = m(y, x) ? 0 : 255;
  cv::Mat ref;
  cv::distanceTransform(src, ref, cv::DIST_L2, cv::DIST_MASK_PRECISE, CV_32F);
  double max_diff = 0;
  for (int y = 0; y < 240; ++y)
    for (int x = 0; x < 320; ++x)
      max_diff = std::max(max_diff, static_cast<double>(std::abs(d(y, x) - ref.at<float>(y, x))));
  EXPECT_LT(max_diff, 1e-3);
}

TEST(BinaryDistanceTransform, L1EqualsBruteForce) {
  std::mt19937 rng(5);
  const Mask m = RandomPoints(23, 31, 0.02, &rng);
  const Grid d = L1DistanceTransform(m);
  for (int y = 0; y < 23; ++y) {
    for (int x = 0; x < 31; ++x) {
      float best = kInf;
      for (int qy = 0; qy < 23; ++qy)
        for (int qx = 0; qx < 31; ++qx)
          if (m(qy, qx)) best = std::min(best, static_cast<float>(std::abs(x - qx) + std::abs(y - qy)));
      ASSERT_EQ(d(y, x), best);
    }
  }
}

TEST(BinaryDistanceTransform, EmptyMaskIsInfinite) {
  const Grid d = SquaredEuclideanDistanceTransform(Mask::Zero(4, 5));
  EXPECT_TRUE((d == kInf).all());
  EXPECT_TRUE((L1DistanceTransform(Mask::Zero(4, 5)) == kInf).all());
}

// The 2D transform is exactly the separable composition of the 1D transform
// (columns, then rows), bit for bit, including +infinity regions.
TEST(DistanceTransform2D, EqualsSeparable1DBitForBit) {
  std::mt19937 rng(21);
  std::uniform_real_distribution<float> u(0.f, 50.f);
  const int sizes[][2] = {{1, 1}, {1, 9}, {9, 1}, {17, 33}, {40, 23}, {64, 70}};
  for (const auto& sz : sizes) {
    const int h = sz[0], w = sz[1];
    Grid f(h, w);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) f(y, x) = (rng() % 5 == 0 || x == 3) ? kInf : u(rng);
    const QuadraticCost cx{0.3, 0.1}, cy{0.05, -0.2};
    Grid tmp(h, w), ref(h, w);
    IndexGrid col_arg(h, w), ref_ax(h, w), ref_ay(h, w);
    EnvelopeWork work;
    for (int x = 0; x < w; ++x)
      DistanceTransform1D(f.data() + x, h, w, cy, tmp.data() + x, w, col_arg.data() + x, w, &work);
    for (int y = 0; y < h; ++y)
      DistanceTransform1D(tmp.data() + y * w, w, 1, cx, ref.data() + y * w, 1,
                          ref_ax.data() + y * w, 1, &work);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) ref_ay(y, x) = ref_ax(y, x) < 0 ? -1 : col_arg(y, ref_ax(y, x));
    const DistanceTransformResult r = DistanceTransform2D(f, cx, cy);
    Grid values;
    DistanceTransform2D(f, cx, cy, &values);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        ASSERT_EQ(r.value(y, x), ref(y, x)) << h << "x" << w << " " << x << "," << y;
        ASSERT_EQ(values(y, x), ref(y, x)) << h << "x" << w << " " << x << "," << y;
        ASSERT_EQ(r.arg_x(y, x), ref_ax(y, x)) << h << "x" << w << " " << x << "," << y;
        ASSERT_EQ(r.arg_y(y, x), ref_ay(y, x)) << h << "x" << w << " " << x << "," << y;
      }
    }
  }
}

TEST(BinaryDistanceTransform, ThinShapesAndManyThreads) {
  std::mt19937 rng(22);
  const int sizes[][2] = {{1, 1}, {1, 50}, {50, 1}, {2, 130}, {130, 3}, {31, 200}};
  for (const auto& sz : sizes) {
    const int h = sz[0], w = sz[1];
    for (int variant = 0; variant < 3; ++variant) {
      Mask m = Mask::Zero(h, w);
      if (variant == 0) m(h / 2, w / 2) = 1;
      if (variant == 1) m(h - 1, 0) = 1;
      if (variant == 2)
        for (int y = 0; y < h; ++y)
          for (int x = 0; x < w; ++x) m(y, x) = rng() % 17 == 0;
      const Grid d = SquaredEuclideanDistanceTransform(m, 3);
      const Grid e = EuclideanDistanceTransform(m, 3);
      for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
          float best = kInf;
          for (int qy = 0; qy < h; ++qy)
            for (int qx = 0; qx < w; ++qx)
              if (m(qy, qx)) best = std::min(best, static_cast<float>((x - qx) * (x - qx) + (y - qy) * (y - qy)));
          ASSERT_EQ(d(y, x), best) << h << "x" << w << " " << variant << " " << x << "," << y;
          ASSERT_EQ(e(y, x), std::sqrt(best)) << h << "x" << w << " " << variant;
        }
      }
    }
  }
}

TEST(BinaryDistanceTransform, VeryWideMaskUsesWideIntegers) {
  const int h = 2, w = 30010;  // h + w beyond the 32-bit integer path
  Mask m = Mask::Zero(h, w);
  const int px[] = {5, 17000, 30009};
  const int py[] = {1, 0, 1};
  for (int i = 0; i < 3; ++i) m(py[i], px[i]) = 1;
  const Grid d = SquaredEuclideanDistanceTransform(m, 2);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      double best = std::numeric_limits<double>::infinity();
      for (int i = 0; i < 3; ++i)
        best = std::min(best, static_cast<double>(x - px[i]) * (x - px[i]) + (y - py[i]) * (y - py[i]));
      ASSERT_EQ(d(y, x), static_cast<float>(best)) << x << "," << y;
    }
  }
}

TEST(Chamfer, FindsTheTemplateWhereItWasDrawn) {
  // A square outline drawn at (37, 21) in an image of clutter.
  std::mt19937 rng(6);
  Mask edges = RandomPoints(80, 100, 0.01, &rng);
  TemplatePoints square;
  for (int i = 0; i < 15; ++i) {
    square.push_back({i, 0});
    square.push_back({i, 14});
    square.push_back({0, i});
    square.push_back({14, i});
  }
  for (const Eigen::Vector2i& p : square) edges(21 + p.y(), 37 + p.x()) = 1;
  const Grid dt = EuclideanDistanceTransform(edges);
  const Grid map = ChamferMap(dt, square);
  Eigen::Index by, bx;
  map.minCoeff(&by, &bx);
  EXPECT_EQ(bx, 37);
  EXPECT_EQ(by, 21);
  EXPECT_EQ(ChamferScore(dt, square, {37, 21}), 0.0);
  // One pixel off: every point is within 1 px, some exactly 1 px away.
  const double off = ChamferScore(dt, square, {38, 21});
  EXPECT_GT(off, 0.0);
  EXPECT_LE(off, 1.0);
  // A template point outside the image scores +infinity.
  EXPECT_EQ(ChamferScore(dt, square, {90, 70}), std::numeric_limits<double>::infinity());
}

TEST(PartialHausdorff, IsTheRankedDistance) {
  // A template of 10 points; 3 of them land 5 px from any edge, 7 on edges.
  Mask edges = Mask::Zero(50, 50);
  TemplatePoints t;
  for (int i = 0; i < 7; ++i) {
    t.push_back({10 + i, 10});
    edges(10, 10 + i) = 1;
  }
  for (int i = 0; i < 3; ++i) t.push_back({10 + 2 * i, 15});  // 5 px below the edge row
  const Grid dt = EuclideanDistanceTransform(edges);
  const Eigen::Vector2i o(0, 0);
  EXPECT_EQ(PartialHausdorff(dt, t, o, 0.7), 0.0);          // 7th smallest
  EXPECT_EQ(PartialHausdorff(dt, t, o, 0.8), 5.0);          // 8th
  EXPECT_EQ(PartialHausdorff(dt, t, o, 1.0), 5.0);          // directed Hausdorff
  EXPECT_EQ(PartialHausdorff(dt, t, {45, 0}, 1.0),          // points leave the grid
            std::numeric_limits<double>::infinity());
}

}  // namespace
}  // namespace percept::recognition2d
