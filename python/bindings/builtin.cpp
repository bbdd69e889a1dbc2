// The built-in case: the controllers, plant and closed loop of the generated headers (firmware/generated/),
// the rig's converters; only when the generated headers are on the include path.
#include "common.hpp"

#if __has_include("smartbeam_plant.h")
#define SMARTBEAM_BINDINGS_HAVE_GENERATED 1
#include "smartbeam/builtin.hpp"
#endif

namespace smartbeam_py {

#if defined(SMARTBEAM_BINDINGS_HAVE_GENERATED)
namespace {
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

}  // namespace
#endif

void bind_builtin(py::module_& m) {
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

}  // namespace smartbeam_py
