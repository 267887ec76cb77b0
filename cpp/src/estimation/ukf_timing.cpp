#include "nova/estimation/ukf_timing.hpp"

#include <algorithm>
#include <chrono>
#include <stdexcept>
#include <string>
#include <vector>

namespace nova {
namespace estimation {

namespace {

double median(std::vector<double>& v) {
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

template <typename F>
double time_us(F&& f) {
  const auto t0 = std::chrono::steady_clock::now();
  f();
  const auto t1 = std::chrono::steady_clock::now();
  return std::chrono::duration<double, std::micro>(t1 - t0).count();
}

}  // namespace

UkfTiming time_ukf(const UkfSettings& settings, int repeats) {
  if (repeats < 1 || repeats > 10000000) {
    throw std::invalid_argument("repeats must lie in [1, 1e7], got " + std::to_string(repeats));
  }
  Ukf ukf(settings);
  UkfState x0;
  x0.p_T = Vec3(-8.0, 0.0, 3.0);
  ukf.initialize(0.0, x0);
  const double dt = 0.005;
  const Vec3 f_B(0.0, 0.0, settings.gravity);
  const Vec3 w_B = Vec3::Zero();
  const Vec4 q_level(1.0, 0.0, 0.0, 0.0);
  std::vector<double> tp, tu, ta, td;
  tp.reserve(static_cast<std::size_t>(repeats));
  tu.reserve(static_cast<std::size_t>(repeats));
  ta.reserve(static_cast<std::size_t>(repeats));
  td.reserve(static_cast<std::size_t>(repeats));
  double t = 0.0;
  for (int k = 0; k < 200; ++k) ukf.predict(t += dt, f_B, w_B);  // warm up, fill the buffer
  for (int k = 0; k < repeats; ++k) {
    tp.push_back(time_us([&] { ukf.predict(t += dt, f_B, w_B); }));
    tu.push_back(time_us([&] { ukf.update_position(t, x0.p_T); }));
    ta.push_back(time_us([&] { ukf.update_attitude(t, q_level); }));
    for (int i = 0; i < 8; ++i) ukf.predict(t += dt, f_B, w_B);
    td.push_back(time_us([&] { ukf.update_position(t - 0.04, x0.p_T); }));
  }
  UkfTiming out;
  out.predict_us = median(tp);
  out.update_us = median(tu);
  out.attitude_update_us = median(ta);
  out.delayed_update_us = median(td);
  return out;
}

}  // namespace estimation
}  // namespace nova
