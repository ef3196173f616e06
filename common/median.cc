#include "common/median.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>

namespace seam {

double Median(std::vector<double> values) {
  if (values.empty()) return 0.0;
  if (std::any_of(values.begin(), values.end(), [](double v) { return std::isnan(v); })) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  const size_t mid = values.size() / 2;
  const auto middle = values.begin() + static_cast<std::ptrdiff_t>(mid);
  std::nth_element(values.begin(), middle, values.end());
  const double upper = *middle;
  if (values.size() % 2 == 1) return upper;
  // After nth_element every element before `middle` is <= it; the largest is the lower middle.
  const double lower = *std::max_element(values.begin(), middle);
  return 0.5 * (lower + upper);
}

}  // namespace seam
