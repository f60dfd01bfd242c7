#include <gtest/gtest.h>
#include "percept/core/strings.h"
TEST(Strings, EditDistance) { EXPECT_EQ(percept::EditDistance("max_featres", "max_features"), 1u); }
