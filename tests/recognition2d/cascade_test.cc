// The star cascade (DetectOptions::inference = kCascade) against exact
// inference on synthetic star models: without pruning and with a window that
// holds every placement it gives exact inference's scores and placements; with
// OpenCV's 4-cell window it gives them wherever the exact optimum lies in the
// window (and never more elsewhere); pruning only drops or lowers
// hypotheses. Cascade data round-trips through our JSON and is checked.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <map>
#include <random>
#include <tuple>

#include "percept/recognition2d/detect.h"
#include "percept/recognition2d/part_model.h"
#include "synthetic_pyramid.h"

namespace percept::recognition2d {
namespace {

using testing::RandomMap;


PcaFilter RandomPca(int w, int h, int dims, std::mt19937* rng) {
  PcaFilter f;
  f.width = w;
  f.height = h;
  f.dims = dims;
  std::normal_distribution<float> n(0.f, 1.f);
  f.data.resize(static_cast<size_t>(w) * h * dims);
  for (float& v : f.data) v = n(*rng);
  return f;
}

// Three levels: level 0 at twice the resolution of level 1 (interval 1), and
// level 2 at half of level 1's, so roots at levels 1 and 2.
FeaturePyramid SyntheticPyramid(std::mt19937* rng, int pad) {
  return testing::SyntheticPyramid(rng, pad, {{30, 26, 4}, {15, 13, 8}, {10, 9, 16}});
}

// Two components, three parts each at twice the resolution, with a cascade.
// `stiff` deformations keep most optima near the anchors.
PartModel StarModel(std::mt19937* rng, double stiffness) {
  PartModel m;
  m.name = "synthetic-star";
  m.sbin = 8;
  m.interval = 1;
  m.threshold = -std::numeric_limits<double>::infinity();
  m.pca_dims = 5;
  std::normal_distribution<float> n(0.f, 0.3f);
  m.pca_coeff.resize(static_cast<size_t>(kHogDims) * m.pca_dims);
  for (float& v : m.pca_coeff) v = n(*rng);
  for (int ci = 0; ci < 2; ++ci) {
    Component c;
    c.bias = 0.25 - ci;
    c.octave_bias = {0.0, -0.5, 0.3};
    c.root = RandomMap(3 + ci, 4, rng);
    c.cascade.root = RandomPca(c.root.width, c.root.height, m.pca_dims, rng);
    const int anchors[3][2] = {{0, 0}, {3, 1}, {1, 4}};
    for (int k = 0; k < 3; ++k) {
      Part p;
      p.filter = RandomMap(2 + (k == 1), 2 + (k == 2), rng);
      p.anchor = {anchors[k][0] + ci, anchors[k][1]};
      p.level_offset = 1;
      p.deformation = {stiffness * (0.3 + 0.1 * k), 0.1 - 0.05 * k,
                       stiffness * (0.2 + 0.1 * ci), -0.05};
      c.cascade.parts.push_back(
          RandomPca(p.filter.width, p.filter.height, m.pca_dims, rng));
      c.parts.push_back(p);
    }
    // Stage order as OpenCV's: PCA parts, then the full root, then full parts.
    c.cascade.order = {-1, 2, 0, 1, -1, 2, 0, 1};
    c.cascade.thresholds.assign(16, -std::numeric_limits<double>::infinity());
    m.components.push_back(c);
  }
  return m;
}

using Key =
    std::tuple<int, int, long, long>;  // level, component, x1, y1 (in 1/16 px)
Key KeyOf(const Detection& d) {
  return {d.level, d.component, std::lround(d.box.x1 * 16),
          std::lround(d.box.y1 * 16)};
}
std::map<Key, Detection> ByKey(const std::vector<Detection>& dets) {
  std::map<Key, Detection> m;
  for (const Detection& d : dets) m[KeyOf(d)] = d;
  return m;
}

DetectOptions AllPlacements(Inference inference) {
  DetectOptions opt;
  opt.inference = inference;
  opt.nms_overlap = 1.0;  // keep every placement
  opt.clip_to_image = false;
  return opt;
}

TEST(Cascade, ModelHasCascade) {
  std::mt19937 rng(1);
  PartModel m = StarModel(&rng, 1.0);
  ASSERT_TRUE(m.Check().ok()) << m.Check().message();
  EXPECT_TRUE(m.HasCascade());
  PartModel none = m;
  none.pca_dims = 0;
  none.pca_coeff.clear();
  for (Component& c : none.components) c.cascade = ComponentCascade{};
  EXPECT_TRUE(none.Check().ok());
  EXPECT_FALSE(none.HasCascade());
  PartModel bad = m;
  bad.components[0].cascade.order = {-1, 0, 0, 1,
                                     -1, 2, 0, 1};  // part 2 never as PCA
  EXPECT_FALSE(bad.Check().ok());
  EXPECT_FALSE(bad.HasCascade());
  PartModel bad2 = m;
  bad2.components[1].cascade.parts[0].width = 7;
  EXPECT_FALSE(bad2.Check().ok());
  PartModel tree = m;
  tree.components[0].parts[2].parent = 0;
  tree.components[0].parts[2].level_offset = 0;
  EXPECT_TRUE(tree.Check().ok());
  EXPECT_FALSE(tree.HasCascade());  // the cascade is for stars only
}

TEST(Cascade, WithoutPruningAndAWideWindowEqualsExactInference) {
  std::mt19937 rng(7);
  const int pad = 3;
  const FeaturePyramid pyr = SyntheticPyramid(&rng, pad);
  const PartModel model = StarModel(&rng, 0.2);
  DetectOptions exact_opt = AllPlacements(Inference::kExact);
  DetectOptions cascade_opt = AllPlacements(Inference::kCascade);
  cascade_opt.cascade_window = 100;
  const std::vector<Detection> exact = DetectParts(model, pyr, exact_opt);
  const std::vector<Detection> cascade = DetectParts(model, pyr, cascade_opt);
  ASSERT_GT(exact.size(), 50u);
  ASSERT_EQ(cascade.size(), exact.size());
  const std::map<Key, Detection> c = ByKey(cascade);
  for (const Detection& e : exact) {
    auto it = c.find(KeyOf(e));
    ASSERT_NE(it, c.end());
    const Detection& d = it->second;
    EXPECT_NEAR(d.score, e.score, 1e-3 * (1 + std::abs(e.score)));
    ASSERT_EQ(d.parts.size(), e.parts.size());
    for (size_t k = 0; k < e.parts.size(); ++k) {
      EXPECT_NEAR(d.parts[k].score, e.parts[k].score,
                  1e-3 * (1 + std::abs(e.parts[k].score)));
      // Ties aside, the same placement.
      EXPECT_NEAR(d.parts[k].box.x1, e.parts[k].box.x1, 1e-9) << k;
      EXPECT_NEAR(d.parts[k].box.y1, e.parts[k].box.y1, 1e-9) << k;
    }
  }
}

// With the 4-cell window: equal where every part's exact placement lies
// within 4 cells of its anchor, never above exact elsewhere.
TEST(Cascade, FourCellWindowGivesTheExactScoreWhereTheOptimumIsInside) {
  std::mt19937 rng(21);
  const int pad = 3;
  const FeaturePyramid pyr = SyntheticPyramid(&rng, pad);
  const PartModel model =
      StarModel(&rng, 0.2);  // soft: some optima fall outside
  const std::vector<Detection> exact =
      DetectParts(model, pyr, AllPlacements(Inference::kExact));
  DetectOptions copt = AllPlacements(Inference::kCascade);
  ASSERT_EQ(copt.cascade_window, 4);
  const std::map<Key, Detection> c = ByKey(DetectParts(model, pyr, copt));
  int inside = 0, outside = 0;
  for (const Detection& e : exact) {
    auto it = c.find(KeyOf(e));
    ASSERT_NE(it, c.end());
    const Component& comp = model.components[static_cast<size_t>(e.component)];
    const double root_cell =
        pyr.levels[static_cast<size_t>(e.level)].cell_pixels;
    const int rx =
        static_cast<int>(std::lround(e.box.x1 / root_cell)) + pad - 1;
    const int ry =
        static_cast<int>(std::lround(e.box.y1 / root_cell)) + pad - 1;
    bool in_window = true;
    for (size_t k = 0; k < comp.parts.size(); ++k) {
      const double part_cell = root_cell / 2;
      const int qx =
          static_cast<int>(std::lround(e.parts[k].box.x1 / part_cell)) + pad -
          1;
      const int qy =
          static_cast<int>(std::lround(e.parts[k].box.y1 / part_cell)) + pad -
          1;
      const int ax = 2 * rx - pad + 1 + comp.parts[k].anchor.x();
      const int ay = 2 * ry - pad + 1 + comp.parts[k].anchor.y();
      if (std::abs(qx - ax) > 4 || std::abs(qy - ay) > 4) in_window = false;
    }
    const double tol = 1e-3 * (1 + std::abs(e.score));
    if (in_window) {
      ++inside;
      EXPECT_NEAR(it->second.score, e.score, tol);
    } else {
      ++outside;
      EXPECT_LT(it->second.score, e.score + tol);
    }
  }
  EXPECT_GT(inside, 20);
  EXPECT_GT(outside, 0);
  std::printf("window test: %d inside, %d outside\n", inside, outside);
}

// Pruning drops hypotheses or lowers their part scores, never raises them;
// thresholds no hypothesis reaches drop them all.
TEST(Cascade, PruningOnlyDropsOrLowers) {
  std::mt19937 rng(5);
  const int pad = 3;
  const FeaturePyramid pyr = SyntheticPyramid(&rng, pad);
  PartModel model = StarModel(&rng, 1.0);
  const std::map<Key, Detection> open =
      ByKey(DetectParts(model, pyr, AllPlacements(Inference::kCascade)));
  // Thresholds at the median-ish of plausible partial scores.
  for (Component& c : model.components) {
    for (size_t k = 1; k < c.cascade.thresholds.size(); ++k)
      c.cascade.thresholds[k] = -2.0 + 0.3 * k;
  }
  const std::vector<Detection> pruned =
      DetectParts(model, pyr, AllPlacements(Inference::kCascade));
  EXPECT_LT(pruned.size(), open.size());
  for (const Detection& d : pruned) {
    auto it = open.find(KeyOf(d));
    ASSERT_NE(it, open.end());
    EXPECT_LE(d.score, it->second.score + 1e-4);
  }
  DetectOptions no_prune = AllPlacements(Inference::kCascade);
  no_prune.cascade_prune = false;
  EXPECT_EQ(DetectParts(model, pyr, no_prune).size(), open.size());
  for (Component& c : model.components) {
    for (double& t : c.cascade.thresholds) t = 1e9;
  }
  EXPECT_TRUE(
      DetectParts(model, pyr, AllPlacements(Inference::kCascade)).empty());
}

TEST(Cascade, AutoUsesTheCascadeOnlyWhenTheModelHasOne) {
  std::mt19937 rng(9);
  const FeaturePyramid pyr = SyntheticPyramid(&rng, 3);
  PartModel model = StarModel(&rng, 0.05);
  for (Component& c : model.components) {
    for (size_t k = 1; k < c.cascade.thresholds.size(); ++k)
      c.cascade.thresholds[k] = -1.0 + 0.2 * k;
  }
  auto scores = [&](const PartModel& m, Inference inf) {
    std::vector<double> s;
    for (const Detection& d : DetectParts(m, pyr, AllPlacements(inf)))
      s.push_back(d.score);
    return s;
  };
  EXPECT_EQ(scores(model, Inference::kAuto),
            scores(model, Inference::kCascade));
  EXPECT_NE(scores(model, Inference::kAuto), scores(model, Inference::kExact));
  PartModel none = model;
  none.pca_dims = 0;
  none.pca_coeff.clear();
  EXPECT_EQ(scores(none, Inference::kAuto), scores(none, Inference::kExact));
  EXPECT_EQ(scores(none, Inference::kCascade), scores(none, Inference::kExact));
  // Deterministic whatever the thread count.
  DetectOptions one = AllPlacements(Inference::kCascade), three = one;
  one.threads = 1;
  three.threads = 3;
  const std::vector<Detection> a = DetectParts(model, pyr, one),
                               b = DetectParts(model, pyr, three);
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].score, b[i].score);
    EXPECT_EQ(a[i].box.x1, b[i].box.x1);
  }
}

TEST(Cascade, RoundTripsThroughJson) {
  std::mt19937 rng(3);
  PartModel m = StarModel(&rng, 1.0);
  m.components[1].cascade.thresholds[3] = -1.25;
  const std::string path = (std::filesystem::temp_directory_path() /
                            "percept_cascade_roundtrip.json")
                               .string();
  ASSERT_TRUE(WritePartModel(m, path).ok());
  StatusOr<PartModel> r = ReadPartModel(path);
  std::filesystem::remove(path);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_TRUE(r->HasCascade());
  EXPECT_EQ(r->pca_dims, m.pca_dims);
  EXPECT_EQ(r->pca_coeff, m.pca_coeff);
  ASSERT_EQ(r->components.size(), m.components.size());
  for (size_t c = 0; c < m.components.size(); ++c) {
    const ComponentCascade& a = m.components[c].cascade;
    const ComponentCascade& b = r->components[c].cascade;
    EXPECT_EQ(b.root.data, a.root.data);
    EXPECT_EQ(b.root.width, a.root.width);
    EXPECT_EQ(b.root.dims, a.root.dims);
    ASSERT_EQ(b.parts.size(), a.parts.size());
    for (size_t k = 0; k < a.parts.size(); ++k)
      EXPECT_EQ(b.parts[k].data, a.parts[k].data);
    EXPECT_EQ(b.order, a.order);
    EXPECT_EQ(b.thresholds, a.thresholds);  // -inf written as null
  }
  // Without a cascade: still no cascade after the round trip.
  PartModel none = m;
  none.pca_dims = 0;
  none.pca_coeff.clear();
  for (Component& c : none.components) c.cascade = ComponentCascade{};
  ASSERT_TRUE(WritePartModel(none, path).ok());
  StatusOr<PartModel> r2 = ReadPartModel(path);
  std::filesystem::remove(path);
  ASSERT_TRUE(r2.ok()) << r2.status().message();
  EXPECT_FALSE(r2->HasCascade());
  EXPECT_EQ(r2->pca_dims, 0);
}

}  // namespace
}  // namespace percept::recognition2d
