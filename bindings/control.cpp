#include <cmath>
#include <limits>
#include <string>

#include "common.hpp"
#include "nova/control/cbf.hpp"
#include "nova/control/nmpc.hpp"
#include "nova/control/qp.hpp"
#include "nova/control/quadrotor.hpp"
#include "nova/control/reference.hpp"

namespace py = pybind11;
using namespace nova;
using namespace nova::control;
using nova::bind::rows;
using nova::bind::to_numpy;
using nova::bind::vec;

namespace {

using RowMatXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

template <typename V>
py::array_t<double> np1(const V& v) {
  return to_numpy(v.transpose(), true);
}

PointsT obstacles_arg(const py::object& obj) {
  if (obj.is_none()) return PointsT(0, 3);
  bind::ArrayF64 a = bind::as_f64(obj, "obstacles_T");
  if (a.size() == 0) return PointsT(0, 3);
  auto [p, single] = rows<3>(obj, "obstacles_T");
  (void)single;
  return p;
}

TrajX reference_arg(const py::object& obj, int N) {
  auto [r, single] = rows<kNx>(obj, "reference");
  if (!single && r.rows() != N + 1 && r.rows() != 1)
    throw py::value_error("reference must have shape (13,) or (N+1, 13) = (" + std::to_string(N + 1) +
                          ", 13), got (" + std::to_string(r.rows()) + ", 13)");
  return r;
}

double pixel_arg(const py::object& px) {
  if (px.is_none()) return std::numeric_limits<double>::quiet_NaN();
  const double v = px.cast<double>();
  if (!std::isfinite(v)) throw py::value_error("pixel_x must be finite or None, got " + std::to_string(v));
  return v;
}

RowMatXd matrix_arg(const py::object& obj, const char* name, Eigen::Index r, Eigen::Index c) {
  bind::ArrayF64 a = bind::as_f64(obj, name, false);
  if (a.ndim() != 2 || a.shape(0) != r || a.shape(1) != c)
    throw py::value_error(std::string(name) + " must have shape (" + std::to_string(r) + ", " + std::to_string(c) +
                          "), got " + bind::shape_str(a));
  return Eigen::Map<const RowMatXd>(a.data(), r, c);
}

Eigen::VectorXd vector_arg(const py::object& obj, const char* name, Eigen::Index n, bool finite) {
  bind::ArrayF64 a = bind::as_f64(obj, name, false);
  if (a.ndim() != 1 || a.shape(0) != n)
    throw py::value_error(std::string(name) + " must have shape (" + std::to_string(n) + ",), got " +
                          bind::shape_str(a));
  Eigen::VectorXd v = Eigen::Map<const Eigen::VectorXd>(a.data(), n);
  for (Eigen::Index i = 0; i < n; ++i) {
    if (std::isnan(v[i]) || (finite && !std::isfinite(v[i])))
      throw py::value_error(std::string(name) + " holds " + (finite ? "a non-finite" : "a NaN") +
                            " value at index " + std::to_string(i));
  }
  return v;
}

void bind_quadrotor_params(py::module_& m) {
  py::class_<QuadrotorParams>(m, "QuadrotorParams",
                              "Quadrotor constants (SI): thrust per motor k_tau·u², drag torque k_mu·u², X layout.")
      .def(py::init([](double mass, double k_tau, double k_mu, double arm_length, const py::object& inertia,
                       double gravity, double u_min, double u_max, double drag_xy, double drag_z) {
             QuadrotorParams P;
             P.mass = mass;
             P.k_tau = k_tau;
             P.k_mu = k_mu;
             P.arm_length = arm_length;
             P.inertia = vec<3>(inertia, "inertia");
             P.gravity = gravity;
             P.u_min = u_min;
             P.u_max = u_max;
             P.drag_xy = drag_xy;
             P.drag_z = drag_z;
             P.validate();
             return P;
           }),
           py::arg("mass") = 1.3, py::arg("k_tau") = 0.1993, py::arg("k_mu") = 0.1993 * 0.016,
           py::arg("arm_length") = 0.125, py::arg("inertia") = py::make_tuple(0.010, 0.010, 0.018),
           py::arg("gravity") = 9.81, py::arg("u_min") = 0.05, py::arg("u_max") = 8.0, py::arg("drag_xy") = 0.0,
           py::arg("drag_z") = 0.0)
      .def_readonly("mass", &QuadrotorParams::mass)
      .def_readonly("k_tau", &QuadrotorParams::k_tau)
      .def_readonly("k_mu", &QuadrotorParams::k_mu)
      .def_readonly("arm_length", &QuadrotorParams::arm_length)
      .def_property_readonly("inertia", [](const QuadrotorParams& P) { return np1(P.inertia); })
      .def_readonly("gravity", &QuadrotorParams::gravity)
      .def_readonly("u_min", &QuadrotorParams::u_min)
      .def_readonly("u_max", &QuadrotorParams::u_max)
      .def_readonly("drag_xy", &QuadrotorParams::drag_xy, "rotor drag per unit mass along body x, y (1/s)")
      .def_readonly("drag_z", &QuadrotorParams::drag_z, "rotor drag per unit mass along body z (1/s)")
      .def_property_readonly("hover_input", &QuadrotorParams::hover_input, "sqrt(m g / (4 k_tau))")
      .def_property_readonly("max_thrust", &QuadrotorParams::max_thrust, "4 k_tau u_max² (N)");
}

void bind_nmpc_settings(py::module_& m) {
  py::class_<NmpcSettings>(m, "NmpcSettings", "NMPC settings (seed weights by default); validated by Nmpc().")
      .def(py::init([](const QuadrotorParams& model, int horizon, double dt, const py::object& Qx,
                       const py::object& Qu, double Q_orbit, double v_max, double omega_max, double cbf_lambda,
                       double cbf_radius, double slack_weight, double state_bound_weight, const std::string& u_ref,
                       int max_iterations, double step_tol, int max_obstacles, double shift_s,
                       int qp_max_iterations, int line_search_steps, double tilt_max, bool multiple_shooting,
                       double gap_weight, const std::string& cbf_form) {
             NmpcSettings s;
             s.model = model;
             s.horizon = horizon;
             s.dt = dt;
             s.Qx = vec<kNx>(Qx, "Qx");
             s.Qu = vec<kNu>(Qu, "Qu");
             s.Q_orbit = Q_orbit;
             s.v_max = v_max;
             s.omega_max = omega_max;
             s.cbf_lambda = cbf_lambda;
             s.cbf_radius = cbf_radius;
             s.slack_weight = slack_weight;
             s.state_bound_weight = state_bound_weight;
             if (u_ref == "hover") s.u_ref = InputReference::Hover;
             else if (u_ref == "zero") s.u_ref = InputReference::Zero;
             else throw py::value_error("u_ref must be 'hover' or 'zero', got '" + u_ref + "'");
             s.max_iterations = max_iterations;
             s.step_tol = step_tol;
             s.max_obstacles = max_obstacles;
             s.shift_s = shift_s;
             s.qp.max_iterations = qp_max_iterations;
             s.line_search_steps = line_search_steps;
             s.tilt_max = tilt_max;
             s.multiple_shooting = multiple_shooting;
             s.gap_weight = gap_weight;
             if (cbf_form == "hocbf") s.cbf_form = CbfForm::Hocbf;
             else if (cbf_form == "cone") s.cbf_form = CbfForm::Cone;
             else throw py::value_error("cbf_form must be 'hocbf' or 'cone', got '" + cbf_form + "'");
             s.validate();
             return s;
           }),
           py::arg_v("model", QuadrotorParams{}, "QuadrotorParams()"), py::arg("horizon") = 10, py::arg("dt") = 0.2,
           py::arg("Qx") = py::make_tuple(150, 100, 150, 15, 15, 15, 50, 15, 15, 50, 5, 5, 5),
           py::arg("Qu") = py::make_tuple(1, 1, 1, 1), py::arg("Q_orbit") = 20.0, py::arg("v_max") = 25.0,
           py::arg("omega_max") = 40.0, py::arg("cbf_lambda") = 2.0, py::arg("cbf_radius") = 1.0,
           py::arg("slack_weight") = 100.0, py::arg("state_bound_weight") = 1e5, py::arg("u_ref") = "zero",
           py::arg("max_iterations") = 1, py::arg("step_tol") = 1e-8, py::arg("max_obstacles") = 10,
           py::arg("shift_s") = 0.02, py::arg("qp_max_iterations") = 2000,
           py::arg("line_search_steps") = 8, py::arg("tilt_max") = 3.141592653589793,
           py::arg("multiple_shooting") = true, py::arg("gap_weight") = 1e3, py::arg("cbf_form") = "hocbf")
      .def_readonly("model", &NmpcSettings::model)
      .def_readonly("horizon", &NmpcSettings::horizon)
      .def_readonly("dt", &NmpcSettings::dt)
      .def_property_readonly("Qx", [](const NmpcSettings& s) { return np1(s.Qx); })
      .def_property_readonly("Qu", [](const NmpcSettings& s) { return np1(s.Qu); })
      .def_readonly("Q_orbit", &NmpcSettings::Q_orbit)
      .def_readonly("v_max", &NmpcSettings::v_max)
      .def_readonly("omega_max", &NmpcSettings::omega_max)
      .def_readonly("cbf_lambda", &NmpcSettings::cbf_lambda)
      .def_readonly("cbf_radius", &NmpcSettings::cbf_radius)
      .def_property_readonly("cbf_form", [](const NmpcSettings& s) { return to_string(s.cbf_form); })
      .def_readonly("slack_weight", &NmpcSettings::slack_weight)
      .def_readonly("state_bound_weight", &NmpcSettings::state_bound_weight)
      .def_property_readonly("u_ref",
                             [](const NmpcSettings& s) { return s.u_ref == InputReference::Hover ? "hover" : "zero"; })
      .def_readonly("max_iterations", &NmpcSettings::max_iterations)
      .def_readonly("step_tol", &NmpcSettings::step_tol)
      .def_readonly("max_obstacles", &NmpcSettings::max_obstacles)
      .def_readonly("shift_s", &NmpcSettings::shift_s)
      .def_property_readonly("qp_max_iterations", [](const NmpcSettings& s) { return s.qp.max_iterations; })
      .def_readonly("line_search_steps", &NmpcSettings::line_search_steps)
      .def_readonly("tilt_max", &NmpcSettings::tilt_max, "Largest body-z angle from vertical (rad; pi: no limit).")
      .def_readonly("multiple_shooting", &NmpcSettings::multiple_shooting)
      .def_readonly("gap_weight", &NmpcSettings::gap_weight);
}

void bind_nmpc_result(py::module_& m) {
  py::class_<NmpcResult>(m, "NmpcResult", "One NMPC step: input, prediction, solver report, flight command.")
      .def_property_readonly("u0", [](const NmpcResult& r) { return np1(r.u0); }, "First motor input (4,).")
      .def_property_readonly("X", [](const NmpcResult& r) { return to_numpy(r.X, false); },
                             "Predicted states (N+1, 13) = [p_T, v_T, q_TB wxyz, ω_B].")
      .def_property_readonly("U", [](const NmpcResult& r) { return to_numpy(r.U, false); }, "Inputs (N, 4).")
      .def_property_readonly("status", [](const NmpcResult& r) { return std::string(to_string(r.status)); },
                             "'success', 'qp_max_iterations', 'qp_infeasible', 'qp_failed' or 'non_finite'.")
      .def_readonly("ok", &NmpcResult::ok, "status == 'success'; otherwise the command is the hover fallback.")
      .def_readonly("iterations", &NmpcResult::iterations, "SQP iterations.")
      .def_readonly("qp_iterations", &NmpcResult::qp_iterations, "Active-set iterations (all SQP iterations).")
      .def_readonly("solve_time_us", &NmpcResult::solve_time_us, "Wall time inside the C++ solve (µs).")
      .def_readonly("solve_cpu_us", &NmpcResult::solve_cpu_us,
                    "Process CPU time of the C++ solve (µs); differs from the wall time when the OS preempts.")
      .def_readonly("max_slack", &NmpcResult::max_slack, "Largest CBF violation max(0, −c) of the last QP.")
      .def_readonly("cost", &NmpcResult::cost, "Merit (objective with the L1 penalties) of the prediction.")
      .def_readonly("step_length", &NmpcResult::step_length, "Line-search step of the last SQP iteration.")
      .def_readonly("max_gap", &NmpcResult::max_gap,
                    "Largest dynamics gap |RK4(x_k, u_k) − x_{k+1}|∞ of the predicted nodes (0 in single shooting).")
      .def_readonly("max_bound_violation", &NmpcResult::max_bound_violation,
                    "Largest excess of the predicted nodes over the velocity / rate boxes (m/s or rad/s) or below the "
                    "floor (m).")
      .def_readonly("max_tilt", &NmpcResult::max_tilt, "Largest body-z angle from vertical on nodes 1..N (rad).")
      .def_readonly("thrust_N", &NmpcResult::thrust_N, "Collective thrust k_tau Σ u0² (N).")
      .def_readonly("thrust_normalized", &NmpcResult::thrust_normalized, "thrust_N / max_thrust in [0, 1].")
      .def_property_readonly("body_rates", [](const NmpcResult& r) { return np1(r.body_rates); },
                             "Body-rate command (rad/s): ω_B of the predicted node x_1.")
      .def("__repr__", [](const NmpcResult& r) {
        return "NmpcResult(status='" + std::string(to_string(r.status)) + "', iterations=" +
               std::to_string(r.iterations) + ", solve_time_us=" + std::to_string(r.solve_time_us) +
               ", max_slack=" + std::to_string(r.max_slack) + ")";
      });
}

void bind_nmpc(py::module_& m) {
  py::class_<Nmpc>(m, "Nmpc", "SQP-RTI NMPC with soft HOCBF obstacle rows (dual active-set QP, no allocation).")
      .def(py::init<const NmpcSettings&>(), py::arg("settings"))
      .def(
          "solve",
          [](Nmpc& self, const py::object& x0, const py::object& reference, const py::object& obstacles_T,
             const py::object& obstacle_velocities_T) {
            const StateVec x = vec<kNx>(x0, "x0");
            const TrajX ref = reference_arg(reference, self.settings().horizon);
            const PointsT obs = obstacles_arg(obstacles_T);
            if (obs.rows() > self.settings().max_obstacles)
              throw py::value_error("obstacles_T has " + std::to_string(obs.rows()) + " points, at most " +
                                    std::to_string(self.settings().max_obstacles) + " (max_obstacles) allowed");
            PointsT vel(0, 3);
            if (!obstacle_velocities_T.is_none()) {
              auto [w, single] = rows<3>(obstacle_velocities_T, "obstacle_velocities_T");
              if (single) {
                vel = w.replicate(obs.rows(), 1);  // one velocity for every point (a static world)
              } else if (w.rows() != obs.rows()) {
                throw py::value_error("obstacle_velocities_T must have shape (3,) or (K, 3) with K = " +
                                      std::to_string(obs.rows()) + " (the obstacle points), got (" +
                                      std::to_string(w.rows()) + ", 3)");
              } else {
                vel = w;
              }
            }
            const double qn = x.segment<4>(kIq).norm();
            if (!(qn > 1e-6)) throw py::value_error("x0[6:10] (q_TB, [w, x, y, z]) must be a non-zero quaternion");
            // The arguments are Eigen copies: the solve runs without the GIL, so that the runtime's other threads
            // (perception's Python parts, the links) run beside it. The solver itself is not thread-safe: one
            // Nmpc is solved by one thread at a time (the pipeline's lock).
            py::gil_scoped_release nogil;
            return self.solve(x, ref, obs, vel);
          },
          py::arg("x0"), py::arg("reference"), py::arg("obstacles_T") = py::none(),
          py::arg("obstacle_velocities_T") = py::none(),
          "One control step. x0 (13,) = [p_T, v_T, q_TB wxyz, ω_B]; reference (13,) or (N+1, 13); obstacles_T "
          "(K, 3) points in T (K ≤ max_obstacles) or None; obstacle_velocities_T (K, 3) or (3,) (one for all "
          "points) their velocities in T, or None (static in T). A point static in the world moves in T at "
          "−v_target.")
      .def(
          "set_floor",
          [](Nmpc& self, double z_min) {
            if (std::isnan(z_min) || z_min == std::numeric_limits<double>::infinity())
              throw py::value_error("floor z_min must be finite or -inf (off), got " + std::to_string(z_min));
            self.set_floor(z_min);
          },
          py::arg("z_min"),
          "Soft floor p_z >= z_min (m, in T) on the predicted nodes from the next solve on, weighted like the "
          "velocity box; -inf (the default) turns it off.")
      .def_property_readonly("floor", &Nmpc::floor, "The floor z_min (m, in T; -inf: off).")
      .def(
          "set_orbit_weight",
          [](Nmpc& self, double q_orbit) {
            if (!std::isfinite(q_orbit) || q_orbit < 0.0)
              throw py::value_error("Q_orbit must be finite and >= 0, got " + std::to_string(q_orbit));
            self.set_orbit_weight(q_orbit);
          },
          py::arg("q_orbit"), "The orbit weight Q_o on (v_y^B)² from the next solve on.")
      .def_property_readonly("orbit_weight", &Nmpc::orbit_weight, "The orbit weight Q_o in use.")
      .def(
          "set_mass",
          [](Nmpc& self, double mass_kg) {
            if (!std::isfinite(mass_kg) || mass_kg <= 0.0)
              throw py::value_error("mass must be finite and > 0 kg, got " + std::to_string(mass_kg));
            self.set_mass(mass_kg);
          },
          py::arg("mass_kg"),
          "The model's mass (kg) from the next solve on: the hover-thrust estimate's effective mass θ̂·T_max/g "
          "(the thrust command stays in the model's newtons); ū follows when u_ref is hover.")
      .def_property_readonly("mass", &Nmpc::mass, "The model's mass in use (kg).")
      .def(
          "set_air_velocity",
          [](Nmpc& self, const py::object& c_T, const py::object& rate) {
            self.set_air_velocity(vec<3>(c_T, "c_T"),
                                  rate.is_none() ? Eigen::Vector3d::Zero() : vec<3>(rate, "rate"));
          },
          py::arg("c_T"), py::arg("rate") = py::none(),
          "The velocity of T's origin through the air (m/s, T axes) that the model's rotor drag acts on, from the "
          "next solve on, changing at `rate` (m/s²; None: constant) over the horizon; nothing changes without drag "
          "in the model.")
      .def_property_readonly(
          "air_velocity", [](const Nmpc& self) { return np1(self.air_velocity()); }, "The air velocity c in use.")
      .def(
          "set_drag",
          [](Nmpc& self, double drag_xy, double drag_z) {
            if (!(std::isfinite(drag_xy) && drag_xy >= 0.0 && std::isfinite(drag_z) && drag_z >= 0.0))
              throw py::value_error("rotor drag must be finite and >= 0 (1/s), got drag_xy=" + std::to_string(drag_xy) +
                                    ", drag_z=" + std::to_string(drag_z));
            self.set_drag(drag_xy, drag_z);
          },
          py::arg("drag_xy"), py::arg("drag_z"),
          "The model's rotor drag (1/s per unit mass along body x = y, and z) from the next solve on.")
      .def_property_readonly(
          "drag", [](const Nmpc& self) { return py::make_tuple(self.settings().model.drag_xy, self.settings().model.drag_z); },
          "The model's rotor drag in use (drag_xy, drag_z), 1/s.")
      .def_property_readonly(
          "air_velocity_rate", [](const Nmpc& self) { return np1(self.air_velocity_rate()); },
          "The air velocity's rate over the horizon in use (m/s²).")
      .def("reset", &Nmpc::reset, "Forget the warm start.")
      .def(
          "set_warm_start",
          [](Nmpc& self, const py::object& U) {
            auto [u, single] = rows<kNu>(U, "U");
            (void)single;
            self.set_warm_start(u);
          },
          py::arg("U"), "Replace the warm-start inputs (N, 4).")
      .def_property_readonly("settings", &Nmpc::settings)
      .def_property_readonly("u_ref", [](const Nmpc& self) { return np1(self.u_ref()); }, "ū used in the cost.");
}

/// ReferenceSettings, ReferenceGenerator and the one-shot make_reference.
void bind_reference(py::module_& m) {
  py::class_<ReferenceSettings>(m, "ReferenceSettings", "Reference generation: d_safe, ramp, vertical offset.")
      .def(py::init([](double d_safe, double ramp_s, double vertical_offset, double fx, double cx, int horizon,
                       double dt) {
             ReferenceSettings s{d_safe, ramp_s, vertical_offset, fx, cx, horizon, dt};
             s.validate();
             return s;
           }),
           py::arg("d_safe") = 6.0, py::arg("ramp_s") = 1.0, py::arg("vertical_offset") = 0.0,
           py::arg("fx") = 325.2, py::arg("cx") = 323.1, py::arg("horizon") = 10, py::arg("dt") = 0.2)
      .def_readonly("d_safe", &ReferenceSettings::d_safe)
      .def_readonly("ramp_s", &ReferenceSettings::ramp_s)
      .def_readonly("vertical_offset", &ReferenceSettings::vertical_offset)
      .def_readonly("fx", &ReferenceSettings::fx)
      .def_readonly("cx", &ReferenceSettings::cx)
      .def_readonly("horizon", &ReferenceSettings::horizon)
      .def_readonly("dt", &ReferenceSettings::dt);

  py::class_<ReferenceGenerator>(m, "ReferenceGenerator", "Stateful reference generator (keeps its settings).")
      .def(py::init<const ReferenceSettings&>(), py::arg("settings"))
      .def(
          "generate",
          [](ReferenceGenerator& self, const py::object& p_T, const py::object& q_TB, double t_since_start,
             const py::object& pixel_x, const py::object& a_dist_T, double extra_height, double yaw_offset,
             const py::object& goal_direction) {
            const Eigen::Vector3d a = a_dist_T.is_none() ? Eigen::Vector3d::Zero() : vec<3>(a_dist_T, "a_dist_T");
            const Eigen::Vector2d g =
                goal_direction.is_none() ? Eigen::Vector2d::Zero() : vec<2>(goal_direction, "goal_direction");
            return to_numpy(self.generate(vec<3>(p_T, "p_T"), vec<4>(q_TB, "q_TB"), pixel_arg(pixel_x),
                                          t_since_start, a, extra_height, yaw_offset, g),
                            false);
          },
          py::arg("p_T"), py::arg("q_TB"), py::arg("t_since_start"), py::arg("pixel_x") = py::none(),
          py::arg("a_dist_T") = py::none(), py::arg("extra_height") = 0.0, py::arg("yaw_offset") = 0.0,
          py::arg("goal_direction") = py::none(),
          "Reference (N+1, 13) from the robot position p_T (m), attitude q_TB [w, x, y, z], time since the start "
          "of the approach (s) and the target's pixel column x (px; None: line-of-sight yaw). a_dist_T (m/s², T; "
          "None: zero): relative acceleration the NMPC's model lacks, fed forward over the horizon "
          "(p̄_k −= ½ a t_k², v̄_k = −a t_k, q̄ tilted along −a − g). extra_height (m) is added to the vertical "
          "offset, yaw_offset (rad) to the yaw reference. goal_direction (2, T; None or zero: the line of sight): "
          "the goal's horizontal bearing from the target, at d_safe.")
      .def_property_readonly("settings", &ReferenceGenerator::settings);

  m.def(
      "make_reference",
      [](const py::object& p_T, const py::object& q_TB, double t_since_start, double d_safe, double ramp_s,
         double vertical_offset, const py::object& pixel_x, double fx, double cx, int horizon, double dt,
         const py::object& a_dist_T, double extra_height, double yaw_offset, const py::object& goal_direction) {
        ReferenceSettings s{d_safe, ramp_s, vertical_offset, fx, cx, horizon, dt};
        s.validate();
        const Eigen::Vector3d a = a_dist_T.is_none() ? Eigen::Vector3d::Zero() : vec<3>(a_dist_T, "a_dist_T");
        const Eigen::Vector2d g =
            goal_direction.is_none() ? Eigen::Vector2d::Zero() : vec<2>(goal_direction, "goal_direction");
        RefMatrix out;
        make_reference(vec<3>(p_T, "p_T"), vec<4>(q_TB, "q_TB"), pixel_arg(pixel_x), t_since_start, s, out, a,
                       extra_height, yaw_offset, g);
        return to_numpy(out, false);
      },
      py::arg("p_T"), py::arg("q_TB"), py::arg("t_since_start"), py::arg("d_safe") = 6.0, py::arg("ramp_s") = 1.0,
      py::arg("vertical_offset") = 0.0, py::arg("pixel_x") = py::none(), py::arg("fx") = 325.2,
      py::arg("cx") = 323.1, py::arg("horizon") = 10, py::arg("dt") = 0.2, py::arg("a_dist_T") = py::none(),
      py::arg("extra_height") = 0.0, py::arg("yaw_offset") = 0.0, py::arg("goal_direction") = py::none(),
      "Reference (N+1, 13): goal at horizontal distance d_safe on the line of sight (or along goal_direction, "
      "2 in T, when given and non-zero), ramp α(t), yaw-only q̄ (tilted and shifted over the horizon by the "
      "disturbance feed-forward a_dist_T, see ReferenceGenerator), yaw_offset (rad) added to ψ̄.");
}

/// The 13-state model: f(x, u), one RK4 step and its sensitivities.
void bind_dynamics(py::module_& m) {
  m.def(
      "quadrotor_dynamics",
      [](const py::object& x, const py::object& u, const QuadrotorParams& P) {
        return np1(quadrotor_dynamics(vec<kNx>(x, "x"), vec<kNu>(u, "u"), P));
      },
      py::arg("x"), py::arg("u"), py::arg("params"), "ẋ = f(x, u) of the 13-state model (13,).");
  m.def(
      "rk4_step",
      [](const py::object& x, const py::object& u, double dt, const QuadrotorParams& P) {
        if (!(std::isfinite(dt) && dt > 0)) throw py::value_error("dt must be finite and > 0 s");
        return np1(rk4_step(vec<kNx>(x, "x"), vec<kNu>(u, "u"), dt, P));
      },
      py::arg("x"), py::arg("u"), py::arg("dt"), py::arg("params"),
      "One RK4 step of length dt (s), u held; the quaternion is not renormalised.");
  m.def(
      "rk4_step_sensitivities",
      [](const py::object& x, const py::object& u, double dt, const QuadrotorParams& P) {
        if (!(std::isfinite(dt) && dt > 0)) throw py::value_error("dt must be finite and > 0 s");
        StateVec xn;
        MatA A;
        MatB B;
        rk4_step_sensitivities(vec<kNx>(x, "x"), vec<kNu>(u, "u"), dt, P, xn, A, B);
        return py::make_tuple(np1(xn), to_numpy(A, false), to_numpy(B, false));
      },
      py::arg("x"), py::arg("u"), py::arg("dt"), py::arg("params"), "(x_next, A = ∂x⁺/∂x, B = ∂x⁺/∂u).");
}

/// A barrier's terms as a dict (h, h_dot, h_ddot, c, J_c_x, J_c_u).
py::dict cbf_dict(CbfForm form, const py::object& x, const py::object& u, const py::object& s_T,
                  const QuadrotorParams& P, double lambda, double radius, const py::object& w_T) {
  StateVec cx;
  InputVec cu;
  const Eigen::Vector3d w = w_T.is_none() ? Eigen::Vector3d::Zero() : vec<3>(w_T, "w_T");
  const CbfTerms t =
      cbf_terms(form, vec<kNx>(x, "x"), vec<kNu>(u, "u"), vec<3>(s_T, "s_T"), P, lambda, radius, &cx, &cu, w);
  py::dict d;
  d["h"] = t.h;
  d["h_dot"] = t.h_dot;
  d["h_ddot"] = t.h_ddot;
  d["c"] = t.c;
  d["J_c_x"] = np1(cx);
  d["J_c_u"] = np1(cu);
  return d;
}

void bind_hocbf(py::module_& m) {
  m.def(
      "hocbf",
      [](const py::object& x, const py::object& u, const py::object& s_T, const QuadrotorParams& P, double lambda,
         double radius, const py::object& w_T) { return cbf_dict(CbfForm::Hocbf, x, u, s_T, P, lambda, radius, w_T); },
      py::arg("x"), py::arg("u"), py::arg("s_T"), py::arg("params"), py::arg("cbf_lambda") = 2.0,
      py::arg("radius") = 1.0, py::arg("w_T") = py::none(),
      "HOCBF terms h, ḣ, ḧ, c = ḧ + 2λḣ + λ²h and ∂c/∂x, ∂c/∂u; w_T is the point's velocity in T (None: 0).");
  m.def(
      "cone_cbf",
      [](const py::object& x, const py::object& u, const py::object& s_T, const QuadrotorParams& P, double lambda,
         double radius, const py::object& w_T) { return cbf_dict(CbfForm::Cone, x, u, s_T, P, lambda, radius, w_T); },
      py::arg("x"), py::arg("u"), py::arg("s_T"), py::arg("params"), py::arg("cbf_lambda") = 2.0,
      py::arg("radius") = 1.0, py::arg("w_T") = py::none(),
      "Collision-cone barrier terms h = d·v' + ν ρ, ḣ, c = ḣ + λh and ∂c/∂x, ∂c/∂u (cbf.hpp; h_ddot is 0); w_T is "
      "the point's velocity in T (None: 0).");
}

/// solve_qp: the dense QP solver on numpy data.
void bind_qp(py::module_& m) {
  m.def(
      "solve_qp",
      [](const py::object& H, const py::object& g, const py::object& lb, const py::object& ub, const py::object& C,
         const py::object& cl, const py::object& cu, const py::object& rho, int max_iterations) {
        bind::ArrayF64 ga = bind::as_f64(g, "g");
        if (ga.ndim() != 1 || ga.size() < 1)
          throw py::value_error("g must have shape (n,) with n >= 1, got " + bind::shape_str(ga));
        const Eigen::Index n = ga.shape(0);
        const Eigen::VectorXd gv = Eigen::Map<const Eigen::VectorXd>(ga.data(), n);
        const RowMatXd Hm = matrix_arg(H, "H", n, n);
        bind::ArrayF64 Ca = bind::as_f64(C, "C");
        const Eigen::Index m = Ca.ndim() == 2 ? Ca.shape(0) : 0;
        if (Ca.size() != 0 && (Ca.ndim() != 2 || Ca.shape(1) != n))
          throw py::value_error("C must have shape (m, " + std::to_string(n) + "), got " + bind::shape_str(Ca));
        QpSettings st;
        st.max_iterations = max_iterations;
        DenseQpSolver solver(static_cast<int>(n), static_cast<int>(m), st);
        QpProblem qp = solver.make_problem();
        qp.H = Hm;
        qp.g = gv;
        qp.lb = vector_arg(lb, "lb", n, false);
        qp.ub = vector_arg(ub, "ub", n, false);
        qp.m = static_cast<int>(m);
        if (m > 0) {
          qp.C = matrix_arg(C, "C", m, n);
          qp.cl = vector_arg(cl, "cl", m, false);
          qp.cu = vector_arg(cu, "cu", m, false);
          qp.rho = vector_arg(rho, "rho", m, false);
        }
        const QpResult& r = solver.solve(qp);
        py::dict d;
        d["z"] = np1(r.z);
        d["y_box"] = np1(r.y_box);
        d["y_row"] = np1(Eigen::VectorXd(r.y_row.head(m)));
        d["status"] = std::string(to_string(r.status));
        d["iterations"] = r.iterations;
        d["objective"] = r.objective;
        return d;
      },
      py::arg("H"), py::arg("g"), py::arg("lb"), py::arg("ub"), py::arg("C"), py::arg("cl"), py::arg("cu"),
      py::arg("rho"), py::arg("max_iterations") = 2000,
      "Dense QP min ½zᵀHz + gᵀz + Σ rho_i·dist(C_i z, [cl_i, cu_i]) s.t. lb ≤ z ≤ ub (rho = inf: hard row; "
      "bounds may be ±inf). Returns z, multipliers (Hz + g − y_box − Cᵀy_row = 0), status, iterations.");
}

}  // namespace

void bind_control(py::module_& m) {
  bind_quadrotor_params(m);
  bind_nmpc_settings(m);
  bind_nmpc_result(m);
  bind_nmpc(m);
  bind_reference(m);
  bind_dynamics(m);
  bind_hocbf(m);
  bind_qp(m);
}
