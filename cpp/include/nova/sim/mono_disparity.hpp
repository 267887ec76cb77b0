#pragma once
/// Kernels of the SIMULATED monocular relative disparity (python/nova/depth/simulated.py, which draws the fields
/// and stays the reference): r = max(scale · d^γ · gain + noise_gain · n · 0.2 + offset, 0) with d = 1 / max(z, 1e-3)
/// where z is finite and > 0, else 0. All arithmetic is float32 in the reference's order, so both give the same
/// bits. d^γ is left to the caller (numpy's power), evaluated once per run of equal d: the fast mode's depth is
/// constant over 8 × 8 blocks, so a row-major run-length pass cuts the power evaluations ~8×.

#include <cstdint>

namespace nova {
namespace sim {

/// Pass 1 over n pixels of z (m): writes the distinct-run values of d (row-major; a run is a maximal stretch of
/// equal d, across rows too) to d_runs and each run's first pixel to run_start; returns the run count (≤ n).
long disparity_runs(const float* z, long n, float* d_runs, std::int32_t* run_start);

/// Pass 2: r[i] = max((scale · p · gain[i]) + (noise_gain · noise[i]) · 0.2 + offset, 0) with p the power of
/// pixel i's run (p_runs[j] for run_start[j] ≤ i < run_start[j + 1]). All images n pixels, row-major.
void compose_relative_disparity(const float* p_runs, const std::int32_t* run_start, long runs, long n,
                                const float* gain, const float* noise, float scale, float noise_gain, float offset,
                                float* r);

}  // namespace sim
}  // namespace nova
