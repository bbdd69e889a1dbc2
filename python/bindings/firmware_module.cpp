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
//       reset(x0=None), reset_initial(), step(u, F) -> (sensor, tip) of the state *before* the step,
//       advance(u, F), output() -> (sensor, tip), state, run(u, F) -> (sensor, tip), and the header's data
//   plant(dtype="float64", dense=False)
//   closed_loop(controller, scenario, forces=None, seed=None, n_steps=None, dtype="float64", form="folded")
//       -> (t, tip, sensor, u, fault), the loop of the native executable
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstdint>
#include <limits>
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
      d["F"] = to_numpy(c.F());
      d["G"] = to_numpy(c.G());
      d["H"] = to_numpy(c.H());
      d["J"] = c.J();
      d["P"] = to_numpy(c.P());
      d["Q"] = to_numpy(c.Q());
      d["S"] = to_numpy(c.S());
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
      .def("matrices", &H::matrices, "F, G, H, J, P, Q, S, Z0 as held (rounded to the dtype); empty for the open loop")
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
          [](Plant& p, py::object x0) {
            if (x0.is_none()) {
              p.reset();
              return;
            }
            const InArray<double> a = x0.cast<InArray<double>>();
            if (a.ndim() != 1 || a.shape(0) != Plant::nx)
              throw py::value_error("x0 must be a 1-D array of NX = " + std::to_string(Plant::nx) + " values");
            p.reset(a.data());
          },
          py::arg("x0") = py::none(), "Rest, or the interleaved state x0 [eta_1, eta_1', ...].")
      .def("reset_initial", [spec](Plant& p) { p.reset(spec.x0_initial); }, "The initial-field state.")
      .def(
          "step",
          [](Plant& p, Scalar u, Scalar f) {
            const auto y = p.step(u, f);
            return py::make_tuple(y.sensor_v, y.tip_m);
          },
          py::arg("u"), py::arg("F"),
          "y_k = C x_k, then x_{k+1} = Ad x_k + Bd [u, F]; returns y_k = (sensor [V], tip [m]).")
      .def("advance", &Plant::advance, py::arg("u"), py::arg("F"), "x <- Ad x + Bd [u, F].")
      .def(
          "output",
          [](const Plant& p) {
            const auto y = p.output();
            return py::make_tuple(y.sensor_v, y.tip_m);
          },
          "(sensor [V], tip [m]) = C x of the current state.")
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
      .def_property_readonly("x0_initial",
                             [spec](const Plant&) {
                               py::array_t<double> a(Plant::nx);
                               for (int j = 0; j < Plant::nx; ++j) a.mutable_data()[j] = spec.x0_initial[j];
                               return a;
                             })
      .def_property_readonly("dtype", [](const Plant&) { return std::string(dtype_name<Scalar>()); });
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
py::object closed_loop_run(bi::Scenario sc, py::object forces, py::object seed, py::object n_steps_obj) {
  auto ctrl = CtrlType<Tag, Scalar, FORM>::make();
  bi::ScenarioConfig<Scalar> cfg;
  cfg.scenario = sc;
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

#if defined(SMARTBEAM_BINDINGS_HAVE_GENERATED)
  m.attr("has_generated") = true;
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
         py::object n_steps, const py::object& dtype, const std::string& form) -> py::object {
        const bi::Name n = parse_name(controller);
        const bi::Scenario s = parse_scenario(scenario);
        const bool f64 = parse_f64(dtype);
        const sb::Form fm = parse_form(form);
        return bi::visit_controller(n, s, [&](auto tag) -> py::object {
          using Tag = decltype(tag);
          if (!f64) {
            if (fm == sb::Form::literal) return closed_loop_run<Tag, float, sb::Form::literal>(s, forces, seed, n_steps);
            return closed_loop_run<Tag, float, sb::Form::folded>(s, forces, seed, n_steps);
          }
          if (fm == sb::Form::literal) return closed_loop_run<Tag, double, sb::Form::literal>(s, forces, seed, n_steps);
          return closed_loop_run<Tag, double, sb::Form::folded>(s, forces, seed, n_steps);
        });
      },
      py::arg("controller"), py::arg("scenario"), py::arg("forces") = py::none(), py::arg("seed") = py::none(),
      py::arg("n_steps") = py::none(), py::arg("dtype") = "float64", py::arg("form") = "folded",
      "The closed loop of the native executable: (t, tip, sensor, u, fault) arrays over n_steps. initial: from "
      "the initial field, no force; white-noise: from rest, the held white noise of seed (default 1). forces "
      "(1-D array) replaces the disturbance (F_k = forces[k], 0 after its end; not with seed). n_steps defaults to "
      "len(forces), else 2 s. tip/sensor/u in dtype; t float64; fault uint8 (the code after each step).");
#else
  m.attr("has_generated") = false;
#endif
}
