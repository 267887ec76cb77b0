#pragma once
/// Type conversion helpers shared by every binding file: numpy in, Eigen out, with errors that name the argument.
/// Wrong types raise TypeError, wrong shapes or non-finite values raise ValueError. No logic lives here.

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <Eigen/Core>
#include <string>
#include <utility>

namespace nova {
namespace bind {

namespace py = pybind11;
using RowMatX3 = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
using RowMatX2 = Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>;
using ArrayF64 = py::array_t<double, py::array::c_style | py::array::forcecast>;

inline std::string shape_str(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) {
    if (i > 0) s += ", ";
    s += std::to_string(a.shape(i));
  }
  if (a.ndim() == 1) s += ",";
  return s + ")";
}

/// Any array-like of real numbers as a C-contiguous float64 array. TypeError if it is not numeric (strings,
/// objects, complex, None), ValueError if `require_finite` and a value is NaN or ±inf.
inline ArrayF64 as_f64(const py::handle& obj, const char* name, bool require_finite = true) {
  if (obj.is_none()) throw py::type_error(std::string(name) + " must be an array of real numbers, got None");
  py::module_ np = py::module_::import("numpy");
  py::array raw = np.attr("asarray")(obj);
  const char kind = raw.dtype().kind();
  if (kind != 'b' && kind != 'i' && kind != 'u' && kind != 'f') {
    throw py::type_error(std::string(name) + " must hold real numbers, got dtype " +
                         py::str(raw.dtype()).cast<std::string>());
  }
  ArrayF64 a = ArrayF64::ensure(raw);
  if (!a) throw py::type_error(std::string(name) + " could not be converted to float64");
  if (require_finite) {
    const double* d = a.data();
    for (py::ssize_t i = 0; i < a.size(); ++i) {
      if (!std::isfinite(d[i])) {
        throw py::value_error(std::string(name) + " holds a non-finite value (NaN or inf) at flat index " +
                              std::to_string(i));
      }
    }
  }
  return a;
}

/// A fixed-size vector of `n` reals, given as shape (n,). With `require_finite = false` NaN/inf pass through (for
/// callees that reject them with a status of their own).
template <int N>
Eigen::Matrix<double, N, 1> vec(const py::handle& obj, const char* name, bool require_finite = true) {
  ArrayF64 a = as_f64(obj, name, require_finite);
  if (a.ndim() != 1 || a.shape(0) != N) {
    throw py::value_error(std::string(name) + " must have shape (" + std::to_string(N) + ",), got " +
                          shape_str(a));
  }
  return Eigen::Map<const Eigen::Matrix<double, N, 1>>(a.data());
}

/// Rows of `C` columns: accepts shape (C,) as one row (single = true) or (N, C).
template <int C>
std::pair<Eigen::Matrix<double, Eigen::Dynamic, C, (C == 1 ? Eigen::ColMajor : Eigen::RowMajor)>, bool> rows(
    const py::handle& obj, const char* name) {
  using M = Eigen::Matrix<double, Eigen::Dynamic, C, (C == 1 ? Eigen::ColMajor : Eigen::RowMajor)>;
  ArrayF64 a = as_f64(obj, name);
  if (a.ndim() == 1 && a.shape(0) == C) {
    return {Eigen::Map<const M>(a.data(), 1, C), true};
  }
  if (a.ndim() == 2 && a.shape(1) == C) {
    return {Eigen::Map<const M>(a.data(), a.shape(0), C), false};
  }
  throw py::value_error(std::string(name) + " must have shape (" + std::to_string(C) + ",) or (N, " +
                        std::to_string(C) + "), got " + shape_str(a));
}

using ArrayF32 = py::array_t<float, py::array::c_style>;

/// A 2-D map of reals as C-contiguous float32: passed through untouched (zero copy) when it already is one,
/// converted otherwise. TypeError for non-numeric dtypes, ValueError for a wrong or empty shape.
inline ArrayF32 map_arg(const py::handle& obj, const char* name) {
  if (obj.is_none()) throw py::type_error(std::string(name) + " must be a 2-D float32 array, got None");
  if (ArrayF32::check_(obj)) {
    auto a = py::reinterpret_borrow<ArrayF32>(obj);
    if (a.ndim() != 2) throw py::value_error(std::string(name) + " must have shape (H, W), got " + shape_str(a));
    if (a.shape(0) == 0 || a.shape(1) == 0) throw py::value_error(std::string(name) + " is empty: " + shape_str(a));
    return a;
  }
  py::array raw = py::module_::import("numpy").attr("asarray")(obj);
  const char kind = raw.dtype().kind();
  if (kind != 'i' && kind != 'u' && kind != 'f') {
    throw py::type_error(std::string(name) + " must hold real numbers (float32 preferred), got dtype " +
                         py::str(raw.dtype()).cast<std::string>());
  }
  if (raw.ndim() != 2) throw py::value_error(std::string(name) + " must have shape (H, W), got " + shape_str(raw));
  if (raw.shape(0) == 0 || raw.shape(1) == 0) throw py::value_error(std::string(name) + " is empty: " + shape_str(raw));
  auto a = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(raw);
  if (!a) throw py::type_error(std::string(name) + " could not be converted to float32");
  return a;
}

/// Back to numpy: (C,) when `single`, else (N, C).
template <typename Derived>
py::array_t<double> to_numpy(const Eigen::MatrixBase<Derived>& m, bool single) {
  const Eigen::Index n = m.rows(), c = m.cols();
  py::array_t<double> out = single ? py::array_t<double>({static_cast<py::ssize_t>(c)})
                                   : py::array_t<double>({static_cast<py::ssize_t>(n), static_cast<py::ssize_t>(c)});
  auto* d = out.mutable_data();
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = 0; j < c; ++j) d[i * c + j] = m(i, j);
  return out;
}

}  // namespace bind
}  // namespace nova
