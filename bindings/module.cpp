#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_geometry(py::module_& m);
void bind_perception(py::module_& m);
void bind_estimation(py::module_& m);
void bind_control(py::module_& m);
#ifdef NOVA_WITH_SIM
void bind_sim(py::module_& m);
#endif

PYBIND11_MODULE(_core, m) {
  m.doc() = "NOVA native core: geometry, perception kernels, estimation and control (C++17, Eigen).";
#ifdef NOVA_VERSION_INFO
  m.attr("__version__") = NOVA_VERSION_INFO;
#endif
  // Capabilities are declared here, never discovered from docstrings: what this build of the native core offers.
  //   "nmpc.obstacle_velocities_T": Nmpc.solve takes each obstacle point's velocity in T (moving CBF points);
  //   "nmpc.set_mass": Nmpc.set_mass replaces the model's mass between solves (the hover-thrust estimate);
  //   "sim": the simulator's kernels (nova._core.sim, the nova_sim library) are built in.
  py::list features;
  features.append("nmpc.obstacle_velocities_T");
  features.append("nmpc.set_mass");
  features.append("nmpc.cbf_cone");
  features.append("nmpc.rotor_drag");
#ifdef NOVA_WITH_SIM
  features.append("sim");
#endif
  m.attr("features") = py::frozenset(features);
  auto geometry = m.def_submodule("geometry", "Frames, quaternions ([w, x, y, z], Hamilton) and the pinhole camera.");
  bind_geometry(geometry);
  auto perception = m.def_submodule("perception", "Perception kernels: histogram target depth, depth completion, TTC obstacle points.");
  bind_perception(perception);
  auto estimation = m.def_submodule("estimation", "Target-centric error-state UKF (IMU + vision + attitude).");
  bind_estimation(estimation);
  auto control = m.def_submodule("control", "Quadrotor model, reference generation and the SQP-RTI NMPC with HOCBFs.");
  bind_control(control);
#ifdef NOVA_WITH_SIM
  auto sim = m.def_submodule("sim", "Simulator geometry: analytic ray casting and exact clearance.");
  bind_sim(sim);
#endif
}
