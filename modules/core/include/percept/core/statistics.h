// Small order statistics shared by the modules' reports and defaults.
#pragma once

#include <vector>

namespace percept {

// The median: the middle value, or the mean of the two middle values for an
// even count; 0 for no values. Takes a copy (partially reordered inside).
double Median(std::vector<double> values);

}  // namespace percept
