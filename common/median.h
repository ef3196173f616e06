// Median: the middle of a sample, for the benchmarks' and the evaluator's timing summaries.
//
// Contract
// - An odd count gives the middle order statistic; an even count the mean of the two
//   middle ones (numpy.median's definition). Empty gives 0.0, so an absent series reads as
//   zero in a report. Any NaN in the sample gives NaN (no ordering exists to pick from).
// - Linear time (std::nth_element on the copy it takes by value); the caller's vector is
//   never reordered.
// Thread-safety: a pure function.
#pragma once

#include <vector>

namespace seam {

double Median(std::vector<double> values);

}  // namespace seam
