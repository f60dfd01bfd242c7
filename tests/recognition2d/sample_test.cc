// Sum-product messages by box filters against direct summation, and
// posterior sampling around a planted object.
#include "percept/recognition2d/sample.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "synthetic_pyramid.h"

namespace percept::recognition2d {
namespace {

using testing::RandomMap;

TEST(SumProductMessage, BoxFiltersFollowTheGaussianSum) {
  std::mt19937 rng(1);
  std::normal_distribution<float> n(0.f, 1.f);
  Grid r(40, 50);
  for (int i = 0; i < r.size(); ++i) r.data()[i] = n(rng);
  // sigma^2 = 1 / (2 beta a): 25 and 16.7 cells^2; centres shifted by -b / 2a
  // = 2 and -1 cells (whole cells: the approximation rounds the shift).
  const std::array<double, 4> def{0.02, 0.08, 0.03, -0.06};
  const Grid approx = SumProductMessage(r, def, 1.0, 3);
  const Grid exact = SumProductMessageExact(r, def, 1.0);
  double worst = 0, mean = 0;
  int count = 0;
  for (int y = 12; y < 28; ++y) {
    for (int x = 15; x < 35; ++x) {
      const double d = std::abs(approx(y, x) - exact(y, x));
      worst = std::max(worst, d);
      mean += d;
      ++count;
    }
  }
  mean /= count;
  // Three boxes approximate a Gaussian to a few percent of its mass: a few
  // hundredths of a nat in the log message.
  EXPECT_LT(worst, 0.08);
  EXPECT_LT(mean, 0.03);
  // A flat response gives the kernel's log integral everywhere inside.
  Grid flat = Grid::Zero(60, 60);
  const Grid m = SumProductMessage(flat, {0.05, 0.0, 0.05, 0.0}, 1.0, 3);
  const double expected = std::log(2 * M_PI * 10.0);  // two axes of sqrt(2 pi * 10)
  EXPECT_NEAR(m(30, 30), expected, 0.02);
}

TEST(SamplePosterior, HypothesesGatherAroundThePlantedObjectAsBetaGrows) {
  std::mt19937 rng(2);
  PartModel model;
  model.interval = 1;
  model.threshold = -1e9;
  Component c;
  c.root = RandomMap(3, 3, &rng);
  Part p;
  p.filter = RandomMap(2, 2, &rng);
  p.anchor = {1, 1};
  p.level_offset = 1;
  p.deformation = {0.2, 0.0, 0.2, 0.0};
  c.parts = {p};
  model.components.push_back(c);
  // Zero features, the root and the part planted at root cell (6, 5).
  FeaturePyramid pyr = testing::SyntheticPyramid(&rng, 0, {{30, 30, 4}, {15, 15, 8}});
  for (auto& l : pyr.levels) std::fill(l.features.data.begin(), l.features.data.end(), 0.f);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 3; ++x)
      for (int d = 0; d < kHogDims; ++d) pyr.levels[1].features.cell(6 + x, 5 + y)[d] = 0.05f * c.root.cell(x, y)[d];
  const Eigen::Vector2i a = PartAnchor(p, 6, 5, 0, 0);
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 2; ++x)
      for (int d = 0; d < kHogDims; ++d) pyr.levels[0].features.cell(a.x() + x, a.y() + y)[d] = 0.05f * p.filter.cell(x, y)[d];
  const Box truth = PyramidCellBox(pyr, 1, 6, 5, 3, 3);
  // The planted object scores ~20 above the rest: at beta 0.05 the posterior
  // is broad, at beta 2 it sits on the object (e^-40 elsewhere).
  auto sample = [&](double beta) {
    SampleOptions o;
    o.samples = 10;
    o.beta = beta;
    o.seed = 7;
    StatusOr<std::vector<Detection>> s = SamplePosterior(model, pyr, o);
    EXPECT_TRUE(s.ok());
    return *s;
  };
  const std::vector<Detection> hot = sample(0.05), cold = sample(2.0);
  ASSERT_EQ(hot.size(), 10u);  // distinct root placements
  ASSERT_FALSE(cold.empty());
  // Cold, sorted by marginal: the best hypothesis is the object, with its part.
  EXPECT_DOUBLE_EQ(cold.front().box.x1, truth.x1);
  EXPECT_DOUBLE_EQ(cold.front().box.y1, truth.y1);
  ASSERT_EQ(cold.front().parts.size(), 1u);
  // The part is drawn near its rest position (sigma^2 = 1.25 cells^2).
  EXPECT_NEAR(cold.front().parts[0].box.x1, PyramidCellBox(pyr, 0, a.x(), a.y(), 2, 2).x1, 2 * 4.0);
  double hot_spread = 0;
  for (const Detection& h : hot) hot_spread += std::hypot(h.box.x1 - truth.x1, h.box.y1 - truth.y1) / 10;
  EXPECT_GT(hot_spread, 2 * 8.0);  // a broad posterior: hypotheses all over the map
  // Cold: whatever else is drawn has a far lower marginal than the object.
  for (size_t i = 1; i < cold.size(); ++i) EXPECT_LT(cold[i].score, cold[0].score - 1.0);
}

TEST(SamplePosterior, RejectsTreesAndBadBeta) {
  std::mt19937 rng(3);
  PartModel model;
  model.interval = 1;
  Component c;
  c.root = RandomMap(2, 2, &rng);
  Part p0, p1;
  p0.filter = p1.filter = RandomMap(2, 2, &rng);
  p1.parent = 0;
  c.parts = {p0, p1};
  model.components.push_back(c);
  const FeaturePyramid pyr = testing::SyntheticPyramid(&rng, 0, {{10, 10, 8}});
  EXPECT_FALSE(SamplePosterior(model, pyr, {}).ok());
  model.components[0].parts.resize(1);
  SampleOptions o;
  o.beta = 0;
  EXPECT_FALSE(SamplePosterior(model, pyr, o).ok());
}

}  // namespace
}  // namespace percept::recognition2d
