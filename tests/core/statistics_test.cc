#include "percept/core/statistics.h"

#include <gtest/gtest.h>

namespace percept {
namespace {

TEST(Median, OddEvenAndEmpty) {
  EXPECT_EQ(Median({}), 0.0);
  EXPECT_EQ(Median({4.0}), 4.0);
  EXPECT_EQ(Median({5.0, 1.0, 3.0}), 3.0);
  EXPECT_EQ(Median({7.0, 1.0, 3.0, 5.0}), 4.0) << "the mean of the two middle values";
  EXPECT_EQ(Median({2.0, 2.0, 9.0, -1.0, 2.0, 8.0}), 2.0);
  const std::vector<double> v = {3.0, 1.0, 2.0};
  EXPECT_EQ(Median(v), 2.0);
  EXPECT_EQ(v, (std::vector<double>{3.0, 1.0, 2.0})) << "the caller's values are not reordered";
}

}  // namespace
}  // namespace percept
