#include "percept/core/strings.h"

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace percept {
namespace {

TEST(Strings, EditDistance) {
  EXPECT_EQ(EditDistance("max_featres", "max_features"), 1u);
  EXPECT_EQ(EditDistance("", "abc"), 3u);
  EXPECT_EQ(EditDistance("kitten", "sitting"), 3u);
  EXPECT_EQ(EditDistance("same", "same"), 0u);
}

TEST(Strings, ClosestMatchOnlySuggestsNearMisses) {
  const std::vector<std::string> keys = {"max_features", "max_image_size", "type"};
  EXPECT_EQ(ClosestMatch("max_featres", keys), "max_features");
  EXPECT_EQ(ClosestMatch("tpye", keys), "type");
  EXPECT_EQ(ClosestMatch("completely_different", keys), "");
}

TEST(Strings, JoinLowerEndsWith) {
  EXPECT_EQ(Join({"a", "b", "c"}, ", "), "a, b, c");
  EXPECT_EQ(Join({}, ", "), "");
  EXPECT_EQ(ToLower("IMG.JPG"), "img.jpg");
  EXPECT_TRUE(EndsWith("a.camera", ".camera"));
  EXPECT_FALSE(EndsWith("a", ".camera"));
}

// FormatDouble17 must equal printf's "%.17g" exactly: COLMAP writes its text
// models that way, and our byte-identical round trips depend on it.
TEST(Strings, FormatDouble17MatchesPrintf) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> mantissa(-1.0, 1.0);
  std::uniform_int_distribution<int> exponent(-1070, 1020);
  std::vector<double> values = {0.0,  -0.0,  1.0, 2759.48, 2764.16, 1e-300, 5e-324, 1e308,
                                0.1,  123456789012345678.0, -7.0258625328461068, 1e21, 1e-5};
  for (int i = 0; i < 20000; ++i) values.push_back(std::ldexp(mantissa(rng), exponent(rng)));
  for (int i = 0; i < 2000; ++i) values.push_back(std::round(mantissa(rng) * 1e6) / 64.0);
  for (double v : values) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.17g", v);
    ASSERT_EQ(FormatDouble17(v), buf) << v;
  }
}

}  // namespace
}  // namespace percept
