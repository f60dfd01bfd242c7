// Small order statistics shared by the modules' reports and defaults.
#pragma once

#include <vector>

namespace percept {

// The median: the middle value, or the mean of the two middle values for an
// even count; 0 for no values. Takes a copy (partially reordered inside).
double Median(std::vector<double> values);

// The q-quantile (q in [0, 1]) by nearest rank: the sorted value at index
// round(q (n - 1)); 0 for no values. Takes a copy.
double Percentile(std::vector<double> values, double q);

}  // namespace percept
