// What the binding files share: numpy array conversions, the type-erased handles over the fixed-size firmware
// controllers and plants (one Python class per dtype), the contract-array checks of a user's arrays. No
// control logic: every check of a spec's values is the firmware's own (spec_problem, plant_spec_problem).
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "smartbeam/smartbeam.hpp"

// Hidden, as pybind11's own types are (the module exports its init function only).
namespace smartbeam_py __attribute__((visibility("hidden"))) {

namespace py = pybind11;
namespace sb = smartbeam;

template <class T>
using InArray = py::array_t<T, py::array::c_style | py::array::forcecast>;

template <class T>
const T* data_1d(const InArray<T>& a, const char* what) {
  if (a.ndim() != 1) throw py::value_error(std::string(what) + " must be a 1-D array");
  return a.data();
}

template <class Scalar>
const char* dtype_name() {
  return sizeof(Scalar) == 8 ? "float64" : "float32";
}

template <class Scalar, int R, int C>
py::array_t<Scalar> to_numpy(const Eigen::Matrix<Scalar, R, C>& m) {
  std::vector<py::ssize_t> shape = C == 1 ? std::vector<py::ssize_t>{R} : std::vector<py::ssize_t>{R, C};
  py::array_t<Scalar> a(shape);
  Scalar* d = a.mutable_data();
  for (int i = 0; i < R; ++i)
    for (int j = 0; j < C; ++j) d[i * C + j] = m(i, j);
  return a;
}

// One Python class per dtype for every controller (Controller_f64, Controller_f32): a handle over the
// fixed-size firmware controller of one header, so that the module binds two classes instead of one per
// header (compile time), and step() costs one virtual call on top of the firmware's step. The loops over
// arrays (run, run_with_faults) and closed_loop() call the firmware directly, not through the handle.
template <class Scalar>
struct ControllerHandle {
  virtual ~ControllerHandle() = default;
  virtual Scalar step(Scalar y) = 0;
  virtual void reset() = 0;
  virtual void run(const Scalar* y, Scalar* u, std::uint8_t* fault, py::ssize_t n) = 0;
  virtual int fault() const = 0;
  virtual long long steps() const = 0;
  virtual bool in_window(long long k) const = 0;
  virtual py::dict info() const = 0;
  virtual py::object state() const = 0;
  virtual py::object matrices() const = 0;
};

template <class Ctrl>
struct Handle final : ControllerHandle<typename Ctrl::scalar_type> {
  using Scalar = typename Ctrl::scalar_type;
  Ctrl c;
  py::dict meta;  // the header's identity: name, scenario, symbol, hash, version, form
  Handle(Ctrl ctrl, py::dict m) : c(ctrl), meta(std::move(m)) {}
  Scalar step(Scalar y) override { return c.step(y); }
  void reset() override { c.reset(); }
  void run(const Scalar* y, Scalar* u, std::uint8_t* fault, py::ssize_t n) override {
    for (py::ssize_t i = 0; i < n; ++i) {
      u[i] = c.step(y[i]);
      if (fault) fault[i] = static_cast<std::uint8_t>(c.fault_code());
    }
  }
  int fault() const override { return c.fault_code(); }
  long long steps() const override { return c.steps(); }
  bool in_window(long long k) const override {
    if constexpr (Ctrl::nz == 0) {
      (void)k;
      return false;  // the open loop never acts
    } else {
      return c.in_window(k);
    }
  }
  py::dict info() const override {
    py::dict d = meta;
    d["nz"] = Ctrl::nz;
    d["u_max_v"] = c.u_max_v();
    d["y_max_v"] = c.y_max_v();
    d["law"] = static_cast<int>(c.law());
    d["dtype"] = dtype_name<Scalar>();
    if constexpr (Ctrl::nz > 0) {
      d["amplitude_v"] = c.amplitude_v();
      d["on_start_step"] = c.on_start_step();
      d["on_stop_step"] = c.on_stop_step();
      d["rate_hz"] = c.rate_hz();
      d["ts_s"] = c.ts_s();
    }
    return d;
  }
  py::object state() const override {
    if constexpr (Ctrl::nz == 0) {
      return py::array_t<Scalar>(0);
    } else {
      return to_numpy(c.state());
    }
  }
  py::object matrices() const override {
    py::dict d;
    if constexpr (Ctrl::nz > 0) {
      // What the controller keeps: the literal form the header's F..S, the folded form its products.
      if constexpr (Ctrl::form == sb::Form::literal) {
        d["F"] = to_numpy(c.F());
        d["G"] = to_numpy(c.G());
        d["H"] = to_numpy(c.H());
        d["J"] = c.J();
        d["P"] = to_numpy(c.P());
        d["S"] = to_numpy(c.S());
      } else {
        d["PF"] = to_numpy(c.PF());
        d["PGS"] = to_numpy(c.PGS());
        d["HF"] = to_numpy(c.HF());
        d["HGJ"] = c.HGJ();
      }
      d["Q"] = to_numpy(c.Q());
      d["Z0"] = to_numpy(c.Z0());
    }
    return d;
  }
};

// A plant behind one interface per dtype (as the controllers): the loop calls it through ClosedLoop below.
template <class Scalar>
struct PlantHandle {
  using scalar_type = Scalar;
  virtual ~PlantHandle() = default;
  virtual sb::PlantOutput<Scalar> output() const = 0;
  virtual void advance(Scalar u, Scalar f) = 0;
  virtual void reset(const double* x0, Scalar held_u, Scalar held_f) = 0;  // x0 nullptr: rest
  virtual py::object state() const = 0;
  virtual int nx() const = 0;
  virtual double ts_s() const = 0;
};

template <class Plant>
struct PlantBox final : PlantHandle<typename Plant::scalar_type> {
  using Scalar = typename Plant::scalar_type;
  Plant p;
  explicit PlantBox(const sb::PlantSpec& spec) : p(spec) {}
  sb::PlantOutput<Scalar> output() const override { return p.output(); }
  void advance(Scalar u, Scalar f) override { p.advance(u, f); }
  void reset(const double* x0, Scalar held_u, Scalar held_f) override {
    if (x0) {
      p.reset(x0, held_u, held_f);
    } else {
      p.reset();
      if (held_u != Scalar(0) || held_f != Scalar(0)) throw py::value_error("held inputs need an x0");
    }
  }
  py::object state() const override { return to_numpy(p.state()); }
  int nx() const override { return Plant::nx; }
  double ts_s() const override { return p.ts_s(); }
};

// The type-erased pieces as the firmware loop wants them (scalar_type, step/fault_code, output/advance).
template <class Scalar>
struct CtrlRef {
  using scalar_type = Scalar;
  ControllerHandle<Scalar>& h;
  Scalar step(Scalar y) { return h.step(y); }
  int fault_code() const { return h.fault(); }
};
template <class Scalar>
struct PlantRef {
  using scalar_type = Scalar;
  PlantHandle<Scalar>& h;
  sb::PlantOutput<Scalar> output() const { return h.output(); }
  void advance(Scalar u, Scalar f) { h.advance(u, f); }
};

// ---- A user's own controller and plant: the contract's arrays from Python, shapes and values checked here,
// then the same fixed-size firmware types as the generated headers (dispatched on NZ / N_MODES at run time).
// Each size is one instantiation (compile time): up to 12 controller states (6 modes of LQG) and 16 modes.
constexpr int kMaxUserNz = 12;
constexpr int kMaxUserModes = 16;

inline std::string shape_str(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

// The array `name` as doubles with exactly `n` values, accepted in the shapes `allowed` (each a list of dims).
inline InArray<double> contract_array(const py::object& obj, const char* name, py::ssize_t n,
                               const std::vector<std::vector<py::ssize_t>>& allowed, const std::string& want) {
  InArray<double> a = InArray<double>::ensure(obj);
  if (!a) throw py::value_error(std::string(name) + " must be an array of numbers");
  bool ok = false;
  for (const auto& shape : allowed) {
    if (static_cast<py::ssize_t>(shape.size()) != a.ndim()) continue;
    bool same = true;
    for (py::ssize_t i = 0; i < a.ndim(); ++i) same = same && a.shape(i) == shape[static_cast<size_t>(i)];
    ok = ok || same;
  }
  if (!ok || a.size() != n) throw py::value_error(std::string(name) + " has shape " + shape_str(a) + ", expected " + want);
  const double* d = a.data();
  for (py::ssize_t i = 0; i < n; ++i)
    if (!std::isfinite(d[i])) throw py::value_error(std::string(name) + " has a non-finite value at index " + std::to_string(i));
  return a;
}

// The bindings' parts, one file each (module.cpp calls them in this order).
void bind_noise(py::module_& m);         // noise.cpp: the contract's white noise
void bind_controllers(py::module_& m);   // controllers.cpp: Controller_f64/_f32, the open loop
void bind_user(py::module_& m);          // user.cpp: a user's controller, plant and closed loop
void bind_builtin(py::module_& m);       // builtin.cpp: the generated headers' controllers, plant and loop

}  // namespace smartbeam_py
