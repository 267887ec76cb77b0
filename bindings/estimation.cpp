#include <pybind11/stl.h>

#include <cmath>
#include <optional>
#include <string>

#include "common.hpp"
#include "nova/estimation/depth_odometry.hpp"
#include "nova/estimation/sigma_points.hpp"
#include "nova/estimation/ukf.hpp"
#include "nova/estimation/ukf_timing.hpp"

namespace py = pybind11;
using namespace nova;
using namespace nova::estimation;
using nova::bind::to_numpy;
using nova::bind::vec;

namespace {

template <int R, int C>
Eigen::Matrix<double, R, C> mat_any(const py::handle& obj, const char* name) {
  bind::ArrayF64 a = bind::as_f64(obj, name, /*require_finite=*/false);
  if (a.ndim() != 2 || a.shape(0) != R || a.shape(1) != C) {
    throw py::value_error(std::string(name) + " must have shape (" + std::to_string(R) + ", " + std::to_string(C) +
                          "), got " + bind::shape_str(a));
  }
  return Eigen::Map<const Eigen::Matrix<double, R, C, Eigen::RowMajor>>(a.data());
}

template <typename Derived>
py::array_t<double> mat_np(const Eigen::MatrixBase<Derived>& m) {
  return to_numpy(m, false);
}

py::array_t<double> v3(const Vec3& v) { return to_numpy(v.transpose(), true); }

perception::ImageView depth_view(const bind::ArrayF32& a, const geometry::PinholeIntrinsics& K, const char* name) {
  if (a.shape(0) != K.height || a.shape(1) != K.width) {
    throw py::value_error(std::string(name) + " must have the camera's shape (" + std::to_string(K.height) + ", " +
                          std::to_string(K.width) + "), got " + bind::shape_str(a));
  }
  return perception::ImageView{a.data(), static_cast<int>(a.shape(0)), static_cast<int>(a.shape(1))};
}

perception::PixelRect exclude_arg(const py::object& obj, const geometry::PinholeIntrinsics& K, const char* name) {
  if (obj.is_none()) return perception::PixelRect();
  const Vec4 b = vec<4>(obj, name);
  if (b(2) < 0.0 || b(3) < 0.0) {
    throw py::value_error(std::string(name) + " size must be >= 0 px, got w=" + std::to_string(b(2)) +
                          ", h=" + std::to_string(b(3)));
  }
  return perception::box_pixels(perception::PixelBox{b(0), b(1), b(2), b(3)}, K.width, K.height);
}

/// The arguments estimate() and estimate_next() share: the attitudes of both frames, the guess, the exclusions.
struct PairArgs {
  Quat q0, q1;
  Vec3 guess;
  perception::PixelRect e0, e1;
};

PairArgs pair_args(const py::object& q_TB0, const py::object& q_TB1, const py::object& delta_p_T_guess,
                   const py::object& exclude0, const py::object& exclude1, const geometry::PinholeIntrinsics& K) {
  return PairArgs{geometry::from_wxyz(vec<4>(q_TB0, "q_TB0")), geometry::from_wxyz(vec<4>(q_TB1, "q_TB1")),
                  vec<3>(delta_p_T_guess, "delta_p_T_guess"), exclude_arg(exclude0, K, "exclude0 (cx, cy, w, h)"),
                  exclude_arg(exclude1, K, "exclude1 (cx, cy, w, h)")};
}

double finite_time(double t, const char* name) {
  if (!std::isfinite(t)) throw py::value_error(std::string(name) + " must be finite, got " + std::to_string(t));
  return t;
}

void bind_state_layout(py::module_& m) {
  m.attr("STATE_DIM") = UkfState::kDim;
  m.attr("TANGENT_ORDER") = py::make_tuple("p_T", "v_T", "theta_B", "omega_B", "accel_bias", "gyro_bias");
}

void bind_vision_noise_model(py::module_& m) {
  py::enum_<VisionNoiseModel>(m, "VisionNoiseModel", "Vision measurement noise model.")
      .value("constant", VisionNoiseModel::kConstant, "seed: diagonal std vision_noise on the T axes")
      .value("range", VisionNoiseModel::kRange, "stereo: c·r² along the line of sight, σ_bearing·r across it");
}

void bind_ukf_status(py::module_& m) {
  py::enum_<UkfStatus>(m, "UkfStatus", "Outcome of one filter call; only applied / reinitialized change the state.")
      .value("applied", UkfStatus::kApplied)
      .value("reinitialized", UkfStatus::kReinitialized)
      .value("gated", UkfStatus::kGated)
      .value("dropped_too_old", UkfStatus::kDroppedTooOld)
      .value("rejected_nonfinite", UkfStatus::kRejectedNonFinite)
      .value("rejected_time_backwards", UkfStatus::kRejectedTimeBackwards)
      .value("rejected_future", UkfStatus::kRejectedFuture)
      .value("rejected_invalid", UkfStatus::kRejectedInvalid)
      .value("not_initialized", UkfStatus::kNotInitialized)
      .value("rejected_time_jump", UkfStatus::kRejectedTimeJump);
  m.def("status_reason", [](UkfStatus s) { return std::string(to_string(s)); }, py::arg("status"),
        "Human-readable reason of a UkfStatus.");
}

void bind_ukf_settings(py::module_& m) {
#define NOVA_VEC3_FIELD(name, doc)                                                                     \
  def_property(                                                                                        \
      #name, [](const UkfSettings& s) { return v3(s.name); },                                          \
      [](UkfSettings& s, const py::object& v) { s.name = vec<3>(v, #name); }, doc)

  py::class_<UkfSettings>(m, "UkfSettings",
                          "UKF settings; defaults are the seed's values. Process noise values are continuous-time "
                          "densities (std per √s). Checked when a Ukf is built (ValueError naming the field).")
      .def(py::init<>())
      .NOVA_VEC3_FIELD(accel_noise, "linear acceleration noise density (m/s²/√s), incl. the target's motion")
      .NOVA_VEC3_FIELD(gyro_noise, "angular velocity noise density (rad/s/√s)")
      .NOVA_VEC3_FIELD(accel_bias_noise, "accelerometer bias random walk (m/s²/√s)")
      .NOVA_VEC3_FIELD(gyro_bias_noise, "gyroscope bias random walk (rad/s/√s)")
      .NOVA_VEC3_FIELD(vision_noise, "constant vision noise std on the T axes (m)")
      .def_readwrite("vision_noise_model", &UkfSettings::vision_noise_model)
      .def_readwrite("vision_depth_noise_coeff", &UkfSettings::vision_depth_noise_coeff,
                     "range model: line-of-sight std = c·r² (1/m)")
      .def_readwrite("vision_bearing_noise", &UkfSettings::vision_bearing_noise,
                     "range model: std across the line of sight = σ_b·r (rad)")
      .def_readwrite("vision_noise_floor", &UkfSettings::vision_noise_floor, "range model: per-axis floor (m)")
      .def_readwrite("attitude_noise", &UkfSettings::attitude_noise, "attitude std per quaternion component")
      .def_readwrite("gate_probability", &UkfSettings::gate_probability, "χ²₃ innovation gate probability")
      .def_readwrite("stale_after_s", &UkfSettings::stale_after_s, "no vision update this long: stale (s)")
      .def_readwrite("delay_buffer_s", &UkfSettings::delay_buffer_s, "history kept for delayed measurements (s)")
      .def_readwrite("buffer_capacity", &UkfSettings::buffer_capacity, "events kept; 0: 400 per buffered second")
      .def_readwrite("max_lead_s", &UkfSettings::max_lead_s, "a measurement may lead the IMU by this much (s)")
      .def_readwrite("max_step_s", &UkfSettings::max_step_s, "longer IMU gaps are integrated in substeps (s)")
      .def_readwrite("max_imu_gap_s", &UkfSettings::max_imu_gap_s, "a longer IMU gap is rejected (s)")
      .def_readwrite("gravity", &UkfSettings::gravity, "m/s² along −z of T")
      .def_readwrite("alpha", &UkfSettings::alpha, "sigma-point spread α (Van der Merwe)")
      .def_readwrite("beta", &UkfSettings::beta, "sigma-point β")
      .def_readwrite("kappa", &UkfSettings::kappa, "sigma-point κ")
      .def_readwrite("init_position_std", &UkfSettings::init_position_std, "m")
      .def_readwrite("init_velocity_std", &UkfSettings::init_velocity_std, "m/s (also on re-initialisation)")
      .def_readwrite("init_attitude_std", &UkfSettings::init_attitude_std, "rad")
      .def_readwrite("init_omega_std", &UkfSettings::init_omega_std, "rad/s")
      .def_readwrite("init_accel_bias_std", &UkfSettings::init_accel_bias_std, "m/s²")
      .def_readwrite("init_gyro_bias_std", &UkfSettings::init_gyro_bias_std, "rad/s")
      .def("validate", [](const UkfSettings& s) { s.validate(); }, "Raise ValueError naming the first bad field.");
#undef NOVA_VEC3_FIELD
}

void bind_ukf_measurements(py::class_<Ukf>& ukf) {
  ukf.def(
      "update_position",
      [](Ukf& f, double t_meas, const py::object& p_T_meas, const py::object& covariance,
         std::optional<double> range) {
        const Vec3 z = vec<3>(p_T_meas, "p_T_meas", /*require_finite=*/false);
        if (!covariance.is_none() && range) {
          throw py::value_error("give either covariance or range, not both");
        }
        if (!covariance.is_none()) return f.update_position(t_meas, z, mat_any<3, 3>(covariance, "covariance"));
        if (range) return f.update_position_range(t_meas, z, *range);
        return f.update_position(t_meas, z);
      },
      py::arg("t_meas"), py::arg("p_T_meas"), py::arg("covariance") = py::none(), py::arg("range") = py::none(),
      "Vision: robot position relative to the target in T (m), measured at t_meas (s; may be up to "
      "delay_buffer_s old). Noise: covariance (3, 3) m² if given, else the range model at `range` (m) if "
      "given, else the configured model at |p_T_meas|. χ²-gated; returns a UkfStatus.")
      .def(
          "update_attitude",
          [](Ukf& f, double t_meas, const py::object& q_TB) {
            return f.update_attitude(t_meas, vec<4>(q_TB, "q_TB", /*require_finite=*/false));
          },
          py::arg("t_meas"), py::arg("q_TB"),
          "Flight-controller attitude q_TB [w, x, y, z] measured at t_meas (s). χ²-gated; returns a UkfStatus.")
      .def(
          "position_noise",
          [](const Ukf& f, const py::object& p_T_meas, std::optional<double> range,
             std::optional<VisionNoiseModel> model) {
            const Vec3 z = vec<3>(p_T_meas, "p_T_meas");
            const double r = range ? *range : z.norm();
            if (!std::isfinite(r)) throw py::value_error("range must be finite");
            const VisionNoiseModel mm = model ? *model : f.settings().vision_noise_model;
            return mat_np(f.position_noise(z, r, mm));
          },
          py::arg("p_T_meas"), py::arg("range") = py::none(), py::arg("model") = py::none(),
          "Vision covariance (3, 3) m² the filter uses for p_T_meas (range default |p_T_meas|, model default the "
          "configured one).");
}

void bind_ukf_state(py::class_<Ukf>& ukf) {
  ukf.def_property_readonly("p_T", [](const Ukf& f) { return v3(f.state().p_T); }, "m, robot relative to target, T")
      .def_property_readonly("v_T", [](const Ukf& f) { return v3(f.state().v_T); }, "m/s, T")
      .def_property_readonly("q_TB", [](const Ukf& f) { return to_numpy(geometry::to_wxyz(f.state().q_TB).transpose(), true); },
                             "attitude [w, x, y, z]")
      .def_property_readonly("omega_B", [](const Ukf& f) { return v3(f.state().omega_B); }, "rad/s, body, bias-corrected")
      .def_property_readonly("accel_bias", [](const Ukf& f) { return v3(f.state().accel_bias); }, "m/s², body")
      .def_property_readonly("gyro_bias", [](const Ukf& f) { return v3(f.state().gyro_bias); }, "rad/s, body")
      .def_property_readonly("covariance", [](const Ukf& f) { return mat_np(f.covariance()); },
                             "(18, 18) error-state covariance in tangent order")
      .def_property_readonly("time", &Ukf::time, "filter time (s)")
      .def_property_readonly("initialized", &Ukf::initialized)
      .def_property_readonly("stale", &Ukf::stale, "no vision update applied for longer than stale_after_s")
      .def_property_readonly("last_vision_time", &Ukf::last_vision_time, "s")
      .def_property_readonly("last_nis", &Ukf::last_nis, "normalised innovation squared of the last gate test")
      .def_property_readonly("gate_threshold", &Ukf::gate_threshold, "χ²₃ gate threshold")
      .def_property_readonly("buffered_events", &Ukf::buffered_events)
      .def_property_readonly("settings", [](const Ukf& f) { return f.settings(); }, "a copy of the settings")
      .def_property_readonly("gated", [](const Ukf& f) { return f.counters().gated; }, "measurements gated")
      .def_property_readonly("dropped", [](const Ukf& f) { return f.counters().dropped_too_old; },
                             "measurements older than the buffer")
      .def_property_readonly("rejected", [](const Ukf& f) { return f.counters().rejected(); },
                             "calls rejected (non-finite, time, invalid, not initialised)")
      .def_property_readonly(
          "counters",
          [](const Ukf& f) {
            const UkfCounters& c = f.counters();
            py::dict d;
            d["predictions"] = c.predictions;
            d["position_updates"] = c.position_updates;
            d["attitude_updates"] = c.attitude_updates;
            d["delayed_updates"] = c.delayed_updates;
            d["reinitializations"] = c.reinitializations;
            d["gated"] = c.gated;
            d["dropped_too_old"] = c.dropped_too_old;
            d["rejected_nonfinite"] = c.rejected_nonfinite;
            d["rejected_time"] = c.rejected_time;
            d["rejected_other"] = c.rejected_other;
            d["covariance_repairs"] = c.covariance_repairs;
            return d;
          },
          "all counters as a dict");
}

void bind_ukf(py::module_& m) {
  py::class_<Ukf> ukf(m, "Ukf",
                      "Target-centric error-state UKF: p_T, v_T (robot relative to the target, T frame, gravity "
                      "aligned, z up), q_TB [w, x, y, z], omega_B, accel/gyro biases. Tangent order TANGENT_ORDER.");
  ukf.def(py::init<const UkfSettings&>(), py::arg_v("settings", UkfSettings(), "UkfSettings()"))
      .def_property_readonly_static("state_dim", [](const py::object&) { return UkfState::kDim; })
      .def(
          "initialize",
          [](Ukf& f, double t, const py::object& p_T, const py::object& v_T, const py::object& q_TB,
             const py::object& omega_B, const py::object& accel_bias, const py::object& gyro_bias,
             const py::object& covariance) {
            UkfState x;
            x.p_T = vec<3>(p_T, "p_T");
            x.v_T = vec<3>(v_T, "v_T");
            const Vec4 q = vec<4>(q_TB, "q_TB");
            if (q.norm() < 1e-9) throw py::value_error("q_TB must be a non-zero quaternion [w, x, y, z]");
            x.q_TB = Quat(q[0], q[1], q[2], q[3]).normalized();
            x.omega_B = vec<3>(omega_B, "omega_B");
            x.accel_bias = vec<3>(accel_bias, "accel_bias");
            x.gyro_bias = vec<3>(gyro_bias, "gyro_bias");
            finite_time(t, "t");
            if (covariance.is_none()) {
              f.initialize(t, x);
            } else {
              bind::ArrayF64 a = bind::as_f64(covariance, "covariance");
              if (a.ndim() != 2 || a.shape(0) != UkfState::kDim || a.shape(1) != UkfState::kDim) {
                throw py::value_error("covariance must have shape (18, 18), got " + bind::shape_str(a));
              }
              f.initialize(t, x, mat_any<UkfState::kDim, UkfState::kDim>(covariance, "covariance"));
            }
          },
          py::arg("t"), py::arg("p_T"), py::arg("v_T") = py::make_tuple(0.0, 0.0, 0.0),
          py::arg("q_TB") = py::make_tuple(1.0, 0.0, 0.0, 0.0), py::arg("omega_B") = py::make_tuple(0.0, 0.0, 0.0),
          py::arg("accel_bias") = py::make_tuple(0.0, 0.0, 0.0), py::arg("gyro_bias") = py::make_tuple(0.0, 0.0, 0.0),
          py::arg("covariance") = py::none(),
          "Start at time t (s). covariance (18, 18) in tangent order, default from the settings' init_*_std. "
          "Raises ValueError on a non-finite value or a covariance that is not symmetric positive definite.")
      .def(
          "predict",
          [](Ukf& f, double t, const py::object& accel_B, const py::object& gyro_B) {
            return f.predict(t, vec<3>(accel_B, "accel_B", /*require_finite=*/false),
                             vec<3>(gyro_B, "gyro_B", /*require_finite=*/false));
          },
          py::arg("t"), py::arg("accel_B"), py::arg("gyro_B"),
          "One IMU sample at time t (s): specific force accel_B (m/s², body FLU) and rate gyro_B (rad/s), held "
          "from the filter time to t. Non-finite values or t <= time give a rejected status, state untouched.");
  bind_ukf_measurements(ukf);
  bind_ukf_state(ukf);
}

void bind_depth_odometry_settings(py::module_& m) {
  py::class_<DepthOdometrySettings>(m, "DepthOdometrySettings",
                                    "Translation-only depth odometry settings (docs/estimation.md). Checked on "
                                    "construction (ValueError naming the field).")
      .def(py::init([](int stride_px, int normal_step_px, int max_points, double min_depth_m, double max_depth_m,
                       double max_depth_jump, double min_incidence, double noise_floor_m, double noise_coeff,
                       double huber_k, double gate_sigma, double initial_gate_m, int max_iterations,
                       double convergence_m, int min_inliers, double prior_std_m, double min_information,
                       double normal_consistency, double probe_m, double max_guess_retained) {
             DepthOdometrySettings s;
             s.stride_px = stride_px;
             s.normal_step_px = normal_step_px;
             s.max_points = max_points;
             s.min_depth_m = min_depth_m;
             s.max_depth_m = max_depth_m;
             s.max_depth_jump = max_depth_jump;
             s.min_incidence = min_incidence;
             s.noise_floor_m = noise_floor_m;
             s.noise_coeff = noise_coeff;
             s.huber_k = huber_k;
             s.gate_sigma = gate_sigma;
             s.initial_gate_m = initial_gate_m;
             s.max_iterations = max_iterations;
             s.convergence_m = convergence_m;
             s.min_inliers = min_inliers;
             s.prior_std_m = prior_std_m;
             s.min_information = min_information;
             s.normal_consistency = normal_consistency;
             s.probe_m = probe_m;
             s.max_guess_retained = max_guess_retained;
             s.validate();
             return s;
           }),
           py::arg("stride_px") = 4, py::arg("normal_step_px") = 2, py::arg("max_points") = 5000,
           py::arg("min_depth_m") = 0.3, py::arg("max_depth_m") = 12.0, py::arg("max_depth_jump") = 0.05,
           py::arg("min_incidence") = 0.15, py::arg("noise_floor_m") = 0.005, py::arg("noise_coeff") = 0.003,
           py::arg("huber_k") = 2.0, py::arg("gate_sigma") = 6.0, py::arg("initial_gate_m") = 0.6,
           py::arg("max_iterations") = 8, py::arg("convergence_m") = 1e-4, py::arg("min_inliers") = 40,
           py::arg("prior_std_m") = 0.1, py::arg("min_information") = 1e3, py::arg("normal_consistency") = 0.0,
           py::arg("probe_m") = 0.15, py::arg("max_guess_retained") = 0.25)
      .def_readonly("stride_px", &DepthOdometrySettings::stride_px,
                    "block size: both frames averaged over stride × stride px")
      .def_readonly("normal_step_px", &DepthOdometrySettings::normal_step_px,
                    "normals from the blocks at ± this many blocks")
      .def_readonly("max_points", &DepthOdometrySettings::max_points)
      .def_readonly("min_depth_m", &DepthOdometrySettings::min_depth_m)
      .def_readonly("max_depth_m", &DepthOdometrySettings::max_depth_m)
      .def_readonly("max_depth_jump", &DepthOdometrySettings::max_depth_jump, "discontinuity: |Δz| > this · z")
      .def_readonly("min_incidence", &DepthOdometrySettings::min_incidence, "|cos(normal, ray)| below: grazing")
      .def_readonly("noise_floor_m", &DepthOdometrySettings::noise_floor_m, "σ(z) = floor + coeff z² (m)")
      .def_readonly("noise_coeff", &DepthOdometrySettings::noise_coeff, "1/m")
      .def_readonly("huber_k", &DepthOdometrySettings::huber_k, "Huber threshold on r/σ")
      .def_readonly("gate_sigma", &DepthOdometrySettings::gate_sigma, "outlier gate on r/σ")
      .def_readonly("initial_gate_m", &DepthOdometrySettings::initial_gate_m, "first iteration's gate (m)")
      .def_readonly("max_iterations", &DepthOdometrySettings::max_iterations)
      .def_readonly("convergence_m", &DepthOdometrySettings::convergence_m)
      .def_readonly("min_inliers", &DepthOdometrySettings::min_inliers)
      .def_readonly("prior_std_m", &DepthOdometrySettings::prior_std_m, "prior std around the guess (m)")
      .def_readonly("min_information", &DepthOdometrySettings::min_information,
                    "smallest eigenvalue of Λ for status 'ok' (1/m²)")
      .def_readonly("normal_consistency", &DepthOdometrySettings::normal_consistency,
                    "min |cos| between the ±normal_step and ±1-block normals; 0: no check")
      .def_readonly("probe_m", &DepthOdometrySettings::probe_m,
                    "guess-independence probe: offset of a second solve along the two weakest directions (m); 0: off")
      .def_readonly("max_guess_retained", &DepthOdometrySettings::max_guess_retained,
                    "a probed direction keeping more of the offset than this follows its guess: its information "
                    "is removed");
}

void bind_depth_odometry_result(py::module_& m) {
  py::class_<DepthOdometryResult>(m, "DepthOdometryResult", "One frame pair's translation estimate.")
      .def_property_readonly("status", [](const DepthOdometryResult& r) { return std::string(to_string(r.status)); },
                             "'ok', 'degenerate' (a direction unobserved: it stays at the guess), "
                             "'too_few_points' (delta_p_T is the guess), 'invalid_input'")
      .def_property_readonly("usable", &DepthOdometryResult::usable, "status is 'ok' or 'degenerate'")
      .def_property_readonly("delta_p_T", [](const DepthOdometryResult& r) { return v3(r.delta_p_T); },
                             "body-origin displacement p_1 − p_0, T axes (m)")
      .def_property_readonly("delta_c_T", [](const DepthOdometryResult& r) { return v3(r.delta_c_T); },
                             "camera-origin displacement, T axes (m)")
      .def_property_readonly("information_T", [](const DepthOdometryResult& r) { return mat_np(r.information_T); },
                             "(3, 3) information of the data on delta_p_T (1/m²), T axes")
      .def_property_readonly("covariance_T", [](const DepthOdometryResult& r) { return mat_np(r.covariance_T); },
                             "(3, 3) (information + prior)⁻¹ (m²)")
      .def_property_readonly("information_eigenvalues",
                             [](const DepthOdometryResult& r) { return v3(r.information_eigenvalues); },
                             "eigenvalues of information_T, ascending (1/m²)")
      .def_property_readonly("guess_retained", [](const DepthOdometryResult& r) { return v3(r.guess_retained); },
                             "per eigen-direction of the data's information (ascending), the fraction of the "
                             "probe's offset its result kept: ~0 observed, ~1 the guess; 0 where not probed")
      .def_readonly("probe_removed", &DepthOdometryResult::probe_removed,
                    "directions whose information the guess-independence probe removed (0-2)")
      .def_readonly("n_samples", &DepthOdometryResult::n_samples, "usable frame-0 samples")
      .def_readonly("n_inliers", &DepthOdometryResult::n_inliers, "associated samples inside the gate")
      .def_readonly("iterations", &DepthOdometryResult::iterations)
      .def_readonly("rms_residual_m", &DepthOdometryResult::rms_residual_m, "inlier point-to-plane RMS (m)")
      .def_readonly("time_us", &DepthOdometryResult::time_us, "wall time of the native estimate (µs)");
}

void bind_depth_odometry(py::module_& m) {
  py::class_<DepthOdometry>(m, "DepthOdometry",
                            "Camera translation between two depth frames against the static scene, rotation known "
                            "from the attitudes (projective point-to-plane Gauss–Newton). Buffers prepared once.")
      .def(py::init<const geometry::PinholeIntrinsics&, const geometry::CameraExtrinsics&,
                    const DepthOdometrySettings&>(),
           py::arg("intrinsics"), py::arg("extrinsics"),
           py::arg_v("settings", DepthOdometrySettings(), "DepthOdometrySettings()"))
      .def_property_readonly("settings", &DepthOdometry::settings)
      .def(
          "estimate",
          [](DepthOdometry& self, const py::object& depth0, const py::object& q_TB0, const py::object& depth1,
             const py::object& q_TB1, const py::object& delta_p_T_guess, const py::object& exclude0,
             const py::object& exclude1) {
            const geometry::PinholeIntrinsics& K = self.intrinsics();
            bind::ArrayF32 a0 = bind::map_arg(depth0, "depth0");
            bind::ArrayF32 a1 = bind::map_arg(depth1, "depth1");
            const perception::ImageView v0 = depth_view(a0, K, "depth0"), v1 = depth_view(a1, K, "depth1");
            const PairArgs p = pair_args(q_TB0, q_TB1, delta_p_T_guess, exclude0, exclude1, K);
            py::gil_scoped_release nogil;
            return self.estimate(v0, p.q0, v1, p.q1, p.guess, p.e0, p.e1);
          },
          py::arg("depth0"), py::arg("q_TB0"), py::arg("depth1"), py::arg("q_TB1"),
          py::arg("delta_p_T_guess") = py::make_tuple(0.0, 0.0, 0.0), py::arg("exclude0") = py::none(),
          py::arg("exclude1") = py::none(),
          "Frame 0 → 1: depth maps (H, W) m (0 = invalid) of the camera's size, attitudes q_TB [w, x, y, z] at both "
          "capture times, the expected body displacement (3,) m (prior mean), optional boxes (cx, cy, w, h) px of "
          "moving things to ignore in frame 0 / 1. Returns a DepthOdometryResult (a copy).")
      .def(
          "estimate_next",
          [](DepthOdometry& self, const py::object& depth1, const py::object& q_TB0, const py::object& q_TB1,
             const py::object& delta_p_T_guess, const py::object& exclude0, const py::object& exclude1) {
            const geometry::PinholeIntrinsics& K = self.intrinsics();
            bind::ArrayF32 a1 = bind::map_arg(depth1, "depth1");
            const perception::ImageView v1 = depth_view(a1, K, "depth1");
            const PairArgs p = pair_args(q_TB0, q_TB1, delta_p_T_guess, exclude0, exclude1, K);
            py::gil_scoped_release nogil;
            return self.estimate_next(v1, p.q0, p.q1, p.guess, p.e0, p.e1);
          },
          py::arg("depth1"), py::arg("q_TB0"), py::arg("q_TB1"),
          py::arg("delta_p_T_guess") = py::make_tuple(0.0, 0.0, 0.0), py::arg("exclude0") = py::none(),
          py::arg("exclude1") = py::none(),
          "As estimate, with frame 0 = the depth1 of the previous call (or of set_last): each map is averaged once "
          "in a stream. Status 'invalid_input' before any frame (depth1 is kept for the next call).")
      .def(
          "set_last",
          [](DepthOdometry& self, const py::object& depth) {
            bind::ArrayF32 a = bind::map_arg(depth, "depth");
            const perception::ImageView v = depth_view(a, self.intrinsics(), "depth");
            py::gil_scoped_release nogil;
            self.set_last(v);
          },
          py::arg("depth"), "Keep depth (H, W) m as the next estimate_next's frame 0 without estimating.");
}

void bind_ukf_timing(py::module_& m) {
  m.def(
      "time_ukf",
      [](const UkfSettings& s, int repeats) {
        UkfTiming t;
        {
          py::gil_scoped_release release;
          t = time_ukf(s, repeats);
        }
        py::dict d;
        d["predict_us"] = t.predict_us;
        d["update_us"] = t.update_us;
        d["attitude_update_us"] = t.attitude_update_us;
        d["delayed_update_us"] = t.delayed_update_us;
        return d;
      },
      py::arg("settings"), py::arg("repeats") = 2000,
      "Native medians (µs) of predict, on-time vision update, attitude update and a 40 ms delayed vision update.");
}

void bind_chi2_quantile(py::module_& m) {
  m.def("chi2_quantile", &chi2_quantile, py::arg("p"), py::arg("dof"),
        "χ² quantile (exact for 3 dof, Wilson–Hilferty otherwise).");
}

}  // namespace

void bind_estimation(py::module_& m) {
  bind_state_layout(m);
  bind_vision_noise_model(m);
  bind_ukf_status(m);
  bind_ukf_settings(m);
  bind_ukf(m);
  bind_depth_odometry_settings(m);
  bind_depth_odometry_result(m);
  bind_depth_odometry(m);
  bind_ukf_timing(m);
  bind_chi2_quantile(m);
}
