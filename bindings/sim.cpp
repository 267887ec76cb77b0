#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "common.hpp"
#include "nova/sim/labels.hpp"
#include "nova/sim/mono_disparity.hpp"
#include "nova/sim/raycast.hpp"
#include "nova/sim/render_decode.hpp"
#include "nova/sim/stereo.hpp"
#include "nova/sim/upsample.hpp"
#include "nova/sim/vehicle.hpp"

namespace py = pybind11;
using namespace nova;
using namespace nova::sim;
using nova::bind::as_f64;
using nova::bind::ArrayF64;
using nova::bind::shape_str;
using nova::bind::vec;

namespace {

using ArrayI64 = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>;

/// Integer array-like (bool/int dtypes only) as int64; TypeError for floats, strings, objects.
ArrayI64 as_i64(const py::handle& obj, const char* name) {
  if (obj.is_none()) throw py::type_error(std::string(name) + " must be an integer array, got None");
  py::array raw = py::module_::import("numpy").attr("asarray")(obj);
  const char kind = raw.dtype().kind();
  if (kind != 'b' && kind != 'i' && kind != 'u') {
    throw py::type_error(std::string(name) + " must hold integers, got dtype " + py::str(raw.dtype()).cast<std::string>());
  }
  return ArrayI64::ensure(raw);
}

ArrayF64 shaped(const py::handle& obj, const char* name, py::ssize_t n, py::ssize_t cols) {
  ArrayF64 a = as_f64(obj, name);
  const bool ok = cols == 0 ? (a.ndim() == 1 && (n < 0 || a.shape(0) == n))
                            : (a.ndim() == 2 && a.shape(1) == cols && (n < 0 || a.shape(0) == n));
  if (!ok) {
    const std::string rows = n < 0 ? "N" : std::to_string(n);
    throw py::value_error(std::string(name) + " must have shape (" + rows + (cols ? ", " + std::to_string(cols) : ",") +
                          "), got " + shape_str(a));
  }
  return a;
}

Eigen::VectorXd ascending(const py::handle& obj, const char* name) {
  ArrayF64 a = shaped(obj, name, -1, 0);
  Eigen::VectorXd v = Eigen::Map<const Eigen::VectorXd>(a.data(), a.shape(0));
  for (Eigen::Index i = 1; i < v.size(); ++i) {
    if (!(v[i] > v[i - 1])) throw py::value_error(std::string(name) + " must be strictly increasing (pixel centres)");
  }
  return v;
}

Eigen::Matrix3d rotation(const py::object& R_WC) {
  ArrayF64 R = as_f64(R_WC, "R_WC");
  if (R.ndim() != 2 || R.shape(0) != 3 || R.shape(1) != 3) throw py::value_error("R_WC must have shape (3, 3), got " + shape_str(R));
  return Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(R.data());
}

Scene make_scene(const py::object& kind, const py::object& centre, const py::object& half, const py::object& yaw,
                 double cell_m, double margin_m) {
  ArrayI64 k = as_i64(kind, "kind");
  if (k.ndim() != 1) throw py::value_error("kind must have shape (N,), got " + shape_str(k));
  const py::ssize_t n = k.shape(0);
  ArrayF64 c = shaped(centre, "centre", n, 3);
  ArrayF64 h = shaped(half, "half", n, 3);
  ArrayF64 y = shaped(yaw, "yaw", n, 0);
  std::vector<Primitive> prims(static_cast<std::size_t>(n));
  for (py::ssize_t i = 0; i < n; ++i) {
    const std::int64_t ki = k.data()[i];
    if (ki != 0 && ki != 1) {
      throw py::value_error("kind[" + std::to_string(i) + "] must be 0 (cylinder) or 1 (box), got " + std::to_string(ki));
    }
    Primitive& p = prims[static_cast<std::size_t>(i)];
    p.kind = ki == 0 ? PrimitiveKind::kCylinder : PrimitiveKind::kBox;
    p.centre_W = Eigen::Map<const Eigen::Vector3d>(c.data() + 3 * i);
    p.half = Eigen::Map<const Eigen::Vector3d>(h.data() + 3 * i);
    p.yaw = y.data()[i];
    if (!(p.half.minCoeff() > 0.0)) {
      throw py::value_error("half[" + std::to_string(i) + "] must be > 0 in every axis (m)");
    }
  }
  SceneSettings s;
  s.cell_m = cell_m;
  s.margin_m = margin_m;
  return Scene(std::move(prims), s);
}

py::tuple cast(const Scene& scene, const py::object& p_WC, const py::object& R_WC, double fx, double fy, double cx,
               double cy, const py::object& xs, const py::object& ys, const py::object& idx, const py::object& rects,
               const py::object& mask, bool ground, double t_min) {
  CastProblem pb;
  pb.p_WC = vec<3>(p_WC, "p_WC");
  pb.R_WC = rotation(R_WC);
  pb.K.fx = fx;
  pb.K.fy = fy;
  pb.K.cx = cx;
  pb.K.cy = cy;
  pb.K.validate();
  if (!std::isfinite(t_min) || t_min < 0.0) throw py::value_error("t_min must be finite and >= 0, got " + std::to_string(t_min));
  pb.xs = ascending(xs, "xs");
  pb.ys = ascending(ys, "ys");
  ArrayI64 ix = as_i64(idx, "idx");
  if (ix.ndim() != 1) throw py::value_error("idx must have shape (P,), got " + shape_str(ix));
  const py::ssize_t P = ix.shape(0);
  ArrayF64 rc = as_f64(rects, "rects", false);
  if (!(rc.ndim() == 2 && rc.shape(0) == P && rc.shape(1) == 4) && !(P == 0 && rc.size() == 0)) {
    throw py::value_error("rects must have shape (" + std::to_string(P) + ", 4) ([u0, u1, v0, v1] per idx), got " +
                          shape_str(rc));
  }
  for (py::ssize_t i = 0; i < rc.size(); ++i)
    if (std::isnan(rc.data()[i])) throw py::value_error("rects holds NaN at flat index " + std::to_string(i));
  pb.idx.resize(P);
  pb.rects.resize(P, 4);
  for (py::ssize_t i = 0; i < P; ++i) {
    const std::int64_t v = ix.data()[i];
    if (v < 0 || v >= scene.size()) {
      throw py::value_error("idx[" + std::to_string(i) + "] = " + std::to_string(v) + " is outside the scene of " +
                            std::to_string(scene.size()) + " primitives");
    }
    pb.idx[i] = static_cast<int>(v);
    for (int c = 0; c < 4; ++c) pb.rects(i, c) = rc.data()[4 * i + c];
  }
  const py::ssize_t nx = pb.xs.size(), ny = pb.ys.size();
  if (!mask.is_none()) {
    py::array raw = py::module_::import("numpy").attr("asarray")(mask);
    if (raw.dtype().kind() != 'b') throw py::type_error("mask must be a bool array, got dtype " + py::str(raw.dtype()).cast<std::string>());
    auto m = py::array_t<bool, py::array::c_style | py::array::forcecast>::ensure(raw);
    if (m.size() != nx * ny) {
      throw py::value_error("mask must have ny*nx = " + std::to_string(nx * ny) + " entries, got shape " + shape_str(m));
    }
    pb.mask.assign(m.data(), m.data() + m.size());
  }
  pb.ground = ground;
  pb.t_min = t_min;
  CastResult res;
  {
    py::gil_scoped_release release;
    scene.cast(pb, res);
  }
  py::array_t<double> depth({ny, nx});
  py::array_t<std::int32_t> hit({ny, nx});
  std::copy(res.depth.data(), res.depth.data() + res.depth.size(), depth.mutable_data());
  std::copy(res.hit.data(), res.hit.data() + res.hit.size(), hit.mutable_data());
  return py::make_tuple(depth, hit);
}

using ArrayF32 = py::array_t<float, py::array::c_style | py::array::forcecast>;

ArrayF32 image_f32(const py::handle& obj, const char* name, py::ssize_t h, py::ssize_t w) {
  py::array raw = py::module_::import("numpy").attr("asarray")(obj);
  const char kind = raw.dtype().kind();
  if (kind != 'f' && kind != 'i' && kind != 'u' && kind != 'b') {
    throw py::type_error(std::string(name) + " must hold real numbers, got dtype " + py::str(raw.dtype()).cast<std::string>());
  }
  ArrayF32 a = ArrayF32::ensure(raw);
  if (a.ndim() != 2 || (h >= 0 && (a.shape(0) != h || a.shape(1) != w))) {
    const std::string want = h >= 0 ? "(" + std::to_string(h) + ", " + std::to_string(w) + ")" : "(H, W)";
    throw py::value_error(std::string(name) + " must have shape " + want + ", got " + shape_str(a));
  }
  return a;
}

py::array_t<bool, py::array::c_style | py::array::forcecast> low_texture_arg(const py::object& low_texture,
                                                                             py::ssize_t h, py::ssize_t w) {
  py::array lt_raw = py::module_::import("numpy").attr("asarray")(low_texture);
  if (lt_raw.dtype().kind() != 'b') {
    throw py::type_error("low_texture must be a bool array, got dtype " + py::str(lt_raw.dtype()).cast<std::string>());
  }
  auto lt = py::array_t<bool, py::array::c_style | py::array::forcecast>::ensure(lt_raw);
  if (lt.ndim() != 2 || lt.shape(0) != h || lt.shape(1) != w) {
    throw py::value_error("low_texture must have shape (" + std::to_string(h) + ", " + std::to_string(w) + "), got " +
                          shape_str(lt));
  }
  return lt;
}

/// The noise fields normal and blob (h, w) float32. They are strided views into the pre-drawn banks: read in place
/// when they share strides (in whole floats), else as contiguous copies.
std::pair<py::array_t<float>, py::array_t<float>> noise_fields(const py::object& normal, const py::object& blob,
                                                               py::ssize_t h, py::ssize_t w) {
  auto n = py::array_t<float>::ensure(normal);
  auto u = py::array_t<float>::ensure(blob);
  if (!n || !u || n.ndim() != 2 || u.ndim() != 2 || n.shape(0) != h || n.shape(1) != w || u.shape(0) != h ||
      u.shape(1) != w) {
    throw py::value_error("normal and blob must be float32 arrays of shape (" + std::to_string(h) + ", " +
                          std::to_string(w) + ")");
  }
  if (n.strides(0) != u.strides(0) || n.strides(1) != u.strides(1) || n.strides(0) % 4 || n.strides(1) % 4) {
    n = py::array_t<float>(py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(n));
    u = py::array_t<float>(py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(u));
  }
  return {n, u};
}

/// ValueError unless fx, baseline_m > 0 and 0 <= z_min < z_max, all finite.
void check_stereo_range(double fx, double baseline_m, double z_min, double z_max) {
  if (!(fx > 0.0) || !(baseline_m > 0.0) || !std::isfinite(fx) || !std::isfinite(baseline_m)) {
    throw py::value_error("fx and baseline_m must be finite and > 0");
  }
  if (!(z_min >= 0.0) || !(z_max > z_min) || !std::isfinite(z_max)) {
    throw py::value_error("need 0 <= z_min < z_max (finite), got z_min=" + std::to_string(z_min) + ", z_max=" +
                          std::to_string(z_max));
  }
}

StereoSettings stereo_settings(double fx, double baseline_m, double z_min, double z_max, double sigma_disparity_px,
                               double hole_base, double hole_per_m, double hole_max, double thin_min_px,
                               int shadow_max_px) {
  check_stereo_range(fx, baseline_m, z_min, z_max);
  if (shadow_max_px < 0) throw py::value_error("shadow_max_px must be >= 0");
  StereoSettings s;
  s.fx = static_cast<float>(fx);
  s.fb = static_cast<float>(fx * baseline_m);
  s.noise_gain = static_cast<float>(sigma_disparity_px / (fx * baseline_m));
  s.z_min = static_cast<float>(z_min);
  s.z_max = static_cast<float>(z_max);
  s.hole_base = static_cast<float>(hole_base);
  s.hole_per_m = static_cast<float>(hole_per_m);
  s.hole_max = static_cast<float>(hole_max);
  s.thin_min_px = static_cast<float>(thin_min_px);
  s.shadow_max_px = shadow_max_px;
  return s;
}

py::array_t<float> stereo_apply(const py::object& z_true, const py::object& low_texture, const py::object& thin_m,
                                const py::object& normal, const py::object& blob, int stride, double fx,
                                double baseline_m, double z_min, double z_max, double sigma_disparity_px,
                                double hole_base, double hole_per_m, double hole_max, double thin_min_px,
                                int shadow_max_px) {
  ArrayF32 z = image_f32(z_true, "z_true", -1, -1);
  const py::ssize_t h = z.shape(0), w = z.shape(1);
  if (h == 0 || w == 0) throw py::value_error("z_true must not be empty, got shape " + shape_str(z));
  auto lt = low_texture_arg(low_texture, h, w);
  ArrayF32 th = image_f32(thin_m, "thin_m", h, w);
  auto [n, u] = noise_fields(normal, blob, h, w);
  if (stride < 1) throw py::value_error("stride must be >= 1, got " + std::to_string(stride));
  const StereoSettings s = stereo_settings(fx, baseline_m, z_min, z_max, sigma_disparity_px, hole_base, hole_per_m,
                                           hole_max, thin_min_px, shadow_max_px);
  py::array_t<float> out({h, w});
  std::vector<float> disparity(static_cast<std::size_t>(h * w));
  StereoImage im;
  im.h = static_cast<int>(h);
  im.w = static_cast<int>(w);
  im.stride = stride;
  im.z_true = z.data();
  im.low_texture = reinterpret_cast<const std::uint8_t*>(lt.data());
  im.thin_m = th.data();
  im.normal = n.data();
  im.blob = u.data();
  im.field_row_stride = static_cast<long>(n.strides(0) / 4);
  im.field_col_stride = static_cast<long>(n.strides(1) / 4);
  im.out = out.mutable_data();
  im.disparity = disparity.data();
  {
    py::gil_scoped_release release;
    apply_stereo(s, im);
  }
  return out;
}

void pixel_noise_into(const py::object& out_obj, const py::object& z_true, const py::object& normal, double fx,
                      double baseline_m, double z_min, double z_max, double sigma_disparity_px) {
  if (!py::isinstance<py::array_t<float>>(out_obj)) throw py::type_error("out must be a float32 numpy array");
  py::array_t<float> out = py::reinterpret_borrow<py::array_t<float>>(out_obj);
  if (out.ndim() != 2 || out.strides(1) != static_cast<py::ssize_t>(sizeof(float)) ||
      out.strides(0) != out.shape(1) * static_cast<py::ssize_t>(sizeof(float)) || !out.writeable()) {
    throw py::value_error("out must be a writeable C-contiguous 2-D float32 array, got " + shape_str(out));
  }
  const py::ssize_t h = out.shape(0), w = out.shape(1);
  if (h == 0 || w == 0) throw py::value_error("out must not be empty");
  ArrayF32 z = image_f32(z_true, "z_true", h, w);
  auto n = py::array_t<float>::ensure(normal);
  if (!n || n.ndim() != 2 || n.shape(0) != h || n.shape(1) != w) {
    throw py::value_error("normal must be a float32 array of shape (" + std::to_string(h) + ", " + std::to_string(w) +
                          ")");
  }
  if (n.strides(0) % 4 || n.strides(1) % 4 || n.strides(1) <= 0 || n.strides(0) <= 0) {
    n = py::array_t<float>(py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(n));
  }
  check_stereo_range(fx, baseline_m, z_min, z_max);
  if (!(sigma_disparity_px >= 0.0) || !std::isfinite(sigma_disparity_px)) {
    throw py::value_error("sigma_disparity_px must be finite and >= 0");
  }
  StereoSettings s;
  s.noise_gain = static_cast<float>(sigma_disparity_px / (fx * baseline_m));
  s.z_min = static_cast<float>(z_min);
  s.z_max = static_cast<float>(z_max);
  const float* zp = z.data();
  const float* np_ = n.data();
  const long rs = static_cast<long>(n.strides(0) / 4), cs = static_cast<long>(n.strides(1) / 4);
  float* op = out.mutable_data();
  {
    py::gil_scoped_release release;
    add_pixel_noise(s, static_cast<int>(h), static_cast<int>(w), zp, np_, rs, cs, op);
  }
}

template <typename T>
bool upsample_typed(const py::array& src, py::array& dst, int stride) {
  if (!py::isinstance<py::array_t<T>>(src) || !py::isinstance<py::array_t<T>>(dst)) return false;
  if (!src.dtype().is(dst.dtype())) throw py::type_error("src and dst must have the same dtype");
  if (src.ndim() != 2 || dst.ndim() != 2) throw py::value_error("src and dst must be 2-D");
  if (src.strides(1) != static_cast<py::ssize_t>(sizeof(T)) || dst.strides(1) != static_cast<py::ssize_t>(sizeof(T)) ||
      src.strides(0) % static_cast<py::ssize_t>(sizeof(T)) || dst.strides(0) % static_cast<py::ssize_t>(sizeof(T))) {
    throw py::value_error("src and dst need contiguous rows (a row slice of a C-contiguous array)");
  }
  if (!dst.writeable()) throw py::value_error("dst is read-only");
  const T* in = static_cast<const T*>(src.data());
  T* out = static_cast<T*>(dst.mutable_data());
  upsample_nearest<T>(in, src.shape(0), src.shape(1), src.strides(0) / static_cast<py::ssize_t>(sizeof(T)), out,
                      dst.shape(0), dst.shape(1), dst.strides(0) / static_cast<py::ssize_t>(sizeof(T)), stride);
  return true;
}

void upsample_into(const py::object& src_obj, const py::object& dst_obj, int stride) {
  if (!py::isinstance<py::array>(src_obj) || !py::isinstance<py::array>(dst_obj)) {
    throw py::type_error("src and dst must be numpy arrays");
  }
  py::array src = py::reinterpret_borrow<py::array>(src_obj);
  py::array dst = py::reinterpret_borrow<py::array>(dst_obj);
  if (stride < 1) throw py::value_error("stride must be >= 1, got " + std::to_string(stride));
  if (upsample_typed<float>(src, dst, stride) || upsample_typed<std::int32_t>(src, dst, stride) ||
      upsample_typed<double>(src, dst, stride)) {
    return;
  }
  throw py::type_error("upsample_into supports float32, float64 and int32 arrays, got " +
                       py::str(src.dtype()).cast<std::string>());
}

py::tuple disparity_runs_py(const py::object& z_obj, const py::object& d_out, const py::object& start_out) {
  ArrayF32 z = image_f32(z_obj, "depth_m", -1, -1);
  const py::ssize_t n = z.size();
  if (n >= (py::ssize_t{1} << 31)) throw py::value_error("depth_m has too many pixels (>= 2^31)");
  // Scratch of n entries (the caller's, reused across frames, or new); the first `runs` are returned as views.
  py::array_t<float> d;
  py::array_t<std::int32_t> starts;
  if (d_out.is_none() != start_out.is_none()) throw py::value_error("give both d_out and start_out, or neither");
  if (d_out.is_none()) {
    d = py::array_t<float>(n);
    starts = py::array_t<std::int32_t>(n);
  } else {
    if (!py::isinstance<py::array_t<float>>(d_out) || !py::isinstance<py::array_t<std::int32_t>>(start_out)) {
      throw py::type_error("d_out must be a float32 and start_out an int32 numpy array");
    }
    d = py::reinterpret_borrow<py::array_t<float>>(d_out);
    starts = py::reinterpret_borrow<py::array_t<std::int32_t>>(start_out);
    if (d.ndim() != 1 || starts.ndim() != 1 || d.shape(0) < n || starts.shape(0) < n ||
        d.strides(0) != sizeof(float) || starts.strides(0) != sizeof(std::int32_t) || !d.writeable() ||
        !starts.writeable()) {
      throw py::value_error("d_out and start_out must be writeable contiguous 1-D arrays of >= " + std::to_string(n) +
                            " entries");
    }
  }
  long runs;
  float* dp = d.mutable_data();
  std::int32_t* sp = starts.mutable_data();
  {
    py::gil_scoped_release release;
    runs = disparity_runs(z.data(), static_cast<long>(n), dp, sp);
  }
  py::slice head(0, runs, 1);
  return py::make_tuple(d[head], starts[head]);
}

py::array_t<float> compose_relative_disparity_py(const py::object& p_obj, const py::object& starts_obj,
                                                 const py::object& gain_obj, const py::object& noise_obj,
                                                 double scale, double noise_gain, double offset) {
  ArrayF32 gain = image_f32(gain_obj, "gain", -1, -1);
  const py::ssize_t h = gain.shape(0), w = gain.shape(1);
  ArrayF32 noise = image_f32(noise_obj, "noise", h, w);
  auto p = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(p_obj);
  if (!p || p.ndim() != 1) throw py::value_error("p_runs must be a 1-D float32 array");
  ArrayI64 st64 = as_i64(starts_obj, "run_start");
  if (st64.ndim() != 1 || st64.shape(0) != p.shape(0)) {
    throw py::value_error("run_start must have shape (" + std::to_string(p.shape(0)) + ",), got " + shape_str(st64));
  }
  const py::ssize_t runs = p.shape(0), n = h * w;
  std::vector<std::int32_t> starts(static_cast<std::size_t>(runs));
  for (py::ssize_t j = 0; j < runs; ++j) {
    const std::int64_t v = st64.data()[j];
    if ((j == 0 && v != 0) || (j > 0 && v <= st64.data()[j - 1]) || v >= n) {
      throw py::value_error("run_start must start at 0 and increase strictly below " + std::to_string(n));
    }
    starts[static_cast<std::size_t>(j)] = static_cast<std::int32_t>(v);
  }
  if (runs == 0 && n > 0) throw py::value_error("run_start is empty for a non-empty image");
  py::array_t<float> out({h, w});
  {
    py::gil_scoped_release release;
    compose_relative_disparity(p.data(), starts.data(), static_cast<long>(runs), static_cast<long>(n), gain.data(),
                               noise.data(), static_cast<float>(scale), static_cast<float>(noise_gain),
                               static_cast<float>(offset), out.mutable_data());
  }
  return out;
}

template <int R, int C>
void fill_matrix(const py::object& obj, const char* name, double (&out)[R][C]) {
  ArrayF64 a = as_f64(obj, name);
  if (a.ndim() != 2 || a.shape(0) != R || a.shape(1) != C) {
    throw py::value_error(std::string(name) + " must have shape (" + std::to_string(R) + ", " + std::to_string(C) +
                          "), got " + shape_str(a));
  }
  for (int r = 0; r < R; ++r)
    for (int c = 0; c < C; ++c) out[r][c] = a.data()[r * C + c];
}

void fill3(const py::object& obj, const char* name, double (&out)[3]) {
  const Eigen::Vector3d v = vec<3>(obj, name);
  for (int i = 0; i < 3; ++i) out[i] = v[i];
}

VehicleParams make_vehicle_params(double mass_kg, const py::object& inertia, const py::object& mixer,
                                  const py::object& mixer_inverse, const py::object& rotor_drag,
                                  const py::object& wind_mean, double motor_tau_s, double gust_std, double gust_tau_s,
                                  double ground_z, double u_min, double u_max, const py::object& rate_kp,
                                  const py::object& rate_ki, const py::object& rate_max, double integrator_limit) {
  VehicleParams p;
  auto finite = [](double v, const char* name) {
    if (!std::isfinite(v)) throw py::value_error(std::string(name) + " must be finite, got " + std::to_string(v));
  };
  finite(mass_kg, "mass_kg");
  finite(motor_tau_s, "motor_tau_s");
  finite(gust_std, "gust_std");
  finite(ground_z, "ground_z");
  finite(integrator_limit, "integrator_limit");
  if (!(mass_kg > 0)) throw py::value_error("mass_kg must be > 0, got " + std::to_string(mass_kg));
  if (gust_std < 0) throw py::value_error("gust_std must be >= 0, got " + std::to_string(gust_std));
  if (!(gust_tau_s > 0) || !std::isfinite(gust_tau_s)) throw py::value_error("gust_tau_s must be finite and > 0");
  if (!(u_min >= 0 && u_max > u_min && std::isfinite(u_max))) {
    throw py::value_error("need 0 <= u_min < u_max (finite), got " + std::to_string(u_min) + ", " + std::to_string(u_max));
  }
  p.mass_kg = mass_kg;
  fill3(inertia, "inertia", p.J);
  if (!(p.J[0] > 0 && p.J[1] > 0 && p.J[2] > 0)) throw py::value_error("inertia must be > 0 on every axis");
  fill_matrix<4, 4>(mixer, "mixer", p.A);
  fill_matrix<4, 4>(mixer_inverse, "mixer_inverse", p.A_inv);
  fill3(rotor_drag, "rotor_drag", p.drag);
  fill3(wind_mean, "wind_mean", p.wind_mean);
  p.motor_tau_s = motor_tau_s;
  p.gust_std = gust_std;
  p.gust_tau_s = gust_tau_s;
  p.ground_z = ground_z;
  p.u_min = u_min;
  p.u_max = u_max;
  fill3(rate_kp, "rate_kp", p.kp);
  fill3(rate_ki, "rate_ki", p.ki);
  fill3(rate_max, "rate_max", p.rate_max);
  p.integrator_limit = integrator_limit;
  return p;
}

void vehicle_advance(const VehicleParams& p, const py::object& state, int n, double dt, double thrust_N,
                     const py::object& body_rates, bool armed, const py::object& noise) {
  if (!py::isinstance<py::array_t<double>>(state)) throw py::type_error("state must be a float64 numpy array");
  auto x = py::reinterpret_borrow<py::array_t<double>>(state);
  if (x.ndim() != 1 || x.shape(0) != VehicleState::kSize || x.strides(0) != sizeof(double)) {
    throw py::value_error("state must be a contiguous float64 array of shape (" + std::to_string(VehicleState::kSize) +
                          ",), got " + shape_str(x));
  }
  if (!x.writeable()) throw py::value_error("state is read-only");
  if (n < 0) throw py::value_error("n must be >= 0, got " + std::to_string(n));
  if (!(dt > 0) || !std::isfinite(dt)) throw py::value_error("dt must be finite and > 0, got " + std::to_string(dt));
  if (!std::isfinite(thrust_N)) throw py::value_error("thrust_N must be finite, got " + std::to_string(thrust_N));
  const Eigen::Vector3d r = vec<3>(body_rates, "body_rates");
  const double rates[3] = {r[0], r[1], r[2]};
  ArrayF64 nz;
  const double* noise_ptr = nullptr;
  if (p.gust_std > 0 && n > 0) {
    if (noise.is_none()) throw py::value_error("noise (n, 3) is required when gust_std > 0");
    nz = as_f64(noise, "noise");
    if (nz.ndim() != 2 || nz.shape(0) < n || nz.shape(1) != 3) {
      throw py::value_error("noise must have shape (>= " + std::to_string(n) + ", 3), got " + shape_str(nz));
    }
    noise_ptr = nz.data();
  }
  double* xp = x.mutable_data();
  py::gil_scoped_release release;
  advance_vehicle(p, xp, n, dt, thrust_N, rates, armed, noise_ptr);
}

py::tuple label_boxes_py(const py::object& seg_obj) {
  if (!py::isinstance<py::array>(seg_obj)) throw py::type_error("seg must be a numpy int32 array");
  py::array raw = py::reinterpret_borrow<py::array>(seg_obj);
  if (!py::isinstance<py::array_t<std::int32_t>>(raw)) {
    throw py::type_error("seg must hold int32 labels, got dtype " + py::str(raw.dtype()).cast<std::string>());
  }
  if (raw.ndim() != 2) throw py::value_error("seg must be 2-D (H, W), got " + shape_str(raw));
  py::array_t<std::int32_t> a = py::reinterpret_borrow<py::array_t<std::int32_t>>(raw);
  const py::ssize_t es = static_cast<py::ssize_t>(sizeof(std::int32_t));
  if (a.strides(1) != es || a.strides(0) % es) a = py::array_t<std::int32_t, py::array::c_style>::ensure(raw);
  LabelBoxes lb;
  {
    py::gil_scoped_release release;
    label_boxes(a.data(), a.shape(0), a.shape(1), a.strides(0) / es, lb);
  }
  const py::ssize_t K = static_cast<py::ssize_t>(lb.count.size());
  py::array_t<std::int64_t> count(K);
  py::array_t<std::int64_t> box({K, py::ssize_t{4}});
  std::copy(lb.count.begin(), lb.count.end(), count.mutable_data());
  std::copy(lb.box.begin(), lb.box.end(), box.mutable_data());
  return py::make_tuple(count, box);
}

template <typename T>
py::array_t<T, py::array::c_style> exact_array(const py::object& obj, const char* name, const char* dtype) {
  if (!py::isinstance<py::array_t<T>>(obj)) throw py::type_error(std::string(name) + " must be a " + dtype + " numpy array");
  return py::array_t<T, py::array::c_style>::ensure(obj);
}

py::tuple decode_render_py(const py::object& id_rgb_obj, const py::object& depth_obj, const py::object& segid_obj,
                           const py::object& label_obj, const py::object& prim_obj, const py::object& low_obj,
                           const py::object& thin_obj, int geom_objtype, double c_coef, double d_coef,
                           double far_thr) {
  auto rgb = exact_array<std::uint8_t>(id_rgb_obj, "id_rgb", "uint8");
  auto depth = exact_array<float>(depth_obj, "depth_buffer", "float32");
  auto segid = exact_array<std::int32_t>(segid_obj, "segid_table", "int32");
  auto label = exact_array<std::int32_t>(label_obj, "geom_label", "int32");
  auto prim = exact_array<std::int64_t>(prim_obj, "geom_prim", "int64");
  auto low = exact_array<bool>(low_obj, "low_texture", "bool");
  auto thin = exact_array<float>(thin_obj, "thin_m", "float32");
  if (rgb.ndim() != 3 || rgb.shape(2) != 3) throw py::value_error("id_rgb must have shape (H, W, 3), got " + shape_str(rgb));
  const py::ssize_t h = rgb.shape(0), w = rgb.shape(1);
  if (depth.ndim() != 2 || depth.shape(0) != h || depth.shape(1) != w) {
    throw py::value_error("depth_buffer must have shape (" + std::to_string(h) + ", " + std::to_string(w) + "), got " +
                          shape_str(depth));
  }
  if (segid.ndim() != 2 || segid.shape(1) != 2 || segid.shape(0) < 1) {
    throw py::value_error("segid_table must have shape (K, 2), got " + shape_str(segid));
  }
  if (label.ndim() != 1 || prim.ndim() != 1 || label.shape(0) != prim.shape(0) || label.shape(0) < 1) {
    throw py::value_error("geom_label and geom_prim must both have shape (ngeom + 1,)");
  }
  if (low.ndim() != 1 || thin.ndim() != 1 || low.shape(0) != thin.shape(0)) {
    throw py::value_error("low_texture and thin_m must both have shape (P,)");
  }
  if (!std::isfinite(c_coef) || !std::isfinite(d_coef)) throw py::value_error("c_coef and d_coef must be finite");
  RenderDecodeTables t;
  t.segid_table = segid.data();
  t.n_segid = static_cast<long>(segid.shape(0));
  t.geom_label = label.data();
  t.geom_prim = prim.data();
  t.ngeom = static_cast<long>(label.shape(0)) - 1;
  t.low_texture = reinterpret_cast<const std::uint8_t*>(low.data());
  t.thin_m = thin.data();
  t.n_prims = static_cast<long>(low.shape(0));
  t.geom_objtype = geom_objtype;
  t.c_coef = c_coef;
  t.d_coef = d_coef;
  t.far_thr = static_cast<float>(far_thr);
  py::array_t<float> z({h, w});
  py::array_t<std::int32_t> seg({h, w});
  py::array_t<bool> lo({h, w});
  py::array_t<float> th({h, w});
  {
    py::gil_scoped_release release;
    decode_render(t, rgb.data(), depth.data(), static_cast<int>(h), static_cast<int>(w), z.mutable_data(),
                  seg.mutable_data(), reinterpret_cast<std::uint8_t*>(lo.mutable_data()), th.mutable_data());
  }
  return py::make_tuple(z, seg, lo, th);
}

void bind_scene(py::module_& m) {
  py::class_<Scene>(m, "Scene",
                    "Vertical cylinders (kind 0: radius half[0], half-height half[2]) and yaw-rotated boxes (kind 1)\n"
                    "in the world frame W (z up, ground z = 0), with an exact uniform-grid clearance index.")
      .def(py::init(&make_scene), py::arg("kind"), py::arg("centre"), py::arg("half"), py::arg("yaw"),
           py::arg("cell_m") = 8.0, py::arg("margin_m") = 8.0,
           "kind (N,) 0/1, centre (N, 3) m, half (N, 3) m (> 0), yaw (N,) rad; clearance grid cell and margin (m).")
      .def("__len__", &Scene::size)
      .def("clearance", [](const Scene& s, const py::object& p_W) { return s.clearance(vec<3>(p_W, "p_W")); },
           py::arg("p_W"), "Distance (m) from p_W to the nearest surface, negative inside (+inf: empty scene).")
      .def("distance",
           [](const Scene& s, const py::object& p_W) {
             const Eigen::Vector3d p = vec<3>(p_W, "p_W");
             py::array_t<double> out(static_cast<py::ssize_t>(s.size()));
             for (int i = 0; i < s.size(); ++i) out.mutable_data()[i] = s.distance(i, p);
             return out;
           },
           py::arg("p_W"), "Signed distance (m) from p_W to every primitive's surface, (N,).")
      .def("visible",
           [](const Scene& s, const py::object& p_WC, const py::object& R_WC, double fx, double fy, double cx,
              double cy, int width, int height, double radius_m, double z_near) {
             const Eigen::Vector3d p = vec<3>(p_WC, "p_WC");
             const Eigen::Matrix3d R = rotation(R_WC);
             geometry::PinholeIntrinsics K{fx, fy, cx, cy, width, height};
             K.validate();
             if (!(radius_m >= 0.0) || std::isnan(radius_m)) throw py::value_error("radius_m must be >= 0");
             if (!(z_near > 0.0) || !std::isfinite(z_near)) throw py::value_error("z_near must be finite and > 0");
             Eigen::VectorXi idx;
             PixelRects rects;
             Eigen::VectorXd dist;
             const int n = s.visible(p, R, K, radius_m, z_near, idx, rects, dist);
             py::array_t<std::int64_t> oi(n);
             py::array_t<double> orc({static_cast<py::ssize_t>(n), static_cast<py::ssize_t>(4)});
             py::array_t<double> od(n);
             for (int i = 0; i < n; ++i) {
               oi.mutable_data()[i] = idx[i];
               od.mutable_data()[i] = dist[i];
               for (int c = 0; c < 4; ++c) orc.mutable_data()[4 * i + c] = rects(i, c);
             }
             return py::make_tuple(oi, orc, od);
           },
           py::arg("p_WC"), py::arg("R_WC"), py::arg("fx"), py::arg("fy"), py::arg("cx"), py::arg("cy"),
           py::arg("width"), py::arg("height"), py::arg("radius_m") = 45.0, py::arg("z_near") = 0.05,
           "Primitives that may be visible from the camera p_WC, R_WC: footprint within radius_m (m) and bounding\n"
           "corners on the width x height image (near-plane clipped). Returns (idx (P,) int64 ascending, rects (P, 4)\n"
           "[u0, u1, v0, v1] px clipped to [-2, max(W, H) + 2], dist (P,) m horizontal distance to the footprint).")
      .def("cast", &cast, py::arg("p_WC"), py::arg("R_WC"), py::arg("fx"), py::arg("fy"), py::arg("cx"), py::arg("cy"),
           py::arg("xs"), py::arg("ys"), py::arg("idx"), py::arg("rects"), py::arg("mask") = py::none(),
           py::arg("ground") = true, py::arg("t_min") = 0.05,
           "Ray-cast the pixel grid (xs (nx,), ys (ny,) ascending pixel centres) from the camera pose p_WC, R_WC\n"
           "(optical frame). Candidate idx[k] is tested on the pixels inside rects[k] = [u0, u1, v0, v1] (and in\n"
           "mask (ny*nx,) bool if given); ground: the plane z = 0 is a surface. Returns (depth (ny, nx) float64 z-depth\n"
           "m, +inf = nothing; hit (ny, nx) int32 scene index, -1 = ground or nothing).");
}

void bind_upsample(py::module_& m) {
  m.def("upsample_into", &upsample_into, py::arg("src"), py::arg("dst"), py::arg("stride"),
        "Nearest-neighbour upsampling in place: dst[r, c] = src[r // stride, c // stride] (float32, float64 or\n"
        "int32; dst may be a row slice of a larger C-contiguous array; src must cover ceil(H/stride) x\n"
        "ceil(W/stride)).");
}

/// The stereo depth model: per-pixel noise and the whole D455-like pass.
void bind_stereo(py::module_& m) {
  m.def("pixel_noise_into", &pixel_noise_into, py::arg("out"), py::arg("z_true"), py::arg("normal"), py::arg("fx"),
        py::arg("baseline_m"), py::arg("z_min"), py::arg("z_max"), py::arg("sigma_disparity_px"),
        "Per-pixel stereo noise in place on a depth map upsampled from a coarse grid: every out > 0 becomes\n"
        "z_true + z_true^2 sigma_d/(fx B) * normal, or 0 outside [z_min, z_max]; out == 0 (a hole) stays 0.\n"
        "out: C-contiguous float32 (H, W); z_true, normal: (H, W) (normal may be a strided view).");
  m.def("stereo_apply", &stereo_apply, py::arg("z_true"), py::arg("low_texture"), py::arg("thin_m"),
        py::arg("normal"), py::arg("blob"), py::arg("stride"), py::arg("fx"), py::arg("baseline_m"), py::arg("z_min"),
        py::arg("z_max"), py::arg("sigma_disparity_px"), py::arg("hole_base"), py::arg("hole_per_m"),
        py::arg("hole_max"), py::arg("thin_min_px"), py::arg("shadow_max_px"),
        "D455-like stereo depth (float32 (h, w), 0 = invalid) of the true depth z_true (h, w) m (inf = nothing),\n"
        "sampled every `stride` px: noise z + z^2 sigma_d/(fx B) * normal, holes where low_texture and\n"
        "blob < min(hole_base + hole_per_m z, hole_max), thin_m (m) narrower than thin_min_px on the image,\n"
        "outside [z_min, z_max], and in the occlusion shadow (d_{j+k} - d_j >= k stride + 1, k <= shadow_max_px /\n"
        "stride). normal, blob: (h, w) pre-drawn fields. The kernel of nova.sim.world.stereo.StereoModel.apply.");
}

/// The simulated mono-depth network's two passes.
void bind_mono_disparity(py::module_& m) {
  m.def("disparity_runs", &disparity_runs_py, py::arg("depth_m"), py::arg("d_out") = py::none(),
        py::arg("start_out") = py::none(),
        "SIMULATED mono-depth pass 1: d = 1 / max(z, 1e-3) (float32) where depth_m (H, W) is finite and > 0, else 0,\n"
        "run-length compacted in row-major order. Returns (d_runs (K,) float32, run_start (K,) int32 first pixel),\n"
        "views into d_out / start_out (scratch of >= H*W entries, reused across frames) when given.");
  m.def("compose_relative_disparity", &compose_relative_disparity_py, py::arg("p_runs"), py::arg("run_start"),
        py::arg("gain"), py::arg("noise"), py::arg("scale"), py::arg("noise_gain"), py::arg("offset"),
        "SIMULATED mono-depth pass 2: r = max(scale * p * gain + noise_gain * noise * 0.2 + offset, 0) (float32,\n"
        "(H, W)) with p = p_runs[j] on run j's pixels (run_start from disparity_runs). The kernel of\n"
        "nova.depth.SimulatedRelativeDisparity, bit-identical to its numpy reference.");
}

void bind_vehicle(py::module_& m) {
  py::class_<VehicleParams>(m, "VehicleKernel",
                            "The simulated vehicle's plant + PX4-like rate loop in C++ (the kernel of\n"
                            "nova.sim.vehicle.Plant.advance; Plant.step and InnerLoop.motor_commands are the reference,\n"
                            "bit-identical).")
      .def(py::init(&make_vehicle_params), py::arg("mass_kg"), py::arg("inertia"), py::arg("mixer"),
           py::arg("mixer_inverse"), py::arg("rotor_drag"), py::arg("wind_mean"), py::arg("motor_tau_s"),
           py::arg("gust_std"), py::arg("gust_tau_s"), py::arg("ground_z"), py::arg("u_min"), py::arg("u_max"),
           py::arg("rate_kp"), py::arg("rate_ki"), py::arg("rate_max"), py::arg("integrator_limit"),
           "True mass (kg), diagonal inertia (3,) kg m^2, mixer A (4, 4) and the rate loop's nominal inverse (4, 4),\n"
           "rotor drag (3,) 1/s, mean wind (3,) m/s in W, motor lag (s), OU gust std (m/s) and time constant (s),\n"
           "ground height (m), motor range, rate-loop gains (3,), rate limits (3,) rad/s, integrator clamp (rad).")
      .def_property_readonly_static("state_size", [](const py::object&) { return VehicleState::kSize; })
      .def("advance", &vehicle_advance, py::arg("state"), py::arg("n"), py::arg("dt"), py::arg("thrust_N"),
           py::arg("body_rates"), py::arg("armed"), py::arg("noise") = py::none(),
           "Advance state (27,) float64 in place by n ticks of dt (s) with the command held. Layout: p_W (3), v_W\n"
           "(3), q_WB (4), w_B (3), u (4), a_W (3), gust_W (3), rate-loop integral (3), on_ground (0/1). noise:\n"
           "(>= n, 3) standard normals, one row per tick (required when gust_std > 0).");
}

void bind_labels(py::module_& m) {
  m.def("label_boxes", &label_boxes_py, py::arg("seg"),
        "Per-label pixel count (K,) int64 and bounding box (K, 4) int64 [x0, x1, y0, y1] (half-open px, zeros when\n"
        "absent) of an (H, W) int32 segmentation (labels >= 0; any row stride), K = max label + 1, in one pass.");
}

void bind_render_decode(py::module_& m) {
  m.def("decode_render", &decode_render_py, py::arg("id_rgb"), py::arg("depth_buffer"), py::arg("segid_table"),
        py::arg("geom_label"), py::arg("geom_prim"), py::arg("low_texture"), py::arg("thin_m"),
        py::arg("geom_objtype"), py::arg("c_coef"), py::arg("d_coef"), py::arg("far_thr"),
        "Decode one MuJoCo segmentation-flag render read with mjr_readPixels (id colours (H, W, 3) uint8, depth\n"
        "buffer (H, W) float32, bottom row first) into (z (H, W) float32 m, +inf = nothing or far; seg int32 labels;\n"
        "low_texture bool; thin_m float32), top row first: depth = d / (buffer + c) in double, seg id = r + 256 g +\n"
        "65536 b -> (objid, objtype) by segid_table (K, 2), model geom -> geom_label / geom_prim (ngeom + 1,), obstacle\n"
        "-> low_texture / thin_m (P,). Same bits as mujoco.Renderer's depth and segmentation passes + numpy.");
}

}  // namespace

void bind_sim(py::module_& m) {
  bind_scene(m);
  bind_upsample(m);
  bind_stereo(m);
  bind_mono_disparity(m);
  bind_vehicle(m);
  bind_labels(m);
  bind_render_decode(m);
}
