// pybind11 bindings of the firmware: bindings only, no control logic lives here. Everything below forwards to
// firmware/include/smartbeam/ (the controllers, the plant, the closed loop of GENERATED_HEADERS.md, the white
// noise); the loops over numpy arrays are the same calls the native executable makes, with the GIL released.
//
// smartbeam._firmware
//   abi_version, has_generated, input_hash, generator_version, FAULT_* codes, controller_names, scenarios
//   splitmix64(seed, i), uniforms(seed, start, count), normals(seed, count), held_force(seed, n, hold, std)
//   Controller_f64 / Controller_f32: a firmware controller (one generated header, or the open loop)
//       step(y) -> u, reset(), run(y ndarray) -> u ndarray, run_with_faults(y) -> (u, fault), fault, fault_name,
//       steps, state, in_window(k), matrices(), info (dict; its keys also as attributes: nz, u_max_v, y_max_v,
//       law, amplitude_v, on_start_step, on_stop_step, rate_hz, ts_s, symbol, input_hash, form, ...)
//   controller(name, scenario, dtype="float64", form="folded") -> Controller_<dtype>
//   <Label>_<scenario>_f64(form="folded") / _f32: the same, one factory per header (LQG_x_initial_f64(), ...)
//   Open_f64(y_max_v=inf) / Open_f32: the open loop (0 V, the input checks; optional sensor range)
//   Plant_f64 / Plant_f32 (block diagonal), DensePlant_f64 / DensePlant_f32 (dense, for comparison)
//       reset(x0=None, held_u=0, held_f=0), reset_initial(), step(u, F) -> (sensor, tip) of the state and held
//       input *before* the step, advance(u, F), output() -> (sensor, tip), state, held, run(u, F) ->
//       (sensor, tip), and the header's data (D, initial_force_n, ...)
//   plant(dtype="float64", dense=False)
//   convert(x, bits, range_v, dtype="float64"): the rig's ADC / DAC (rig.hpp Converter) over an array
//   closed_loop(controller, scenario, forces=None, seed=None, n_steps=None, dtype="float64", form="folded",
//               delay_samples=0, adc_bits=0, adc_range_v=0, dac_bits=0, dac_range_v=0)
//       -> (t, tip, sensor, u, fault), the loop of the native executable (the rig's effects as its options)
//   user_controller(F, G, H, J, P, Q, S, Z0=None, *, u_max_v, y_max_v, rate_hz, law=0, ...) -> Controller_<dtype>
//   user_plant(Ad, Bd, C, D=None, *, rate_hz, dtype, dense) -> UserPlant_<dtype>; user_closed_loop(ctrl, plant, n)
//       a user's own controller and plant (the contract's arrays, shapes checked), the same firmware types
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <algorithm>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "smartbeam/smartbeam.hpp"

#if __has_include("smartbeam_plant.h")
#define SMARTBEAM_BINDINGS_HAVE_GENERATED 1
#include "smartbeam/builtin.hpp"
#endif

namespace py = pybind11;
namespace sb = smartbeam;

namespace {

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

template <class Scalar>
void bind_handle(py::module_& m, const char* name) {
  using H = ControllerHandle<Scalar>;
  py::class_<H> cls(m, name,
                    "A firmware controller (one generated header, or the open loop), arithmetic in this class's "
                    "dtype. Make one with controller(name, scenario, dtype, form) or <Label>_<scenario>_<dtype>().");
  cls.def("step", &H::step, py::arg("y"), "One sample: sensor voltage y [V] -> applied voltage [V].")
      .def("reset", &H::reset, "Zero the state and the step counter, clear the fault.")
      .def(
          "run",
          [](H& c, const InArray<Scalar>& y) {
            const Scalar* in = data_1d(y, "y");
            const py::ssize_t n = y.shape(0);
            py::array_t<Scalar> u(n);
            Scalar* out = u.mutable_data();
            {
              py::gil_scoped_release nogil;
              c.run(in, out, nullptr, n);
            }
            return u;
          },
          py::arg("y"), "step() over an array of sensor samples, from the current state (no reset); returns u.")
      .def(
          "run_with_faults",
          [](H& c, const InArray<Scalar>& y) {
            const Scalar* in = data_1d(y, "y");
            const py::ssize_t n = y.shape(0);
            py::array_t<Scalar> u(n);
            py::array_t<std::uint8_t> fault(n);
            Scalar* out = u.mutable_data();
            std::uint8_t* f = fault.mutable_data();
            {
              py::gil_scoped_release nogil;
              c.run(in, out, f, n);
            }
            return py::make_tuple(u, fault);
          },
          py::arg("y"), "As run(), and the fault code after each sample: returns (u, fault).")
      .def_property_readonly("fault", &H::fault, "0 none, 1 non-finite input, 2 input out of range, 3 non-finite state")
      .def_property_readonly("fault_name",
                             [](const H& c) { return std::string(sb::fault_name(static_cast<sb::Fault>(c.fault()))); })
      .def_property_readonly("steps", &H::steps, "completed steps since the last reset (the on/off window's k)")
      .def("in_window", &H::in_window, py::arg("k"), "whether the law acts at step k (START <= k < STOP)")
      .def_property_readonly("state", &H::state, "z (for the LQG: x[k+1|k])")
      .def("matrices", &H::matrices,
           "the coefficients as held (rounded to the dtype), what its step reads: literal form F, G, H, J, P, Q, "
           "S, Z0; folded form PF, PGS, HF, HGJ, Q, Z0; empty for the open loop")
      .def_property_readonly("info", &H::info, "the header's parameters and identity")
      .def("__getattr__", [](const H& c, const std::string& key) -> py::object {
        py::dict d = c.info();
        if (d.contains(key)) return d[key.c_str()];
        throw py::attribute_error(key);
      })
      .def("__repr__", [name](const H& c) {
        py::dict d = c.info();
        return std::string("<smartbeam._firmware.") + name + " " + py::str(d["name"]).cast<std::string>() + " " +
               py::str(d["scenario"]).cast<std::string>() + " " + py::str(d["form"]).cast<std::string>() + ">";
      });
}

template <class Plant>
void bind_plant(py::module_& m, const char* name, const char* doc, const sb::PlantSpec& spec) {
  using Scalar = typename Plant::scalar_type;
  py::class_<Plant> cls(m, name, doc);
  cls.def(py::init([spec]() { return Plant(spec); }))
      .def(
          "reset",
          [](Plant& p, py::object x0, Scalar held_u, Scalar held_f) {
            if (x0.is_none()) {
              p.reset();
              if (held_u != Scalar(0) || held_f != Scalar(0)) {
                const std::vector<double> zero(static_cast<size_t>(Plant::nx), 0.0);
                p.reset(zero.data(), held_u, held_f);
              }
              return;
            }
            const InArray<double> a = x0.cast<InArray<double>>();
            if (a.ndim() != 1 || a.shape(0) != Plant::nx)
              throw py::value_error("x0 must be a 1-D array of NX = " + std::to_string(Plant::nx) + " values");
            p.reset(a.data(), held_u, held_f);
          },
          py::arg("x0") = py::none(), py::arg("held_u") = Scalar(0), py::arg("held_f") = Scalar(0),
          "Rest, or the interleaved state x0 [eta_1, eta_1', ...]; held_u [V], held_f [N]: the input w_{-1} "
          "held before the first sample, which the first output sees through D.")
      .def(
          "reset_initial",
          [spec](Plant& p) { p.reset(spec.x0_initial, Scalar(0), static_cast<Scalar>(spec.initial_force_n)); },
          "The initial-field state, holding force [0, INITIAL_FORCE_N] held (the first sample sees it).")
      .def(
          "step",
          [](Plant& p, Scalar u, Scalar f) {
            const auto y = p.step(u, f);
            return py::make_tuple(y.sensor_v, y.tip_m);
          },
          py::arg("u"), py::arg("F"),
          "y_k = C x_k + D w_{k-1}, then x_{k+1} = Ad x_k + Bd [u, F] and w_k = [u, F]; returns y_k = "
          "(sensor [V], tip [m]).")
      .def("advance", &Plant::advance, py::arg("u"), py::arg("F"), "x <- Ad x + Bd [u, F]; [u, F] is held.")
      .def(
          "output",
          [](const Plant& p) {
            const auto y = p.output();
            return py::make_tuple(y.sensor_v, y.tip_m);
          },
          "(sensor [V], tip [m]) = C x + D w of the current state and held input.")
      .def(
          "run",
          [](Plant& p, const InArray<Scalar>& u, const InArray<Scalar>& f) {
            const Scalar* pu = data_1d(u, "u");
            const Scalar* pf = data_1d(f, "F");
            if (u.shape(0) != f.shape(0)) throw py::value_error("u and F must have the same length");
            const py::ssize_t n = u.shape(0);
            py::array_t<Scalar> sensor(n), tip(n);
            Scalar* ps = sensor.mutable_data();
            Scalar* pt = tip.mutable_data();
            {
              py::gil_scoped_release nogil;
              for (py::ssize_t i = 0; i < n; ++i) {
                const auto y = p.step(pu[i], pf[i]);
                ps[i] = y.sensor_v;
                pt[i] = y.tip_m;
              }
            }
            return py::make_tuple(sensor, tip);
          },
          py::arg("u"), py::arg("F"), "step() over arrays of inputs from the current state: (sensor, tip).")
      .def_property_readonly("state", [](const Plant& p) { return to_numpy(p.state()); }, "interleaved x")
      .def_property_readonly_static("n_modes", [](py::object) { return Plant::n_modes; })
      .def_property_readonly_static("nx", [](py::object) { return Plant::nx; })
      .def_property_readonly("rate_hz", &Plant::rate_hz)
      .def_property_readonly("ts_s", &Plant::ts_s)
      .def_property_readonly("noise_std_n", [spec](const Plant&) { return spec.noise_std_n; })
      .def_property_readonly("noise_hold_steps", [spec](const Plant&) { return spec.noise_hold_steps; })
      .def_property_readonly("initial_tip_m", [spec](const Plant&) { return spec.initial_tip_m; })
      .def_property_readonly("initial_force_n", [spec](const Plant&) { return spec.initial_force_n; })
      .def_property_readonly("held", [](const Plant& p) { return py::make_tuple(p.held_u(), p.held_f()); },
                             "the held input w = (u [V], F [N]) the output sees through D")
      .def_property_readonly("D",
                             [spec](const Plant&) {
                               py::array_t<double> a({2, 2});
                               for (int j = 0; j < 4; ++j) a.mutable_data()[j] = spec.D[j];
                               return a;
                             })
      .def_property_readonly("x0_initial",
                             [spec](const Plant&) {
                               py::array_t<double> a(Plant::nx);
                               for (int j = 0; j < Plant::nx; ++j) a.mutable_data()[j] = spec.x0_initial[j];
                               return a;
                             })
      .def_property_readonly("dtype", [](const Plant&) { return std::string(dtype_name<Scalar>()); });
}


// ---- A user's own controller and plant: the contract's arrays from Python, shapes and values checked here,
// then the same fixed-size firmware types as the generated headers (dispatched on NZ / N_MODES at run time).
// Each size is one instantiation (compile time): up to 12 controller states (6 modes of LQG) and 16 modes.
constexpr int kMaxUserNz = 12;
constexpr int kMaxUserModes = 16;

std::string shape_str(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

// The array `name` as doubles with exactly `n` values, accepted in the shapes `allowed` (each a list of dims).
InArray<double> contract_array(const py::object& obj, const char* name, py::ssize_t n,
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

template <class Scalar, int NZ = 1>
std::unique_ptr<ControllerHandle<Scalar>> user_handle(const sb::ControllerSpec& spec, sb::Form form, py::dict meta) {
  if (spec.nz == NZ) {  // the firmware's (folded) form only: one instantiation per size
    (void)form;
    return std::make_unique<Handle<sb::Controller<Scalar, NZ, sb::Form::folded>>>(
        sb::Controller<Scalar, NZ, sb::Form::folded>(spec), meta);
  }
  if constexpr (NZ < kMaxUserNz) {
    return user_handle<Scalar, NZ + 1>(spec, form, meta);
  } else {
    throw py::value_error("NZ = " + std::to_string(spec.nz) + ": the bindings hold controllers of 1.." +
                          std::to_string(kMaxUserNz) + " states");
  }
}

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

template <class Scalar, int N = 1>
std::unique_ptr<PlantHandle<Scalar>> user_plant_handle(const sb::PlantSpec& spec, bool dense) {
  if (spec.n_modes == N) {  // the firmware's block plant only: one instantiation per size
    (void)dense;
    return std::make_unique<PlantBox<sb::BlockPlant<Scalar, N>>>(spec);
  }
  if constexpr (N < kMaxUserModes) {
    return user_plant_handle<Scalar, N + 1>(spec, dense);
  } else {
    throw py::value_error("N_MODES = " + std::to_string(spec.n_modes) + ": the bindings hold plants of 1.." +
                          std::to_string(kMaxUserModes) + " modes");
  }
}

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

template <class Scalar>
void bind_user_plant(py::module_& m, const char* name) {
  using H = PlantHandle<Scalar>;
  py::class_<H>(m, name, "A user's discrete plant (user_plant()): inputs u [V], F [N]; outputs sensor [V], tip [m].")
      .def(
          "reset",
          [](H& p, py::object x0, Scalar held_u, Scalar held_f) {
            if (x0.is_none()) return p.reset(nullptr, held_u, held_f);
            const InArray<double> a = contract_array(x0, "x0", p.nx(), {{p.nx()}}, "(NX,)");
            p.reset(a.data(), held_u, held_f);
          },
          py::arg("x0") = py::none(), py::arg("held_u") = 0.0, py::arg("held_f") = 0.0,
          "Rest, or the interleaved state x0 with the inputs w_{-1} = [held_u, held_f] held before step 0 (the "
          "feedthrough D sees them in y_0; the initial field: held_f = the header's INITIAL_FORCE_N).")
      .def("step",
           [](H& p, Scalar u, Scalar f) {
             const auto y = p.output();
             p.advance(u, f);
             return py::make_tuple(y.sensor_v, y.tip_m);
           },
           py::arg("u"), py::arg("F"), "y_k = C x_k, then x_{k+1} = Ad x_k + Bd [u, F]; returns y_k.")
      .def("output", [](const H& p) { const auto y = p.output(); return py::make_tuple(y.sensor_v, y.tip_m); })
      .def_property_readonly("state", &H::state)
      .def_property_readonly("nx", &H::nx)
      .def_property_readonly("ts_s", &H::ts_s);
}

#if defined(SMARTBEAM_BINDINGS_HAVE_GENERATED)
namespace bi = smartbeam::builtin;

std::string class_label(bi::Name n) {
  std::string s = bi::name_label(n);  // "LQG-x" -> "LQG_x"
  for (char& c : s)
    if (c == '-') c = '_';
  return s;
}

bi::Name parse_name(const std::string& s) {
  bi::Name n;
  if (!bi::parse_name(s.c_str(), &n))
    throw py::value_error("controller '" + s + "': allowed LQG-x, LQG-y, CGVF, CAVF, open");
  return n;
}
bi::Scenario parse_scenario(const std::string& s) {
  bi::Scenario c;
  if (!bi::parse_scenario(s.c_str(), &c)) throw py::value_error("scenario '" + s + "': allowed initial, white-noise");
  return c;
}
bool parse_f64(const std::string& dtype) {
  if (dtype == "float64" || dtype == "double" || dtype == "f64") return true;
  if (dtype == "float32" || dtype == "float" || dtype == "f32") return false;
  throw py::value_error("dtype '" + dtype + "': allowed float64, float32");
}
// A dtype as numpy spells it too: a name, np.float32, np.dtype("float64").
bool parse_f64(const py::object& dtype) {
  if (py::isinstance<py::str>(dtype)) return parse_f64(dtype.cast<std::string>());
  std::string name;
  try {
    name = py::dtype::from_args(dtype).attr("name").cast<std::string>();
  } catch (const py::error_already_set&) {
    throw py::value_error("dtype " + py::repr(dtype).cast<std::string>() + ": allowed float64, float32");
  }
  return parse_f64(name);
}
sb::Form parse_form(const std::string& form) {
  if (form == "folded") return sb::Form::folded;
  if (form == "literal") return sb::Form::literal;
  throw py::value_error("form '" + form + "': allowed folded, literal");
}

template <class Tag, class Scalar, sb::Form FORM>
struct CtrlType {
  using type = sb::ControllerFor<Tag, Scalar, FORM>;
  static type make() { return sb::make_controller<Tag, Scalar, FORM>(); }
};
template <class Scalar, sb::Form FORM>
struct CtrlType<bi::OpenData, Scalar, FORM> {
  using type = sb::OpenController<Scalar>;
  static type make() { return type(); }
};

template <class Scalar>
std::unique_ptr<ControllerHandle<Scalar>> make_handle(bi::Name n, bi::Scenario s, sb::Form form) {
  py::dict meta;
  meta["name"] = bi::name_label(n);
  meta["scenario"] = bi::scenario_label(s);
  meta["form"] = form == sb::Form::folded ? "folded" : "literal";
  return bi::visit_controller(n, s, [&](auto tag) -> std::unique_ptr<ControllerHandle<Scalar>> {
    using Tag = decltype(tag);
    if constexpr (std::is_same<Tag, bi::OpenData>::value) {
      meta["symbol"] = "open";
      meta["form"] = "none";
      return std::make_unique<Handle<sb::OpenController<Scalar>>>(sb::OpenController<Scalar>(), meta);
    } else {
      const sb::ControllerSpec spec = Tag::spec();
      meta["symbol"] = spec.symbol;
      meta["input_hash"] = spec.input_hash;
      meta["generator_version"] = spec.generator_version;
      if (form == sb::Form::literal)
        return std::make_unique<Handle<typename CtrlType<Tag, Scalar, sb::Form::literal>::type>>(
            CtrlType<Tag, Scalar, sb::Form::literal>::make(), meta);
      return std::make_unique<Handle<typename CtrlType<Tag, Scalar, sb::Form::folded>::type>>(
          CtrlType<Tag, Scalar, sb::Form::folded>::make(), meta);
    }
  });
}

template <class Tag, class Scalar, sb::Form FORM>
py::object closed_loop_run(bi::Scenario sc, py::object forces, py::object seed, py::object n_steps_obj,
                           const sb::LoopEffects& fx) {
  auto ctrl = CtrlType<Tag, Scalar, FORM>::make();
  bi::ScenarioConfig<Scalar> cfg;
  cfg.scenario = sc;
  cfg.effects = fx;
  if (const char* e = bi::scenario_effects(ctrl, fx).error()) throw py::value_error(e);
  InArray<Scalar> f;
  if (!forces.is_none()) {
    if (!seed.is_none()) throw py::value_error("give forces or seed, not both");
    f = forces.cast<InArray<Scalar>>();
    cfg.forces = data_1d(f, "forces");
    cfg.n_forces = f.shape(0);
  }
  if (!seed.is_none()) {
    // The seed is an unsigned 64-bit integer: anything else is a ValueError naming it, not a cast error.
    const bool is_int = py::isinstance<py::int_>(seed) && !py::isinstance<py::bool_>(seed);
    if (!is_int || seed < py::int_(0) || seed > py::int_(std::numeric_limits<std::uint64_t>::max()))
      throw py::value_error("seed must be an integer in [0, 2**64 - 1], got " + std::string(py::repr(seed)));
    cfg.seed = seed.cast<std::uint64_t>();
  }
  const sb::PlantSpec ps = bi::PlantData::spec();
  long long n = 0;
  if (!n_steps_obj.is_none()) {
    n = n_steps_obj.cast<long long>();
  } else {
    n = cfg.forces ? static_cast<long long>(cfg.n_forces) : std::llround(2.0 * ps.rate_hz);  // the executable's 2 s
  }
  if (n < 0) throw py::value_error("n_steps must be >= 0");
  py::array_t<double> t(n);
  py::array_t<Scalar> tip(n), sensor(n), u(n);
  py::array_t<std::uint8_t> fault(n);
  sb::LoopBuffers<Scalar> b;
  b.t_s = t.mutable_data();
  b.tip_m = tip.mutable_data();
  b.sensor_v = sensor.mutable_data();
  b.u_v = u.mutable_data();
  b.fault = fault.mutable_data();
  {
    py::gil_scoped_release nogil;
    bi::with_scenario_loop(ctrl, cfg, [&](auto& loop) { loop.run_into(n, b); });
  }
  return py::make_tuple(t, tip, sensor, u, fault);
}
#endif

}  // namespace

PYBIND11_MODULE(_firmware, m) {
  m.doc() = "smartbeam firmware (C++/Eigen) bound for tests against the Python reference";
  m.attr("abi_version") = 1;
  m.attr("FAULT_NONE") = static_cast<int>(sb::Fault::none);
  m.attr("FAULT_NON_FINITE_INPUT") = static_cast<int>(sb::Fault::non_finite_input);
  m.attr("FAULT_INPUT_OUT_OF_RANGE") = static_cast<int>(sb::Fault::input_out_of_range);
  m.attr("FAULT_NON_FINITE_STATE") = static_cast<int>(sb::Fault::non_finite_state);

  // The contract's white noise.
  m.def("splitmix64", &sb::noise::splitmix64, py::arg("seed"), py::arg("i"), "The contract's splitmix64 of counter i.");
  m.def(
      "uniforms",
      [](std::uint64_t seed, std::uint64_t start, py::ssize_t count) {
        if (count < 0) throw py::value_error("count must be >= 0");
        py::array_t<double> a(count);
        double* d = a.mutable_data();
        for (py::ssize_t i = 0; i < count; ++i) d[i] = sb::noise::uniform(seed, start + static_cast<std::uint64_t>(i));
        return a;
      },
      py::arg("seed"), py::arg("start"), py::arg("count"), "u_i for i in [start, start + count).");
  m.def(
      "normals",
      [](std::uint64_t seed, py::ssize_t count) {
        if (count < 0) throw py::value_error("count must be >= 0");
        py::array_t<double> a(count);
        double* d = a.mutable_data();
        for (py::ssize_t j = 0; j < count; ++j) d[j] = sb::noise::standard_normal(seed, static_cast<std::uint64_t>(j));
        return a;
      },
      py::arg("seed"), py::arg("count"), "g_0 .. g_{count-1}.");
  m.def(
      "held_force",
      [](std::uint64_t seed, py::ssize_t n_steps, long long hold_steps, double std_n) {
        if (n_steps < 0) throw py::value_error("n_steps must be >= 0");
        if (hold_steps < 1) throw py::value_error("hold_steps must be >= 1");
        py::array_t<double> a(n_steps);
        double* d = a.mutable_data();
        sb::WhiteNoiseForce<double> f(seed, std_n, hold_steps);
        for (py::ssize_t k = 0; k < n_steps; ++k) d[k] = f(k);
        return a;
      },
      py::arg("seed"), py::arg("n_steps"), py::arg("hold_steps"), py::arg("std"),
      "The tip force std * g_{floor(k / hold_steps)} for k < n_steps (as the firmware loop draws it, in double).");

  bind_handle<double>(m, "Controller_f64");
  bind_handle<float>(m, "Controller_f32");
  auto open_meta = [] {
    py::dict meta;
    meta["name"] = "open";
    meta["scenario"] = "any";
    meta["form"] = "none";
    meta["symbol"] = "open";
    return meta;
  };
  m.def(
      "Open_f64",
      [open_meta](double y_max_v) -> std::unique_ptr<ControllerHandle<double>> {
        if (!(y_max_v > 0)) throw py::value_error("y_max_v must be > 0 (NaN would disable the range check)");
        return std::make_unique<Handle<sb::OpenController<double>>>(sb::OpenController<double>(y_max_v), open_meta());
      },
      py::arg("y_max_v") = std::numeric_limits<double>::infinity(),
      "The open loop: always 0 V, with the input checks of every controller (non-finite sample: fault 1; "
      "abs(y) > y_max_v: fault 2; latched until reset). Default y_max_v: +inf (no range check).");
  m.def(
      "Open_f32",
      [open_meta](float y_max_v) -> std::unique_ptr<ControllerHandle<float>> {
        if (!(y_max_v > 0)) throw py::value_error("y_max_v must be > 0 (NaN would disable the range check)");
        return std::make_unique<Handle<sb::OpenController<float>>>(sb::OpenController<float>(y_max_v), open_meta());
      },
      py::arg("y_max_v") = std::numeric_limits<float>::infinity(), "As Open_f64, in float.");

  // A user's own controller, plant and their closed loop (the contract's arrays; shapes checked).
  bind_user_plant<double>(m, "UserPlant_f64");
  bind_user_plant<float>(m, "UserPlant_f32");
  m.def(
      "user_controller",
      [](py::object F, py::object G, py::object H, py::object J, py::object P, py::object Q, py::object S,
         py::object Z0, double u_max_v, double y_max_v, double rate_hz, int law, double amplitude_v,
         long long on_start_step, long long on_stop_step, const std::string& dtype, const std::string& form,
         const std::string& name, long long sat_watchdog_steps) -> py::object {
        const InArray<double> Fa = InArray<double>::ensure(F);
        if (!Fa || Fa.ndim() != 2 || Fa.shape(0) != Fa.shape(1) || Fa.shape(0) < 1)
          throw py::value_error("F must be a square (NZ, NZ) array with NZ >= 1");
        const py::ssize_t nz = Fa.shape(0);
        const std::string v = "(" + std::to_string(nz) + ",)";
        const std::string mm = "(" + std::to_string(nz) + ", " + std::to_string(nz) + ")";
        const auto f_ = contract_array(F, "F", nz * nz, {{nz, nz}}, mm);
        const auto g_ = contract_array(G, "G", nz, {{nz}, {nz, 1}}, v);
        const auto h_ = contract_array(H, "H", nz, {{nz}, {1, nz}}, v + " or (1, " + std::to_string(nz) + ")");
        const auto j_ = contract_array(J, "J", 1, {{}, {1}, {1, 1}}, "a scalar or (1,)");
        const auto p_ = contract_array(P, "P", nz * nz, {{nz, nz}}, mm);
        const auto q_ = contract_array(Q, "Q", nz, {{nz}, {nz, 1}}, v);
        const auto s_ = contract_array(S, "S", nz, {{nz}, {nz, 1}}, v);
        InArray<double> z_ = Z0.is_none() ? InArray<double>(nz) : contract_array(Z0, "Z0", nz, {{nz}, {nz, 1}}, v);
        if (Z0.is_none()) std::fill(z_.mutable_data(), z_.mutable_data() + nz, 0.0);
        if (!(u_max_v > 0) || !std::isfinite(u_max_v)) throw py::value_error("u_max_v must be a finite voltage > 0");
        if (!(y_max_v > 0)) throw py::value_error("y_max_v must be > 0 (inf: no range check)");
        if (!(rate_hz > 0) || !std::isfinite(rate_hz)) throw py::value_error("rate_hz must be a finite rate > 0");
        if (law != 0 && law != 1) throw py::value_error("law must be 0 (linear) or 1 (sign)");
        if (on_start_step < 0 || (on_stop_step != -1 && on_stop_step < on_start_step))
          throw py::value_error("on window: 0 <= on_start_step and on_stop_step = -1 or >= on_start_step");
        if (law == 1 && !(amplitude_v > 0)) throw py::value_error("the sign law needs amplitude_v > 0");
        if (sat_watchdog_steps < 0) throw py::value_error("sat_watchdog_steps must be >= 0 (0: no watchdog)");
        if (form != "folded") throw py::value_error("form '" + form + "': a user's controller runs the firmware's folded form");
        const sb::Form fm = sb::Form::folded;
        const sb::ControllerSpec spec{"user", "user", "user", static_cast<int>(nz), rate_hz, 1.0 / rate_hz, law,
                                      amplitude_v, on_start_step, on_stop_step, u_max_v, y_max_v, f_.data(),
                                      g_.data(), h_.data(), j_.data(), p_.data(), q_.data(), s_.data(), z_.data(),
                                      static_cast<sb::StepIndex>(sat_watchdog_steps)};
        py::dict meta;
        meta["name"] = name;
        meta["scenario"] = "user";
        meta["form"] = form;
        meta["symbol"] = "user";
        if (dtype == "float64" || dtype == "double" || dtype == "f64") return py::cast(user_handle<double>(spec, fm, meta));
        if (dtype == "float32" || dtype == "float" || dtype == "f32") return py::cast(user_handle<float>(spec, fm, meta));
        throw py::value_error("dtype '" + dtype + "': allowed float64, float32");
      },
      py::arg("F"), py::arg("G"), py::arg("H"), py::arg("J"), py::arg("P"), py::arg("Q"), py::arg("S"),
      py::arg("Z0") = py::none(), py::kw_only(), py::arg("u_max_v"), py::arg("y_max_v"), py::arg("rate_hz"),
      py::arg("law") = 0, py::arg("amplitude_v") = 0.0, py::arg("on_start_step") = 0, py::arg("on_stop_step") = -1,
      py::arg("dtype") = "float64", py::arg("form") = "folded", py::arg("name") = "user",
      py::arg("sat_watchdog_steps") = 0,
      "A firmware controller from the contract's arrays (GENERATED_HEADERS.md): F, P (NZ, NZ); G, Q, S, Z0 (NZ,); "
      "H (NZ,) or (1, NZ); J scalar; NZ 1..12; the firmware's folded form; sat_watchdog_steps: fault 4 after this "
      "many clipped steps in a row (0: none). Shapes and values are checked (ValueError naming the array).");
  m.def(
      "user_plant",
      [](py::object Ad, py::object Bd, py::object C, py::object D, double rate_hz, const std::string& dtype,
         bool dense) -> py::object {
        const InArray<double> A0 = InArray<double>::ensure(Ad);
        if (!A0 || A0.ndim() != 3 || A0.shape(1) != 2 || A0.shape(2) != 2 || A0.shape(0) < 1)
          throw py::value_error("Ad must be the per-mode 2x2 blocks, shape (N_MODES, 2, 2)");
        const py::ssize_t n = A0.shape(0), nx = 2 * n;
        const std::string blk = "(" + std::to_string(n) + ", 2, 2)";
        const auto a_ = contract_array(Ad, "Ad", 4 * n, {{n, 2, 2}}, blk);
        const auto b_ = contract_array(Bd, "Bd", 4 * n, {{n, 2, 2}}, blk + " (columns u [V], F [N])");
        const auto c_ = contract_array(C, "C", 2 * nx, {{2, nx}}, "(2, " + std::to_string(nx) + ")");
        InArray<double> d_ = D.is_none() ? InArray<double>(4) : contract_array(D, "D", 4, {{2, 2}}, "(2, 2)");
        if (D.is_none()) std::fill(d_.mutable_data(), d_.mutable_data() + 4, 0.0);
        if (!(rate_hz > 0) || !std::isfinite(rate_hz)) throw py::value_error("rate_hz must be a finite rate > 0");
        InArray<double> zeros(nx);
        std::fill(zeros.mutable_data(), zeros.mutable_data() + nx, 0.0);
        if (dense) throw py::value_error("dense: a user's plant runs the firmware's block form only");
        const sb::PlantSpec spec{"user", "user", "user", static_cast<int>(n), static_cast<int>(nx), rate_hz,
                                 1.0 / rate_hz, 0.0, 1, 0.0, 0.0, a_.data(), b_.data(), c_.data(), d_.data(),
                                 zeros.data(), zeros.data(), zeros.data()};
        if (dtype == "float64" || dtype == "double" || dtype == "f64") return py::cast(user_plant_handle<double>(spec, dense));
        if (dtype == "float32" || dtype == "float" || dtype == "f32") return py::cast(user_plant_handle<float>(spec, dense));
        throw py::value_error("dtype '" + dtype + "': allowed float64, float32");
      },
      py::arg("Ad"), py::arg("Bd"), py::arg("C"), py::arg("D") = py::none(), py::kw_only(), py::arg("rate_hz"),
      py::arg("dtype") = "float64", py::arg("dense") = false,
      "A firmware block plant from the plant header's arrays: Ad, Bd per-mode 2x2 blocks (N_MODES, 2, 2), C (2, NX) "
      "in the interleaved state order, D (2, 2) on the inputs held over the previous interval (default zeros); N_MODES 1..16. dense: not offered for a "
      "user's plant (ValueError).");
  auto user_loop = [](auto& ctrl, auto& plant, long long n, py::object forces) {
    using Scalar = typename std::remove_reference_t<decltype(plant)>::scalar_type;
    if (n < 0) throw py::value_error("n_steps must be >= 0");
    InArray<Scalar> f;
    const Scalar* fp = nullptr;
    py::ssize_t nf = 0;
    if (!forces.is_none()) {
      f = forces.cast<InArray<Scalar>>();
      fp = data_1d(f, "forces");
      nf = f.shape(0);
    }
    py::array_t<double> t(n);
    py::array_t<Scalar> tip(n), sensor(n), u(n);
    py::array_t<std::uint8_t> fault(n);
    sb::LoopBuffers<Scalar> b;
    b.t_s = t.mutable_data();
    b.tip_m = tip.mutable_data();
    b.sensor_v = sensor.mutable_data();
    b.u_v = u.mutable_data();
    b.fault = fault.mutable_data();
    CtrlRef<Scalar> c{ctrl};
    PlantRef<Scalar> p{plant};
    sb::ArrayForce<Scalar> dist(fp, nf);
    {
      py::gil_scoped_release nogil;
      sb::make_loop(p, c, dist, plant.ts_s()).run_into(n, b);
    }
    return py::make_tuple(t, tip, sensor, u, fault);
  };
  m.def("user_closed_loop",
        [user_loop](ControllerHandle<double>& c, PlantHandle<double>& p, long long n, py::object f) { return user_loop(c, p, n, f); },
        py::arg("controller"), py::arg("plant"), py::arg("n_steps"), py::arg("forces") = py::none(),
        "The contract's closed loop of a controller and a plant from their current states (reset them first): "
        "(t, tip, sensor, u, fault) over n_steps; forces: F_k (0 after its end).");
  m.def("user_closed_loop",
        [user_loop](ControllerHandle<float>& c, PlantHandle<float>& p, long long n, py::object f) { return user_loop(c, p, n, f); },
        py::arg("controller"), py::arg("plant"), py::arg("n_steps"), py::arg("forces") = py::none());

#if defined(SMARTBEAM_BINDINGS_HAVE_GENERATED)
  m.attr("has_generated") = true;
  m.def(
      "convert",
      [](const InArray<double>& x, int bits, double range_v, const py::object& dtype) -> py::object {
        const double* px = data_1d(x, "x");
        sb::LoopEffects e;
        e.adc_bits = bits;
        e.adc_range_v = range_v;
        if (const char* err = e.error()) throw py::value_error(err);
        const py::ssize_t n = x.shape(0);
        if (parse_f64(dtype)) {
          const sb::Converter<double> c(bits, range_v);
          py::array_t<double> y(n);
          for (py::ssize_t i = 0; i < n; ++i) y.mutable_data()[i] = c(px[i]);
          return std::move(y);
        }
        const sb::Converter<float> c(bits, range_v);
        py::array_t<float> y(n);
        for (py::ssize_t i = 0; i < n; ++i) y.mutable_data()[i] = c(static_cast<float>(px[i]));
        return std::move(y);
      },
      py::arg("x"), py::arg("bits"), py::arg("range_v"), py::arg("dtype") = "float64",
      "The rig's ADC / DAC (rig.hpp): mid-tread, saturating, round half away from zero, in dtype (x is cast to "
      "it first).");

  const sb::PlantSpec ps = bi::PlantData::spec();
  m.attr("input_hash") = std::string(ps.input_hash);
  m.attr("generator_version") = std::string(ps.generator_version);
  py::list names, scenarios;
  for (bi::Name n : bi::kNames) names.append(bi::name_label(n));
  for (bi::Scenario s : bi::kScenarios) scenarios.append(bi::scenario_label(s));
  m.attr("controller_names") = names;
  m.attr("scenarios") = scenarios;

  // One factory per header and dtype, named after it: LQG_x_initial_f64(), CAVF_white_noise_f32(), ...
  for (bi::Name n : bi::kNames) {
    if (n == bi::Name::open) continue;
    for (bi::Scenario s : bi::kScenarios) {
      const std::string base = class_label(n) + "_" + bi::scenario_id(s);
      const std::string doc = std::string("The ") + bi::name_label(n) + " controller of the " +
                              bi::scenario_label(s) + " scenario (smartbeam_" + bi::name_id(n) + "_" +
                              bi::scenario_id(s) + ".h), ";
      m.def((base + "_f64").c_str(), [n, s](const std::string& form) { return make_handle<double>(n, s, parse_form(form)); },
            py::arg("form") = "folded", (doc + "double.").c_str());
      m.def((base + "_f32").c_str(), [n, s](const std::string& form) { return make_handle<float>(n, s, parse_form(form)); },
            py::arg("form") = "folded", (doc + "float.").c_str());
    }
  }

  m.def(
      "controller",
      [](const std::string& name, const std::string& scenario, const py::object& dtype,
         const std::string& form) -> py::object {
        const bi::Name n = parse_name(name);
        const bi::Scenario s = parse_scenario(scenario);
        const sb::Form fm = parse_form(form);
        if (parse_f64(dtype)) return py::cast(make_handle<double>(n, s, fm));
        return py::cast(make_handle<float>(n, s, fm));
      },
      py::arg("name"), py::arg("scenario"), py::arg("dtype") = "float64", py::arg("form") = "folded",
      "The firmware controller of the header for (name, scenario): LQG-x, LQG-y, CGVF, CAVF or open "
      "(0 V; no range check). form: folded (the firmware's) or literal (the contract's products as written).");

  const char* block_doc =
      "The discrete truth plant of smartbeam_plant.h, block diagonal (the firmware's). Inputs u [V], F [N]; "
      "outputs sensor [V], tip [m]; state interleaved per mode.";
  const char* dense_doc = "The same plant with dense NX x NX matrices (the benchmark's comparison).";
  bind_plant<sb::BlockPlantFor<bi::PlantData, double>>(m, "Plant_f64", block_doc, ps);
  bind_plant<sb::BlockPlantFor<bi::PlantData, float>>(m, "Plant_f32", block_doc, ps);
  bind_plant<sb::DensePlantFor<bi::PlantData, double>>(m, "DensePlant_f64", dense_doc, ps);
  bind_plant<sb::DensePlantFor<bi::PlantData, float>>(m, "DensePlant_f32", dense_doc, ps);
  m.def(
      "plant",
      [m](const py::object& dtype, bool dense) {
        const bool f64 = parse_f64(dtype);
        const char* cls = dense ? (f64 ? "DensePlant_f64" : "DensePlant_f32") : (f64 ? "Plant_f64" : "Plant_f32");
        return m.attr(cls)();
      },
      py::arg("dtype") = "float64", py::arg("dense") = false);

  m.def(
      "closed_loop",
      [](const std::string& controller, const std::string& scenario, py::object forces, py::object seed,
         py::object n_steps, const py::object& dtype, const std::string& form, int delay_samples, int adc_bits,
         double adc_range_v, int dac_bits, double dac_range_v) -> py::object {
        const bi::Name n = parse_name(controller);
        const bi::Scenario s = parse_scenario(scenario);
        const bool f64 = parse_f64(dtype);
        const sb::Form fm = parse_form(form);
        sb::LoopEffects fx;
        fx.delay_samples = delay_samples;
        fx.adc_bits = adc_bits;
        fx.adc_range_v = adc_range_v;
        fx.dac_bits = dac_bits;
        fx.dac_range_v = dac_range_v;
        return bi::visit_controller(n, s, [&](auto tag) -> py::object {
          using Tag = decltype(tag);
          if (!f64) {
            if (fm == sb::Form::literal)
              return closed_loop_run<Tag, float, sb::Form::literal>(s, forces, seed, n_steps, fx);
            return closed_loop_run<Tag, float, sb::Form::folded>(s, forces, seed, n_steps, fx);
          }
          if (fm == sb::Form::literal)
            return closed_loop_run<Tag, double, sb::Form::literal>(s, forces, seed, n_steps, fx);
          return closed_loop_run<Tag, double, sb::Form::folded>(s, forces, seed, n_steps, fx);
        });
      },
      py::arg("controller"), py::arg("scenario"), py::arg("forces") = py::none(), py::arg("seed") = py::none(),
      py::arg("n_steps") = py::none(), py::arg("dtype") = "float64", py::arg("form") = "folded",
      py::arg("delay_samples") = 0, py::arg("adc_bits") = 0, py::arg("adc_range_v") = 0.0, py::arg("dac_bits") = 0,
      py::arg("dac_range_v") = 0.0,
      "The closed loop of the native executable: (t, tip, sensor, u, fault) arrays over n_steps. initial: from "
      "the initial field, no force; white-noise: from rest, the held white noise of seed (default 1). forces "
      "(1-D array) replaces the disturbance (F_k = forces[k], 0 after its end; not with seed). n_steps defaults to "
      "len(forces), else 2 s. tip/sensor/u in dtype; t float64; fault uint8 (the code after each step). The "
      "rig (all off by default): delay_samples (0 to 16), adc_bits / dac_bits (2 to 24; 0: none), adc_range_v / "
      "dac_range_v (0: the controller's Y_MAX / U_MAX). u is the applied voltage, sensor the sample before the ADC.");
#else
  m.attr("has_generated") = false;
#endif
}
