// Microsecond timing on the steady clock, for the timing breakdowns the engine, the sampler
// and the service report (EngineTimings, SamplerStats, RequestTimings).
//
// Contract
// - Whole microseconds, truncated toward zero (std::chrono::duration_cast); a duration
//   whose end precedes its start is negative. Sum durations at clock resolution and
//   convert once: converting each sub-microsecond interval first rounds it to 0.
// - The clock is std::chrono::steady_clock (monotonic), never the wall clock.
// Thread-safety: pure functions; the clock may be read from any thread.
#pragma once

#include <chrono>
#include <cstdint>

namespace seam {

using SteadyClock = std::chrono::steady_clock;

inline int64_t Micros(SteadyClock::duration d) {
  return std::chrono::duration_cast<std::chrono::microseconds>(d).count();
}

inline int64_t MicrosBetween(SteadyClock::time_point start, SteadyClock::time_point end) { return Micros(end - start); }

inline int64_t MicrosSince(SteadyClock::time_point start) { return MicrosBetween(start, SteadyClock::now()); }

}  // namespace seam
