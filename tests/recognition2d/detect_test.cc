// Part-model inference: the dynamic programme with distance transforms gives
// the same scores and placements as brute force over every part position;
// model files round-trip; bad model files give clear errors.
#include "percept/recognition2d/detect.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>

#include <gtest/gtest.h>

#include "percept/recognition2d/part_model.h"
#include "synthetic_pyramid.h"

namespace percept::recognition2d {
namespace {

using testing::RandomMap;


// A two-level pyramid: level 0 at twice the resolution of level 1.
FeaturePyramid SyntheticPyramid(std::mt19937* rng, int pad) {
  return testing::SyntheticPyramid(rng, pad, {{26, 22, 4}, {13, 11, 8}});
}

// A star model (parts at twice the resolution) plus a chain: part 2 hangs
// from part 1 at the same resolution.
PartModel TreeModel(std::mt19937* rng) {
  PartModel m;
  m.name = "synthetic";
  m.sbin = 8;
  m.interval = 1;
  m.threshold = -std::numeric_limits<double>::infinity();
  Component c;
  c.bias = 0.25;
  c.octave_bias = {0.0, -0.5};
  c.root = RandomMap(3, 4, rng);
  Part p0;
  p0.filter = RandomMap(2, 2, rng);
  p0.anchor = {1, 2};
  p0.level_offset = 1;
  p0.deformation = {0.3, 0.1, 0.2, -0.05};
  Part p1 = p0;
  p1.filter = RandomMap(3, 2, rng);
  p1.anchor = {3, 0};
  p1.deformation = {0.15, -0.2, 0.4, 0.0};
  Part p2;
  p2.filter = RandomMap(2, 3, rng);
  p2.parent = 1;
  p2.anchor = {0, 2};
  p2.level_offset = 0;
  p2.deformation = {0.5, 0.0, 0.25, 0.1};
  c.parts = {p0, p1, p2};
  m.components.push_back(c);
  return m;
}

double Deformation(const Part& p, int tx, int ty) {
  return p.deformation[0] * tx * tx + p.deformation[1] * tx + p.deformation[2] * ty * ty +
         p.deformation[3] * ty;
}

// Brute force: best subtree score of part k anchored at (ax, ay).
double BestSubtree(const PartModel& m, const FeaturePyramid& pyr, int k, int ax, int ay,
                   int level) {
  const Component& c = m.components[0];
  const Part& p = c.parts[k];
  const Grid r = FilterResponse(pyr.levels[level].features, p.filter);
  double best = -std::numeric_limits<double>::infinity();
  // Anchors must lie on the part's response map (DetectParts's domain).
  if (ax < 0 || ay < 0 || ax >= r.cols() || ay >= r.rows()) return best;
  for (int qy = 0; qy < r.rows(); ++qy) {
    for (int qx = 0; qx < r.cols(); ++qx) {
      double s = r(qy, qx) - Deformation(p, ax - qx, ay - qy);
      for (int ch = 0; ch < static_cast<int>(c.parts.size()); ++ch) {
        if (c.parts[ch].parent != k) continue;
        const Part& cp = c.parts[ch];
        s += BestSubtree(m, pyr, ch, qx + cp.anchor.x(), qy + cp.anchor.y(), level);
      }
      best = std::max(best, s);
    }
  }
  return best;
}

TEST(DetectParts, DynamicProgrammeEqualsBruteForce) {
  std::mt19937 rng(11);
  const int pad = 2;
  const FeaturePyramid pyr = SyntheticPyramid(&rng, pad);
  const PartModel model = TreeModel(&rng);
  ASSERT_TRUE(model.Check().ok()) << model.Check().message();
  DetectOptions opt;
  opt.use_model_threshold = true;
  opt.nms_overlap = 1.0;  // keep every placement
  opt.clip_to_image = false;
  const std::vector<Detection> dets = DetectParts(model, pyr, opt);
  const Component& c = model.components[0];
  const Grid root = FilterResponse(pyr.levels[1].features, c.root);
  int scorable = 0;
  for (int y = 0; y < root.rows(); ++y) {
    for (int x = 0; x < root.cols(); ++x) {
      double total = 0;
      for (int k = 0; k < 2; ++k) {
        total += BestSubtree(model, pyr, k, 2 * x - pad + 1 + c.parts[k].anchor.x(),
                             2 * y - pad + 1 + c.parts[k].anchor.y(), 0);
      }
      if (std::isfinite(total)) ++scorable;
    }
  }
  ASSERT_GT(scorable, root.rows() * root.cols() / 2);
  int checked = 0;
  for (const Detection& d : dets) {
    // Recover the root cell from the box.
    const int x = static_cast<int>(std::lround(d.box.x1 / 8.0)) + pad - 1;
    const int y = static_cast<int>(std::lround(d.box.y1 / 8.0)) + pad - 1;
    ASSERT_GE(x, 0);
    ASSERT_LT(x, root.cols());
    double expected = root(y, x) + c.bias + c.octave_bias[1];
    for (int k = 0; k < 2; ++k) {
      const Part& p = c.parts[k];
      // Twice the resolution: parent cell u maps to 2u + 1 (unpadded).
      expected += BestSubtree(model, pyr, k, 2 * x - pad + 1 + p.anchor.x(),
                              2 * y - pad + 1 + p.anchor.y(), 0);
    }
    EXPECT_NEAR(d.score, expected, 1e-3 * (1 + std::abs(expected)));
    // The placements reproduce the score.
    const double parts_sum = d.parts[0].score + d.parts[1].score;
    EXPECT_NEAR(d.score, root(y, x) + c.bias + c.octave_bias[1] + parts_sum, 1e-3);
    ++checked;
  }
  EXPECT_EQ(checked, scorable);
}

TEST(DetectParts, FindsAPlantedObjectAndItsParts) {
  // Features are zero except where the filters are copied in: the best root
  // is where the root pattern was planted, the parts where theirs were.
  std::mt19937 rng(12);
  PartModel model = TreeModel(&rng);
  model.components[0].parts.resize(2);
  FeaturePyramid pyr;
  pyr.interval = 1;
  pyr.pad_x = pyr.pad_y = 0;
  pyr.image_width = pyr.image_height = 1000;
  pyr.levels.resize(2);
  pyr.levels[0].features = FeatureMap(40, 40);
  pyr.levels[0].cell_pixels = 4;
  pyr.levels[1].features = FeatureMap(20, 20);
  pyr.levels[1].cell_pixels = 8;
  auto plant = [](FeatureMap* map, const FeatureMap& f, int x0, int y0) {
    for (int y = 0; y < f.height; ++y)
      for (int x = 0; x < f.width; ++x)
        for (int d = 0; d < kHogDims; ++d) map->cell(x0 + x, y0 + y)[d] = f.cell(x, y)[d];
  };
  const Component& c = model.components[0];
  plant(&pyr.levels[1].features, c.root, 7, 5);
  // Part 0 exactly at its anchor, part 1 displaced by (+2, -1).
  plant(&pyr.levels[0].features, c.parts[0].filter, 2 * 7 + 1 + c.parts[0].anchor.x(),
        2 * 5 + 1 + c.parts[0].anchor.y());
  plant(&pyr.levels[0].features, c.parts[1].filter, 2 * 7 + 1 + c.parts[1].anchor.x() + 2,
        2 * 5 + 1 + c.parts[1].anchor.y() - 1);
  DetectOptions opt;
  opt.clip_to_image = false;
  const std::vector<Detection> dets = DetectParts(model, pyr, opt);
  ASSERT_FALSE(dets.empty());
  const Detection& best = dets.front();
  EXPECT_DOUBLE_EQ(best.box.x1, (7 + 1) * 8.0);
  EXPECT_DOUBLE_EQ(best.box.y1, (5 + 1) * 8.0);
  EXPECT_DOUBLE_EQ(best.parts[0].box.x1, (2 * 7 + 1 + c.parts[0].anchor.x() + 1) * 4.0);
  EXPECT_DOUBLE_EQ(best.parts[1].box.x1, (2 * 7 + 1 + c.parts[1].anchor.x() + 2 + 1) * 4.0);
  EXPECT_DOUBLE_EQ(best.parts[1].box.y1, (2 * 5 + 1 + c.parts[1].anchor.y() - 1 + 1) * 4.0);
}

// voc-release5's bboxpred: each corner moves by the root box's width (x) or
// height (y) times a linear function of the filters' centres relative to the
// root box's centre, over its width and height.
TEST(PredictedBox, MovesCornersByTheLinearMapOfTheFilterCentres) {
  Component c;
  c.parts.resize(1);
  Detection d;
  d.box = {0, 0, 100, 200};           // centre (50, 100)
  d.parts.resize(1);
  d.parts[0].box = {50, 20, 100, 80};  // centre (75, 50): features 0.25, -0.25
  EXPECT_EQ(PredictedBox(c, d).x2, 100);  // no regression: the root box
  // Features: root (0, 0), part (0.25, -0.25), 1.
  c.box_regression = {std::vector<double>{0, 0, 0.1, 0, 0.02}, std::vector<double>{0, 0, 0, 0.2, 0},
                      std::vector<double>{5, 5, 0, 0, -0.01}, std::vector<double>{0, 0, 0, 0, 0}};
  const Box b = PredictedBox(c, d);
  EXPECT_NEAR(b.x1, 100 * (0.1 * 0.25 + 0.02), 1e-12);  // 4.5
  EXPECT_NEAR(b.y1, 200 * (0.2 * -0.25), 1e-12);        // -10
  EXPECT_NEAR(b.x2, 100 - 100 * 0.01, 1e-12);           // the root's own centre feature is 0
  EXPECT_NEAR(b.y2, 200, 1e-12);
  // A detection whose parts do not match the coefficients keeps its box.
  d.parts.clear();
  EXPECT_EQ(PredictedBox(c, d).x1, 0);
}

TEST(NonMaximumSuppression, OverlapOfTheWeakerBox) {
  std::vector<Detection> d(3);
  d[0].box = {0, 0, 10, 10};
  d[0].score = 1;
  d[1].box = {5, 0, 15, 10};  // covers half of d[0]: overlap 0.5, not > 0.5
  d[1].score = 2;
  d[2].box = {1, 1, 9, 9};  // inside d[0]: overlap 1
  d[2].score = 0.5;
  const std::vector<Detection> kept = NonMaximumSuppression(d, 0.5, false);
  ASSERT_EQ(kept.size(), 2u);
  EXPECT_EQ(kept[0].score, 2);
  EXPECT_EQ(kept[1].score, 1);
  EXPECT_NEAR(IoU(d[0].box, d[1].box), 50.0 / 150.0, 1e-12);
}

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("percept_r2d_" + name)).string();
}

TEST(PartModelFile, RoundTripsExactly) {
  std::mt19937 rng(13);
  const PartModel m = TreeModel(&rng);
  const std::string path = TempPath("model.json");
  ASSERT_TRUE(WritePartModel(m, path).ok());
  StatusOr<PartModel> r = ReadAnyPartModel(path);
  ASSERT_TRUE(r.ok()) << r.status().message();
  ASSERT_EQ(r->components.size(), 1u);
  const Component& a = m.components[0];
  const Component& b = r->components[0];
  EXPECT_EQ(b.root.data, a.root.data);
  ASSERT_EQ(b.parts.size(), a.parts.size());
  for (size_t i = 0; i < a.parts.size(); ++i) {
    EXPECT_EQ(b.parts[i].filter.data, a.parts[i].filter.data);
    EXPECT_EQ(b.parts[i].anchor, a.parts[i].anchor);
    EXPECT_EQ(b.parts[i].deformation, a.parts[i].deformation);
    EXPECT_EQ(b.parts[i].parent, a.parts[i].parent);
    EXPECT_EQ(b.parts[i].level_offset, a.parts[i].level_offset);
  }
  EXPECT_EQ(b.octave_bias, a.octave_bias);
  EXPECT_EQ(r->threshold, m.threshold);
  EXPECT_FALSE(r->extra_octave);
  PartModel extra = m;
  extra.extra_octave = true;
  ASSERT_TRUE(WritePartModel(extra, path).ok());
  r = ReadAnyPartModel(path);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_TRUE(r->extra_octave);
  // Box regression: 2 x (parts + 1) + 1 coefficients per corner, kept exactly.
  const size_t n = 2 * (m.components[0].parts.size() + 1) + 1;
  for (size_t k = 0; k < 4; ++k) {
    extra.components[0].box_regression[k].resize(n);
    for (size_t i = 0; i < n; ++i) extra.components[0].box_regression[k][i] = 0.1 * k - 0.37 * i + 1e-3;
  }
  ASSERT_TRUE(WritePartModel(extra, path).ok());
  r = ReadAnyPartModel(path);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->components[0].box_regression, extra.components[0].box_regression);
  extra.components[0].box_regression[3].pop_back();
  ASSERT_TRUE(WritePartModel(extra, path).ok());
  r = ReadAnyPartModel(path);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("components[0].box_regression.y2: expected " + std::to_string(n)),
            std::string::npos)
      << r.status().message();
  std::filesystem::remove(path);
}

TEST(PartModelFile, TruncatedAndCorruptFilesGiveClearErrors) {
  std::mt19937 rng(14);
  const std::string path = TempPath("bad.json");
  ASSERT_TRUE(WritePartModel(TreeModel(&rng), path).ok());
  std::string text;
  {
    std::ifstream in(path);
    text.assign(std::istreambuf_iterator<char>(in), {});
  }
  {
    std::ofstream out(path, std::ios::trunc);
    out << text.substr(0, text.size() / 2);
  }
  StatusOr<PartModel> r = ReadAnyPartModel(path);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find(path), std::string::npos);
  EXPECT_NE(r.status().message().find("byte"), std::string::npos);
  // Valid JSON, wrong filter size.
  {
    std::ofstream out(path, std::ios::trunc);
    out << R"({"format":"percept-part-model","version":1,"sbin":8,"interval":10,"threshold":0,
      "components":[{"bias":0,"root":{"width":2,"height":2,"weights":[1,2,3]}}]})";
  }
  r = ReadAnyPartModel(path);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("components[0].root.weights"), std::string::npos)
      << r.status().message();
  // extra_octave that is not a boolean.
  {
    std::ofstream out(path, std::ios::trunc);
    out << R"({"format":"percept-part-model","version":1,"sbin":8,"interval":10,"threshold":0,"extra_octave":1,
      "components":[{"bias":0,"root":{"width":1,"height":1,"weights":[]}}]})";
  }
  r = ReadAnyPartModel(path);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("extra_octave: expected true or false"), std::string::npos)
      << r.status().message();
  // Not a model at all.
  {
    std::ofstream out(path, std::ios::trunc);
    out << "P6 garbage";
  }
  r = ReadAnyPartModel(path);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("not a part model"), std::string::npos);
  // A truncated OpenCV XML.
  {
    std::ofstream out(path, std::ios::trunc);
    out << "<?xml version=\"1.0\"?>\n<opencv_storage>\n<SBin>8</SBin>\n<RootFilters>\n  <_ type_id=\"opencv-matrix\"><rows>2";
  }
  r = ReadAnyPartModel(path);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find(path), std::string::npos) << r.status().message();
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace percept::recognition2d
