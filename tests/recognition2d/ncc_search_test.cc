// The landmark search's normalised correlation (matchTemplate and integral
// images) against the explicit patch formula (Patch() . template).
#include "ncc_search.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

namespace percept::recognition2d::internal {
namespace {

TEST(NccSearch, EqualsTheExplicitPatchCorrelationAndFindsThePlantedPatch) {
  cv::Mat grey(120, 140, CV_8U);
  cv::RNG rng(5);
  rng.fill(grey, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(grey, grey, {0, 0}, 2.0);
  const Canvas c = MakeCanvas(grey, Similarity{}, 110, 1.0);
  const int side = 11;
  std::vector<float> tmpl(2 * side * side);
  ASSERT_TRUE(Patch(c, 50, 40, side, tmpl.data()));
  const std::vector<Candidate> cand = Search(c, tmpl, side, 48, 43, 6, 1000);
  ASSERT_FALSE(cand.empty());
  // The template is the patch at (50, 40): correlation 1 there, the best.
  EXPECT_NEAR(cand[0].ncc, 1.0, 1e-4);
  EXPECT_NEAR(cand[0].pos.x(), 50.0, 0.5);
  EXPECT_NEAR(cand[0].pos.y(), 40.0, 0.5);
  // Every local maximum's value is the explicit correlation at its cell.
  std::vector<float> patch(tmpl.size());
  for (const Candidate& k : cand) {
    const int u = static_cast<int>(std::lround(k.pos.x())), v = static_cast<int>(std::lround(k.pos.y()));
    if (std::abs(k.pos.x() - u) > 0.49 || std::abs(k.pos.y() - v) > 0.49) continue;  // ambiguous cell
    ASSERT_TRUE(Patch(c, u, v, side, patch.data()));
    double dot = 0;
    for (size_t i = 0; i < patch.size(); ++i) dot += patch[i] * tmpl[i];
    EXPECT_NEAR(k.ncc, dot, 1e-4) << u << "," << v;
  }
  // Off the canvas: one candidate at the centre.
  const std::vector<Candidate> off = Search(c, tmpl, side, 500, 500, 3, 5);
  ASSERT_EQ(off.size(), 1u);
  EXPECT_EQ(off[0].pos, Eigen::Vector2d(500, 500));
}

}  // namespace
}  // namespace percept::recognition2d::internal
