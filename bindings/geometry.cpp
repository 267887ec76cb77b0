#include "common.hpp"
#include "nova/geometry/camera.hpp"
#include "nova/geometry/frames.hpp"
#include "nova/geometry/quaternion.hpp"

namespace py = pybind11;
using namespace nova;
using namespace nova::geometry;
using nova::bind::rows;
using nova::bind::to_numpy;
using nova::bind::vec;

namespace {

Quat quat_arg(const py::handle& q, const char* name) { return from_wxyz(vec<4>(q, name)); }

py::array_t<double> wxyz(const Quat& q) { return to_numpy(to_wxyz(q).transpose(), true); }

void bind_pinhole_intrinsics(py::module_& m) {
  py::class_<PinholeIntrinsics>(m, "PinholeIntrinsics", "Pinhole intrinsics (px) and image size.")
      .def(py::init([](double fx, double fy, double cx, double cy, int width, int height) {
             PinholeIntrinsics K{fx, fy, cx, cy, width, height};
             K.validate();
             return K;
           }),
           py::arg("fx") = 325.2, py::arg("fy") = 430.9, py::arg("cx") = 323.1, py::arg("cy") = 246.9,
           py::arg("width") = 640, py::arg("height") = 480)
      .def_readonly("fx", &PinholeIntrinsics::fx)
      .def_readonly("fy", &PinholeIntrinsics::fy)
      .def_readonly("cx", &PinholeIntrinsics::cx)
      .def_readonly("cy", &PinholeIntrinsics::cy)
      .def_readonly("width", &PinholeIntrinsics::width)
      .def_readonly("height", &PinholeIntrinsics::height)
      .def("__repr__", [](const PinholeIntrinsics& K) {
        return "PinholeIntrinsics(fx=" + std::to_string(K.fx) + ", fy=" + std::to_string(K.fy) +
               ", cx=" + std::to_string(K.cx) + ", cy=" + std::to_string(K.cy) + ", width=" +
               std::to_string(K.width) + ", height=" + std::to_string(K.height) + ")";
      });
}

void bind_camera_extrinsics(py::module_& m) {
  py::class_<CameraExtrinsics>(m, "CameraExtrinsics", "Camera → body extrinsics: p_B = q_BC ⊙ p_C + t_BC.")
      .def(py::init([](const py::object& q_BC, const py::object& t_BC) {
             CameraExtrinsics e;
             e.q_BC = quat_arg(q_BC, "q_BC");
             e.t_BC = vec<3>(t_BC, "t_BC");
             return e;
           }),
           py::arg("q_BC") = py::make_tuple(-0.5, 0.5, -0.5, 0.5),
           py::arg("t_BC") = py::make_tuple(0.061, 0.047, -0.065))
      .def_property_readonly("q_BC", [](const CameraExtrinsics& e) { return wxyz(e.q_BC); },
                             "Rotation camera → body, [w, x, y, z].")
      .def_property_readonly("t_BC", [](const CameraExtrinsics& e) { return to_numpy(e.t_BC.transpose(), true); },
                             "Camera origin in the body frame (m).");
}

/// Quaternions [w, x, y, z]: products, exp / log, Euler angles, yaw-only parts.
void bind_quaternions(py::module_& m) {
  m.def("quat_normalize", [](const py::object& q) { return wxyz(quat_arg(q, "q")); }, py::arg("q"),
        "Unit quaternion [w, x, y, z] from any non-zero [w, x, y, z].");
  m.def("quat_multiply",
        [](const py::object& a, const py::object& b) { return wxyz(quat_arg(a, "a") * quat_arg(b, "b")); },
        py::arg("a"), py::arg("b"), "Hamilton product a ⊗ b of [w, x, y, z] quaternions.");
  m.def("quat_conjugate", [](const py::object& q) { return wxyz(quat_arg(q, "q").conjugate()); }, py::arg("q"),
        "Inverse rotation of a unit quaternion [w, x, y, z].");
  m.def(
      "quat_rotate",
      [](const py::object& q_AB, const py::object& v_B) {
        const Quat q = quat_arg(q_AB, "q_AB");
        auto [v, single] = rows<3>(v_B, "v_B");
        bind::RowMatX3 out(v.rows(), 3);
        for (Eigen::Index i = 0; i < v.rows(); ++i) out.row(i) = (q * Vec3(v.row(i).transpose())).transpose();
        return to_numpy(out, single);
      },
      py::arg("q_AB"), py::arg("v_B"), "Rotate B-vectors into A: q_AB ⊙ v_B; v_B of shape (3,) or (N, 3).");
  m.def("quat_exp", [](const py::object& r) { return wxyz(exp(vec<3>(r, "rotvec"))); }, py::arg("rotvec"),
        "Rotation vector (rad) → unit quaternion [w, x, y, z].");
  m.def("quat_log", [](const py::object& q) { return to_numpy(log(quat_arg(q, "q")).transpose(), true); },
        py::arg("q"), "Unit quaternion [w, x, y, z] → rotation vector (rad), angle in [0, π].");
  m.def("yaw", [](const py::object& q) { return yaw(quat_arg(q, "q_TB")); }, py::arg("q_TB"),
        "Yaw (rad, ZYX) of the attitude q_TB.");
  m.def("pitch", [](const py::object& q) { return pitch(quat_arg(q, "q_TB")); }, py::arg("q_TB"),
        "Pitch (rad, ZYX) of the attitude q_TB.");
  m.def("roll", [](const py::object& q) { return roll(quat_arg(q, "q_TB")); }, py::arg("q_TB"),
        "Roll (rad, ZYX) of the attitude q_TB.");
  m.def(
      "yaw_quat",
      [](double yaw_rad) {
        if (!std::isfinite(yaw_rad)) throw py::value_error("yaw must be finite, got " + std::to_string(yaw_rad));
        return wxyz(yaw_quat(yaw_rad));
      },
      py::arg("yaw"), "Yaw-only quaternion [cos(ψ/2), 0, 0, sin(ψ/2)].");
  m.def("yaw_only", [](const py::object& q) { return wxyz(yaw_only(quat_arg(q, "q"))); }, py::arg("q"),
        "The yaw part of q as a yaw-only quaternion.");
}

/// The pinhole camera: pixels and depth to p_C and back.
void bind_projection(py::module_& m) {
  m.def(
      "back_project",
      [](const PinholeIntrinsics& K, const py::object& pixels, const py::object& depth) {
        auto [px, single] = rows<2>(pixels, "pixels");
        bind::ArrayF64 d = bind::as_f64(depth, "depth");
        Eigen::VectorXd z(px.rows());
        if (d.ndim() == 0 || (d.size() == 1 && px.rows() != 1)) {
          z.setConstant(*d.data());  // a scalar depth is broadcast to every pixel
        } else if (d.ndim() == 1 && d.shape(0) == px.rows()) {
          z = Eigen::Map<const Eigen::VectorXd>(d.data(), px.rows());
        } else {
          throw py::value_error("depth must be a scalar or have shape (N,) with N = " + std::to_string(px.rows()) +
                                " pixels, got " + bind::shape_str(d));
        }
        bind::RowMatX3 out(px.rows(), 3);
        for (Eigen::Index i = 0; i < px.rows(); ++i)
          out.row(i) = back_project(K, px(i, 0), px(i, 1), z(i)).transpose();
        return to_numpy(out, single);
      },
      py::arg("intrinsics"), py::arg("pixels"), py::arg("depth"),
      "p_C = ((x − cx) z / fx, (y − cy) z / fy, z) for pixels (2,) or (N, 2) [x, y] px and depth z (m).");
  m.def(
      "project",
      [](const PinholeIntrinsics& K, const py::object& p_C) {
        auto [p, single] = rows<3>(p_C, "p_C");
        bind::RowMatX2 out(p.rows(), 2);
        for (Eigen::Index i = 0; i < p.rows(); ++i) {
          if (!(p(i, 2) > 0.0))
            throw py::value_error("p_C row " + std::to_string(i) + " has z <= 0: behind the camera");
          out.row(i) = project(K, Vec3(p.row(i).transpose())).transpose();
        }
        return to_numpy(out, single);
      },
      py::arg("intrinsics"), py::arg("p_C"), "Pixel [x, y] of camera-frame points (z > 0), (3,) or (N, 3).");
}

/// Points between the camera, body and target frames.
void bind_frames(py::module_& m) {
  m.def(
      "camera_to_body",
      [](const CameraExtrinsics& e, const py::object& p_C) {
        auto [p, single] = rows<3>(p_C, "p_C");
        bind::RowMatX3 out(p.rows(), 3);
        for (Eigen::Index i = 0; i < p.rows(); ++i)
          out.row(i) = camera_to_body(e, Vec3(p.row(i).transpose())).transpose();
        return to_numpy(out, single);
      },
      py::arg("extrinsics"), py::arg("p_C"), "p_B = q_BC ⊙ p_C + t_BC for (3,) or (N, 3) points.");
  m.def(
      "robot_in_target",
      [](const py::object& q_TB, const py::object& target_B) {
        const Quat q = quat_arg(q_TB, "q_TB");
        auto [p, single] = rows<3>(target_B, "target_B");
        bind::RowMatX3 out(p.rows(), 3);
        for (Eigen::Index i = 0; i < p.rows(); ++i)
          out.row(i) = robot_in_target(q, Vec3(p.row(i).transpose())).transpose();
        return to_numpy(out, single);
      },
      py::arg("q_TB"), py::arg("target_B"),
      "Robot position in the target frame from the target's position in the body frame: p_T = −(q_TB ⊙ p_B).");
}

}  // namespace

void bind_geometry(py::module_& m) {
  bind_pinhole_intrinsics(m);
  bind_camera_extrinsics(m);
  bind_quaternions(m);
  bind_projection(m);
  bind_frames(m);
}
