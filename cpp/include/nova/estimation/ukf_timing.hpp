#pragma once
/// Native timing of the UKF hot paths (used by `nova bench ukf`; no Python call overhead in the numbers).

#include "nova/estimation/ukf.hpp"

namespace nova {
namespace estimation {

struct UkfTiming {
  double predict_us = 0.0;         ///< median of one 200 Hz IMU prediction
  double update_us = 0.0;          ///< median of one on-time vision update
  double attitude_update_us = 0.0; ///< median of one on-time attitude update
  double delayed_update_us = 0.0;  ///< median of one vision update 40 ms late (8 IMU samples replayed)
};

/// Runs a hovering robot 8 m from a static target for `repeats` cycles of each call and returns medians (µs).
UkfTiming time_ukf(const UkfSettings& settings, int repeats);

}  // namespace estimation
}  // namespace nova
