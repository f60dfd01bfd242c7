#include "percept/core/statistics.h"

#include <algorithm>
#include <cstddef>

namespace percept {

double Median(std::vector<double> values) {
  if (values.empty()) return 0.0;
  const size_t mid = values.size() / 2;
  const auto middle = values.begin() + static_cast<std::ptrdiff_t>(mid);
  std::nth_element(values.begin(), middle, values.end());
  const double upper = *middle;
  if (values.size() % 2 == 1) return upper;
  // The lower middle value is the largest of the lower half.
  return 0.5 * (upper + *std::max_element(values.begin(), middle));
}

}  // namespace percept
