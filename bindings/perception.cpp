#include <cmath>
#include <limits>
#include <string>

#include "common.hpp"
#include "nova/geometry/quaternion.hpp"
#include "nova/perception/perception.hpp"

namespace py = pybind11;
using namespace nova;
using namespace nova::perception;
using nova::bind::shape_str;
using nova::bind::vec;

namespace {

using nova::bind::ArrayF32;
using nova::bind::map_arg;

ImageView view(const ArrayF32& a) {
  if (a.size() >= (py::ssize_t{1} << 31)) throw py::value_error("maps of 2^31 pixels or more are not supported");
  return ImageView{a.data(), static_cast<int>(a.shape(0)), static_cast<int>(a.shape(1))};
}

PixelBox box_arg(const py::handle& obj) {
  const Eigen::Vector4d b = vec<4>(obj, "box (cx, cy, w, h)");
  if (b(2) < 0.0 || b(3) < 0.0) {
    throw py::value_error("box size must be >= 0 px, got w=" + std::to_string(b(2)) + ", h=" + std::to_string(b(3)));
  }
  return PixelBox{b(0), b(1), b(2), b(3)};
}

HistogramEstimate estimate_arg(const std::string& s) {
  if (s == "bin_mean") return HistogramEstimate::BinMean;
  if (s == "bin_centre" || s == "bin_center") return HistogramEstimate::BinCentre;
  throw py::value_error("estimate must be 'bin_mean' or 'bin_centre', got '" + s + "'");
}
const char* to_string(HistogramEstimate e) { return e == HistogramEstimate::BinMean ? "bin_mean" : "bin_centre"; }

RobustLoss robust_arg(const std::string& s) {
  if (s == "none") return RobustLoss::None;
  if (s == "huber") return RobustLoss::Huber;
  throw py::value_error("robust must be 'none' or 'huber', got '" + s + "'");
}

CorridorCentre corridor_arg(const std::string& s) {
  if (s == "optical_axis") return CorridorCentre::OpticalAxis;
  if (s == "velocity") return CorridorCentre::Velocity;
  if (s == "plan") return CorridorCentre::Plan;
  throw py::value_error("corridor must be 'optical_axis', 'velocity' or 'plan', got '" + s + "'");
}

template <typename T>
T settings_arg(const py::object& obj, const char* type_name) {
  if (obj.is_none()) return T();
  if (!py::isinstance<T>(obj)) {
    throw py::type_error(std::string("settings must be a ") + type_name + " or None, got " +
                         py::str(py::type::of(obj).attr("__name__")).cast<std::string>());
  }
  return obj.cast<T>();
}

py::object opt(bool ok, double v) { return ok ? py::object(py::float_(v)) : py::object(py::none()); }

py::array_t<double> rows3(const std::vector<ObstaclePoint>& pts, Vec3 ObstaclePoint::*member) {
  py::array_t<double> out({static_cast<py::ssize_t>(pts.size()), static_cast<py::ssize_t>(3)});
  double* d = out.mutable_data();
  for (size_t i = 0; i < pts.size(); ++i)
    for (int j = 0; j < 3; ++j) d[3 * i + j] = (pts[i].*member)(j);
  return out;
}

template <typename T, typename F>
py::array_t<T> column(const std::vector<ObstaclePoint>& pts, F f) {
  py::array_t<T> out({static_cast<py::ssize_t>(pts.size())});
  T* d = out.mutable_data();
  for (size_t i = 0; i < pts.size(); ++i) d[i] = f(pts[i]);
  return out;
}

/// CollisionPointSelector.select on numpy arguments (a copy of the result).
ObstaclePoints select_points(CollisionPointSelector& sel, const py::object& depth, const py::object& v_C,
                             const py::object& q_TB, const py::object& p_T) {
  ArrayF32 d = map_arg(depth, "depth");
  const Vec3 v = vec<3>(v_C, "v_C");
  const Quat q = geometry::from_wxyz(vec<4>(q_TB, "q_TB"));
  const Vec3 p = vec<3>(p_T, "p_T");
  py::gil_scoped_release nogil;
  return sel.select(view(d), v, q, p);
}

/// CollisionPointSelector.select with a SelectionScope from numpy arguments (path_T (N, 3) or None).
ObstaclePoints select_points_in_scope(CollisionPointSelector& sel, const py::object& depth, const py::object& v_C,
                                      const py::object& q_TB, const py::object& p_T, const py::object& path_T,
                                      double path_radius_m, double exclude_radius_m, const py::object& min_z_T,
                                      const py::object& exclude_box, double min_z_per_depth2) {
  ArrayF32 d = map_arg(depth, "depth");
  const Vec3 v = vec<3>(v_C, "v_C");
  const Quat q = geometry::from_wxyz(vec<4>(q_TB, "q_TB"));
  const Vec3 p = vec<3>(p_T, "p_T");
  SelectionScope scope;
  if (!path_T.is_none()) {
    const auto path = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(path_T);
    if (!path || path.ndim() != 2 || path.shape(1) != 3) {
      throw py::value_error("path_T must be an (N, 3) array of positions in T (m), got shape " +
                            py::str(py::array(path_T).attr("shape")).cast<std::string>());
    }
    const double* pd = path.data();
    for (py::ssize_t i = 0; i < path.shape(0); ++i) scope.path_T.emplace_back(pd[3 * i], pd[3 * i + 1], pd[3 * i + 2]);
  }
  scope.path_radius_m = path_radius_m;
  scope.exclude_radius_m = exclude_radius_m;
  if (!min_z_T.is_none()) scope.min_z_T = min_z_T.cast<double>();
  scope.min_z_per_depth2 = min_z_per_depth2;
  if (!exclude_box.is_none()) {
    const Vec4 r = vec<4>(exclude_box, "exclude_box");
    scope.exclude_x0 = static_cast<int>(std::floor(r[0]));
    scope.exclude_y0 = static_cast<int>(std::floor(r[1]));
    scope.exclude_x1 = static_cast<int>(std::ceil(r[2]));
    scope.exclude_y1 = static_cast<int>(std::ceil(r[3]));
  }
  try {
    scope.validate();
  } catch (const std::invalid_argument& e) {
    throw py::value_error(e.what());
  }
  py::gil_scoped_release nogil;
  return sel.select(view(d), v, q, p, scope);
}

void bind_histogram_settings(py::module_& m) {
  py::class_<HistogramSettings>(m, "HistogramSettings", "Histogram-mode depth settings (bins start at min_depth_m).")
      .def(py::init([](double bin_m, double min_depth_m, double max_depth_m, const std::string& estimate) {
             HistogramSettings s{bin_m, min_depth_m, max_depth_m, estimate_arg(estimate)};
             s.validate();
             return s;
           }),
           py::arg("bin_m") = 0.15, py::arg("min_depth_m") = 0.3, py::arg("max_depth_m") = 20.0,
           py::arg("estimate") = "bin_mean")
      .def_readonly("bin_m", &HistogramSettings::bin_m)
      .def_readonly("min_depth_m", &HistogramSettings::min_depth_m)
      .def_readonly("max_depth_m", &HistogramSettings::max_depth_m)
      .def_property_readonly("estimate", [](const HistogramSettings& s) { return to_string(s.estimate); })
      .def_property_readonly("bin_count", &HistogramSettings::bin_count);
}

void bind_histogram_depth(py::module_& m) {
  py::class_<DepthEstimate>(m, "HistogramDepth",
                            "A target-depth estimate. `depth_m` is None (never 0 or NaN) when `valid` is False; "
                            "`status` says why: 'ok', 'box_outside' or 'no_valid_pixel'.")
      .def_property_readonly("valid", &DepthEstimate::valid)
      .def_property_readonly("status", [](const DepthEstimate& e) { return to_string(e.status); })
      .def_property_readonly("depth_m", [](const DepthEstimate& e) { return opt(e.valid(), e.depth_m); },
                             "Depth along the optical axis (m), or None.")
      .def_readonly("count", &DepthEstimate::count, "Samples behind the estimate (modal bin for the histogram).")
      .def_readonly("n_valid", &DepthEstimate::n_valid, "Valid samples inside the clipped box.")
      .def_readonly("fraction", &DepthEstimate::fraction, "count / n_valid: confidence of the mode (0 when invalid).")
      .def("__bool__", &DepthEstimate::valid)
      .def("__repr__", [](const DepthEstimate& e) {
        return std::string("HistogramDepth(status='") + to_string(e.status) + "', depth_m=" +
               (e.valid() ? std::to_string(e.depth_m) : std::string("None")) + ", count=" + std::to_string(e.count) +
               ", n_valid=" + std::to_string(e.n_valid) + ", fraction=" + std::to_string(e.fraction) + ")";
      });
}

/// HistogramDepthEstimator and the one-shot histogram_depth.
void bind_histogram_depth_estimator(py::module_& m) {
  py::class_<HistogramDepthEstimator>(m, "HistogramDepthEstimator",
                                      "Histogram-mode depth with a preallocated bin workspace (no allocation per call).")
      .def(py::init<const HistogramSettings&>(), py::arg_v("settings", HistogramSettings(), "HistogramSettings()"))
      .def_property_readonly("settings", &HistogramDepthEstimator::settings)
      .def(
          "estimate",
          [](HistogramDepthEstimator& est, const py::object& depth, const py::object& box) {
            ArrayF32 d = map_arg(depth, "depth");
            const PixelBox b = box_arg(box);
            py::gil_scoped_release nogil;
            return est.estimate(view(d), b);
          },
          py::arg("depth"), py::arg("box"),
          "Modal depth of the valid pixels of depth (H, W) metres inside box (cx, cy, w, h) px.");

  m.def(
      "histogram_depth",
      [](const py::object& depth, const py::object& box, double bin_m, double min_depth_m, double max_depth_m,
         const std::string& estimate) {
        HistogramSettings s{bin_m, min_depth_m, max_depth_m, estimate_arg(estimate)};
        s.validate();
        ArrayF32 d = map_arg(depth, "depth");
        const PixelBox b = box_arg(box);
        HistogramDepthEstimator est(s);
        py::gil_scoped_release nogil;
        return est.estimate(view(d), b);
      },
      py::arg("depth"), py::arg("box"), py::arg("bin_m") = 0.15, py::arg("min_depth_m") = 0.3,
      py::arg("max_depth_m") = 20.0, py::arg("estimate") = "bin_mean",
      "Histogram-mode target depth (seed: histogram-based mode filtering). depth: (H, W) metres (0, negative, NaN, "
      "inf are invalid); box: (cx, cy, w, h) px, clipped to the image. estimate: 'bin_mean' (mean of the modal "
      "bin's samples) or 'bin_centre'.");
}

/// The baselines the histogram is compared with: centre pixel and box mean.
void bind_baseline_depths(py::module_& m) {
  m.def(
      "center_pixel_depth",
      [](const py::object& depth, const py::object& box, double min_depth_m, double max_depth_m) {
        ArrayF32 d = map_arg(depth, "depth");
        return center_pixel_depth(view(d), box_arg(box), min_depth_m, max_depth_m);
      },
      py::arg("depth"), py::arg("box"), py::arg("min_depth_m") = 0.3, py::arg("max_depth_m") = 20.0,
      "Baseline: the depth of the pixel (floor(cx), floor(cy)) at the box centre.");
  m.def(
      "mean_depth",
      [](const py::object& depth, const py::object& box, double min_depth_m, double max_depth_m) {
        ArrayF32 d = map_arg(depth, "depth");
        const PixelBox b = box_arg(box);
        py::gil_scoped_release nogil;
        return mean_depth(view(d), b, min_depth_m, max_depth_m);
      },
      py::arg("depth"), py::arg("box"), py::arg("min_depth_m") = 0.3, py::arg("max_depth_m") = 20.0,
      "Baseline: the mean of the valid depths inside the box.");
}

void bind_speckle_filter(py::module_& m) {
  m.def(
      "speckle_labels",
      [](const py::object& depth, int max_px, double max_diff_m, double min_depth_m, double max_depth_m) {
        ArrayF32 d = map_arg(depth, "depth");
        SpeckleFilter f(SpeckleSettings{max_px, max_diff_m});
        int removed;
        {
          py::gil_scoped_release nogil;
          removed = f.apply(view(d), min_depth_m, max_depth_m);
        }
        py::array_t<std::uint8_t> out({d.shape(0), d.shape(1)});
        f.write_labels(out.mutable_data());
        return py::make_tuple(out, removed);
      },
      py::arg("depth"), py::arg("max_px") = 40, py::arg("max_diff_m") = 0.3, py::arg("min_depth_m") = 0.3,
      py::arg("max_depth_m") = 20.0,
      "Speckle filter labels (H, W) uint8: 1 invalid, 2 kept, 3 removed speckle; and the number removed.");
}

void bind_depth_completion_settings(py::module_& m) {
  py::class_<DepthCompletionSettings>(m, "DepthCompletionSettings",
                                      "Depth completion settings (fx and baseline_m are set by DepthCompletion).")
      .def(py::init([](double epsilon, double min_depth_m, double max_depth_m, int min_valid_px, int speckle_max_px,
                       double speckle_max_diff_m, const std::string& robust, double huber_delta_px,
                       int robust_iterations, int robust_max_px, double smoothing_alpha, double fx,
                       double baseline_m, int fit_stride, double min_relative_spread, double flat_tolerance) {
             DepthCompletionSettings s;
             s.epsilon = epsilon;
             s.min_depth_m = min_depth_m;
             s.max_depth_m = max_depth_m;
             s.min_valid_px = min_valid_px;
             s.speckle = SpeckleSettings{speckle_max_px, speckle_max_diff_m};
             s.robust = robust_arg(robust);
             s.huber_delta_px = huber_delta_px;
             s.robust_iterations = robust_iterations;
             s.robust_max_px = robust_max_px;
             s.fit_stride = fit_stride;
             s.min_relative_spread = min_relative_spread;
             s.flat_tolerance = flat_tolerance;
             s.smoothing_alpha = smoothing_alpha;
             s.fx = fx;
             s.baseline_m = baseline_m;
             s.validate();
             return s;
           }),
           py::arg("epsilon") = 1e-6, py::arg("min_depth_m") = 0.3, py::arg("max_depth_m") = 20.0,
           py::arg("min_valid_px") = 200, py::arg("speckle_max_px") = 40, py::arg("speckle_max_diff_m") = 0.3,
           py::arg("robust") = "huber", py::arg("huber_delta_px") = 1.0, py::arg("robust_iterations") = 3,
           py::arg("robust_max_px") = 20000, py::arg("smoothing_alpha") = 0.1, py::arg("fx") = 325.2, py::arg("baseline_m") = 0.095,
           py::arg("fit_stride") = 1, py::arg("min_relative_spread") = 1e-4, py::arg("flat_tolerance") = 1e-2)
      .def_readonly("epsilon", &DepthCompletionSettings::epsilon)
      .def_readonly("min_depth_m", &DepthCompletionSettings::min_depth_m)
      .def_readonly("max_depth_m", &DepthCompletionSettings::max_depth_m)
      .def_readonly("min_valid_px", &DepthCompletionSettings::min_valid_px)
      .def_property_readonly("speckle_max_px", [](const DepthCompletionSettings& s) { return s.speckle.max_px; })
      .def_property_readonly("speckle_max_diff_m",
                             [](const DepthCompletionSettings& s) { return s.speckle.max_diff_m; })
      .def_property_readonly("robust", [](const DepthCompletionSettings& s) { return to_string(s.robust); })
      .def_readonly("huber_delta_px", &DepthCompletionSettings::huber_delta_px)
      .def_readonly("robust_iterations", &DepthCompletionSettings::robust_iterations)
      .def_readonly("robust_max_px", &DepthCompletionSettings::robust_max_px)
      .def_readonly("fit_stride", &DepthCompletionSettings::fit_stride,
                    "The fit on every fit_stride-th pixel of every fit_stride-th row; applied at full resolution.")
      .def_readonly("smoothing_alpha", &DepthCompletionSettings::smoothing_alpha)
      .def_readonly("min_relative_spread", &DepthCompletionSettings::min_relative_spread,
                    "(max − min) / max(|min|, |max|) of the fit pixels' Δ_rel below this: 'rank_deficient'.")
      .def_readonly("flat_tolerance", &DepthCompletionSettings::flat_tolerance,
                    "The fit may fall by this fraction of the mean Δ_abs across the observed Δ_rel range and still "
                    "count as increasing.")
      .def_readonly("fx", &DepthCompletionSettings::fx)
      .def_readonly("baseline_m", &DepthCompletionSettings::baseline_m);
}

void bind_fit_report(py::module_& m) {
  py::class_<FitReport>(m, "FitReport",
                        "Outcome of one completion. status: 'ok', 'too_few_pixels', 'rank_deficient', 'singular', "
                        "'non_monotonic'; "
                        "source of the applied coefficients: 'fit', 'linear_fallback', 'last_good', 'none'.")
      .def_property_readonly("status", [](const FitReport& r) { return to_string(r.status); })
      .def_property_readonly("source", [](const FitReport& r) { return to_string(r.source); })
      .def_property_readonly("used_last_good",
                             [](const FitReport& r) { return r.source == CoefficientSource::LastGood; })
      .def_property_readonly("has_coefficients", &FitReport::has_coefficients)
      .def_property_readonly("a", [](const FitReport& r) { return opt(r.has_coefficients(), r.applied.a); },
                             "Applied a of Δ_abs = a·Δ_rel² + b·Δ_rel + c (smoothed), None without coefficients.")
      .def_property_readonly("b", [](const FitReport& r) { return opt(r.has_coefficients(), r.applied.b); })
      .def_property_readonly("c", [](const FitReport& r) { return opt(r.has_coefficients(), r.applied.c); })
      .def_property_readonly(
          "frame_fit",
          [](const FitReport& r) -> py::object {
            if (r.status != FitStatus::Ok && r.status != FitStatus::NonMonotonic) return py::none();
            return py::make_tuple(r.frame_fit.a, r.frame_fit.b, r.frame_fit.c);
          },
          "This frame's own quadratic (a, b, c) before smoothing, None when no fit was possible.")
      .def_property_readonly("residual", [](const FitReport& r) { return opt(r.has_coefficients(), r.residual_px); },
                             "RMS of Δ_abs − (a·Δ_rel² + b·Δ_rel + c) over the fit pixels (px), None without "
                             "coefficients.")
      .def_readonly("n_valid", &FitReport::n_valid, "Stereo pixels that entered the fit.")
      .def_readonly("n_speckle", &FitReport::n_speckle, "Stereo pixels removed by the speckle filter.")
      .def_readonly("n_completed", &FitReport::n_completed, "Valid (> 0) pixels of the completed map.")
      .def_readonly("rel_min", &FitReport::rel_min)
      .def_readonly("rel_max", &FitReport::rel_max)
      .def("__repr__", [](const FitReport& r) {
        return std::string("FitReport(status='") + to_string(r.status) + "', source='" + to_string(r.source) +
               "', a=" + std::to_string(r.applied.a) + ", b=" + std::to_string(r.applied.b) + ", c=" +
               std::to_string(r.applied.c) + ", residual=" + std::to_string(r.residual_px) +
               ", n_valid=" + std::to_string(r.n_valid) + ")";
      });
}

void bind_depth_completion(py::module_& m) {
  py::class_<DepthCompletion>(m, "DepthCompletion",
                              "Stereo depth + monocular relative disparity → completed depth (seed eqs. Δ_abs, θ*, "
                              "Δ_com, D_com). Holds the smoothed coefficients across frames.")
      .def(py::init([](double fx, double baseline_m, const py::object& settings) {
             DepthCompletionSettings s = settings_arg<DepthCompletionSettings>(settings, "DepthCompletionSettings");
             s.fx = fx;
             s.baseline_m = baseline_m;
             return DepthCompletion(s);
           }),
           py::arg("fx"), py::arg("baseline_m"), py::arg("settings") = py::none())
      .def_property_readonly("settings", &DepthCompletion::settings)
      .def_property_readonly("has_coefficients", &DepthCompletion::has_coefficients)
      .def_property_readonly(
          "coefficients",
          [](const DepthCompletion& dc) -> py::object {
            if (!dc.has_coefficients()) return py::none();
            return py::make_tuple(dc.coefficients().a, dc.coefficients().b, dc.coefficients().c);
          },
          "The smoothed (a, b, c), None before the first good fit.")
      .def("reset", &DepthCompletion::reset, "Forget the smoothed coefficients.")
      .def(
          "complete",
          [](DepthCompletion& dc, const py::object& stereo_depth, const py::object& rel_disparity,
             const py::object& out) {
            ArrayF32 d = map_arg(stereo_depth, "stereo_depth");
            ArrayF32 r = map_arg(rel_disparity, "rel_disparity");
            if (d.shape(0) != r.shape(0) || d.shape(1) != r.shape(1)) {
              throw py::value_error("stereo_depth " + shape_str(d) + " and rel_disparity " + shape_str(r) +
                                    " must have the same shape");
            }
            py::array_t<float> o;
            if (out.is_none()) {
              o = py::array_t<float>({d.shape(0), d.shape(1)});
            } else {
              if (!ArrayF32::check_(out)) throw py::type_error("out must be a C-contiguous float32 array");
              o = py::reinterpret_borrow<py::array_t<float>>(out);
              if (o.ndim() != 2 || o.shape(0) != d.shape(0) || o.shape(1) != d.shape(1))
                throw py::value_error("out must have shape " + shape_str(d) + ", got " + shape_str(o));
              if (!o.writeable()) throw py::value_error("out is read-only");
            }
            MutableImageView ov{o.mutable_data(), static_cast<int>(d.shape(0)), static_cast<int>(d.shape(1))};
            FitReport rep;
            {
              py::gil_scoped_release nogil;
              rep = dc.complete(view(d), view(r), ov);
            }
            return py::make_tuple(o, rep);
          },
          py::arg("stereo_depth"), py::arg("rel_disparity"), py::arg("out") = py::none(),
          "Complete one frame: returns (completed depth (H, W) float32 metres, 0 = invalid; FitReport). "
          "`out` may be a preallocated (H, W) float32 array to write into.");
}

void bind_collision_settings(py::module_& m) {
  py::class_<CollisionSettings>(m, "CollisionSettings", "High-risk collision point selection settings.")
      .def(py::init([](int grid_cols, int grid_rows, int cell_px, int k, double robot_qx_m, double robot_qy_m,
                       const std::string& corridor, double min_speed_mps, double min_depth_m, double max_depth_m) {
             CollisionSettings s;
             s.grid_cols = grid_cols;
             s.grid_rows = grid_rows;
             s.cell_px = cell_px;
             s.k = k;
             s.robot_qx_m = robot_qx_m;
             s.robot_qy_m = robot_qy_m;
             s.corridor = corridor_arg(corridor);
             s.min_speed_mps = min_speed_mps;
             s.min_depth_m = min_depth_m;
             s.max_depth_m = max_depth_m;
             s.validate();
             return s;
           }),
           py::arg("grid_cols") = 17, py::arg("grid_rows") = 17, py::arg("cell_px") = 0, py::arg("k") = 10,
           py::arg("robot_qx_m") = 0.4, py::arg("robot_qy_m") = 0.2, py::arg("corridor") = "optical_axis",
           py::arg("min_speed_mps") = 0.3, py::arg("min_depth_m") = 0.3, py::arg("max_depth_m") = 20.0)
      .def_readonly("grid_cols", &CollisionSettings::grid_cols)
      .def_readonly("grid_rows", &CollisionSettings::grid_rows)
      .def_readonly("cell_px", &CollisionSettings::cell_px)
      .def_readonly("k", &CollisionSettings::k)
      .def_readonly("robot_qx_m", &CollisionSettings::robot_qx_m)
      .def_readonly("robot_qy_m", &CollisionSettings::robot_qy_m)
      .def_property_readonly("corridor", [](const CollisionSettings& s) { return to_string(s.corridor); })
      .def_readonly("min_speed_mps", &CollisionSettings::min_speed_mps)
      .def_readonly("min_depth_m", &CollisionSettings::min_depth_m)
      .def_readonly("max_depth_m", &CollisionSettings::max_depth_m);
}

void bind_obstacle_points(py::module_& m) {
  py::class_<ObstaclePoints>(m, "ObstaclePoints",
                             "Up to K high-risk points, smallest TTC (or depth, when hovering) first.")
      .def_property_readonly("n", [](const ObstaclePoints& o) { return o.points.size(); })
      .def("__len__", [](const ObstaclePoints& o) { return o.points.size(); })
      .def_property_readonly("points_C", [](const ObstaclePoints& o) { return rows3(o.points, &ObstaclePoint::p_C); },
                             "(n, 3) points in the camera frame (m).")
      .def_property_readonly("points_B", [](const ObstaclePoints& o) { return rows3(o.points, &ObstaclePoint::p_B); },
                             "(n, 3) points in the body frame (m).")
      .def_property_readonly("points_T", [](const ObstaclePoints& o) { return rows3(o.points, &ObstaclePoint::p_T); },
                             "(n, 3) points in the target frame (m).")
      .def_property_readonly(
          "ttc_s", [](const ObstaclePoints& o) { return column<double>(o.points, [](const ObstaclePoint& p) { return p.ttc_s; }); },
          "(n,) time to collision (s); +inf when ranked by depth.")
      .def_property_readonly(
          "depth_m",
          [](const ObstaclePoints& o) { return column<double>(o.points, [](const ObstaclePoint& p) { return p.depth_m; }); },
          "(n,) depth of each point (m).")
      .def_property_readonly(
          "pixels",
          [](const ObstaclePoints& o) {
            py::array_t<std::int32_t> out({static_cast<py::ssize_t>(o.points.size()), static_cast<py::ssize_t>(2)});
            auto* d = out.mutable_data();
            for (size_t i = 0; i < o.points.size(); ++i) {
              d[2 * i] = o.points[i].x;
              d[2 * i + 1] = o.points[i].y;
            }
            return out;
          },
          "(n, 2) pixel (x, y) of each point.")
      .def_property_readonly("mode", [](const ObstaclePoints& o) { return to_string(o.mode); },
                             "'ttc', or 'depth' below min_speed_mps.")
      .def_property_readonly("corridor", [](const ObstaclePoints& o) { return to_string(o.corridor_used); },
                             "Corridor centre used: 'optical_axis' or 'velocity'.")
      .def_property_readonly("corridor_centre_px",
                             [](const ObstaclePoints& o) { return py::make_tuple(o.corridor_cx, o.corridor_cy); })
      .def_readonly("n_cells", &ObstaclePoints::n_cells, "Cells with a threatening pixel.")
      .def_readonly("n_in_corridor", &ObstaclePoints::n_in_corridor, "Of those, inside the corridor.")
      .def_readonly("n_excluded_px", &ObstaclePoints::n_excluded_px,
                    "Pixels that would have been their cell's minimum, left out as the target or the ground.");
}

/// CollisionPointSelector and the one-shot collision_points.
void bind_collision_point_selector(py::module_& m) {
  py::class_<CollisionPointSelector>(m, "CollisionPointSelector",
                                     "Collision point selection for one camera; buffers prepared once.")
      .def(py::init<const geometry::PinholeIntrinsics&, const geometry::CameraExtrinsics&, const CollisionSettings&>(),
           py::arg("intrinsics"), py::arg("extrinsics"), py::arg_v("settings", CollisionSettings(), "CollisionSettings()"))
      .def_property_readonly("settings", &CollisionPointSelector::settings)
      .def_property_readonly("grid_cols", &CollisionPointSelector::grid_cols)
      .def_property_readonly("grid_rows", &CollisionPointSelector::grid_rows)
      .def("select", &select_points, py::arg("depth"), py::arg("v_C"), py::arg("q_TB"), py::arg("p_T"),
           "Select the points for one depth map (H, W) m, velocity v_C (3,) m/s, attitude q_TB [w, x, y, z], robot "
           "position p_T (3,) m.")
      .def("select_in_scope", &select_points_in_scope, py::arg("depth"), py::arg("v_C"), py::arg("q_TB"),
           py::arg("p_T"), py::arg("path_T") = py::none(), py::arg("path_radius_m") = 0.0,
           py::arg("exclude_radius_m") = 0.0, py::arg("min_z_T") = py::none(), py::arg("exclude_box") = py::none(),
           py::arg("min_z_per_depth2") = 0.0,
           "select() with what is known beside the image (all in T at the frame's time): path_T (N, 3) m, the "
           "planned path through the static world, whose path_radius_m tube is the corridor when the settings' "
           "corridor is 'plan'; pixels within exclude_radius_m of T's origin (the target) and at or below min_z_T "
           "(the ground; None: no ground; raised per pixel by min_z_per_depth2 × D² |r_z|, D its depth and r_z its "
           "ray's vertical component in T per metre of depth), and those inside exclude_box (x0, y0, x1, y1) px (the "
           "target's box) within 2 exclude_radius_m of T's origin, are left out before the cell minima and the top-K.");

  m.def(
      "collision_points",
      [](const py::object& depth, const py::object& v_C, const geometry::PinholeIntrinsics& K,
         const geometry::CameraExtrinsics& E, const py::object& q_TB, const py::object& p_T,
         const py::object& settings) {
        const CollisionSettings s = settings_arg<CollisionSettings>(settings, "CollisionSettings");
        CollisionPointSelector sel(K, E, s);
        return select_points(sel, depth, v_C, q_TB, p_T);
      },
      py::arg("depth"), py::arg("v_C"), py::arg("intrinsics"), py::arg("extrinsics"), py::arg("q_TB"), py::arg("p_T"),
      py::arg("settings") = py::none(),
      "High-risk collision points (seed: TTC T = D / (v_C · R), 17×17 grid minima, corridor filter, top-K), "
      "back-projected to C, B and T.");
}

}  // namespace

void bind_perception(py::module_& m) {
  bind_histogram_settings(m);
  bind_histogram_depth(m);
  bind_histogram_depth_estimator(m);
  bind_baseline_depths(m);
  bind_speckle_filter(m);
  bind_depth_completion_settings(m);
  bind_fit_report(m);
  bind_depth_completion(m);
  bind_collision_settings(m);
  bind_obstacle_points(m);
  bind_collision_point_selector(m);
}
