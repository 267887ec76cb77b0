#include "nova/sim/mono_disparity.hpp"

#include <algorithm>
#include <cmath>

namespace nova {
namespace sim {

long disparity_runs(const float* z, long n, float* d_runs, std::int32_t* run_start) {
  long runs = 0;
  float last_d = 0.0f, last_z = 0.0f;
  for (long i = 0; i < n; ++i) {
    const float zi = z[i];
    if (runs > 0 && zi == last_z) continue;  // same depth, same d (NaN never compares equal)
    last_z = zi;
    const float d = (std::isfinite(zi) && zi > 0.0f) ? 1.0f / std::max(zi, 1e-3f) : 0.0f;
    if (runs == 0 || d != last_d) {  // d ≥ 0 and never NaN: equal values are equal bits
      d_runs[runs] = d;
      run_start[runs] = static_cast<std::int32_t>(i);
      ++runs;
      last_d = d;
    }
  }
  return runs;
}

void compose_relative_disparity(const float* p_runs, const std::int32_t* run_start, long runs, long n,
                                const float* gain, const float* noise, float scale, float noise_gain, float offset,
                                float* r) {
  const float k02 = 0.2f;
  for (long j = 0; j < runs; ++j) {
    const long i1 = j + 1 < runs ? static_cast<long>(run_start[j + 1]) : n;
    const float sp = scale * p_runs[j];
    for (long i = run_start[j]; i < i1; ++i) {
      float v = sp * gain[i];
      v = v + (noise_gain * noise[i]) * k02;
      v = v + offset;
      r[i] = v < 0.0f ? 0.0f : v;
    }
  }
}

}  // namespace sim
}  // namespace nova
