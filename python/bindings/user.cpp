// A user's own controller and plant from the contract's arrays (shapes and finiteness checked here, every other
// value by the firmware's spec_problem() / plant_spec_problem(), whose message the ValueError carries), and
// their closed loop: the same fixed-size firmware types as the generated headers.
#include "common.hpp"

namespace smartbeam_py {

namespace {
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

}  // namespace

void bind_user(py::module_& m) {
  bind_user_plant<double>(m, "UserPlant_f64");
  bind_user_plant<float>(m, "UserPlant_f32");
  m.def(
      "user_controller",
      [](py::object F, py::object G, py::object H, py::object J, py::object P, py::object Q, py::object S,
         py::object Z0, double u_max_v, double y_max_v, double rate_hz, int law, double amplitude_v,
         long long on_start_step, long long on_stop_step, const std::string& dtype, const std::string& form,
         const std::string& name, long long sat_watchdog_steps, long long sat_watchdog_leak) -> py::object {
        refuse_complex(F, "F");  // before the shape check: a complex array does not convert to double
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
        if (form != "folded") throw py::value_error("form '" + form + "': a user's controller runs the firmware's folded form");
        const sb::Form fm = sb::Form::folded;
        const sb::ControllerSpec spec{"user", "user", "user", static_cast<int>(nz), rate_hz, 1.0 / rate_hz, law,
                                      amplitude_v, on_start_step, on_stop_step, u_max_v, y_max_v, f_.data(),
                                      g_.data(), h_.data(), j_.data(), p_.data(), q_.data(), s_.data(), z_.data(),
                                      static_cast<sb::StepIndex>(sat_watchdog_steps),
                                      static_cast<sb::StepIndex>(sat_watchdog_leak)};
        // The values are the firmware's to judge: its refusal (which would be a controller in fault 5) is a
        // ValueError with its message.
        if (const char* problem = sb::spec_problem(spec, static_cast<int>(nz))) throw py::value_error(problem);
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
      py::arg("sat_watchdog_steps") = 0, py::arg("sat_watchdog_leak") = 1,
      "A firmware controller from the contract's arrays (GENERATED_HEADERS.md): F, P (NZ, NZ); G, Q, S, Z0 (NZ,); "
      "H (NZ,) or (1, NZ); J scalar; NZ 1..12; the firmware's folded form; sat_watchdog_steps: fault 4 when the "
      "watchdog's count reaches it (+1 per clipped step, -sat_watchdog_leak per other step; 0: no watchdog). Shapes and values are checked (ValueError naming the array).");
  m.def(
      "user_plant",
      [](py::object Ad, py::object Bd, py::object C, py::object D, double rate_hz, const std::string& dtype,
         bool dense) -> py::object {
        refuse_complex(Ad, "Ad");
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
        InArray<double> zeros(nx);
        std::fill(zeros.mutable_data(), zeros.mutable_data() + nx, 0.0);
        if (dense) throw py::value_error("dense: a user's plant runs the firmware's block form only");
        const sb::PlantSpec spec{"user", "user", "user", static_cast<int>(n), static_cast<int>(nx), rate_hz,
                                 1.0 / rate_hz, 0.0, 1, 0.0, 0.0, a_.data(), b_.data(), c_.data(), d_.data(),
                                 zeros.data(), zeros.data(), zeros.data()};
        if (const char* problem = sb::plant_spec_problem(spec, static_cast<int>(n))) throw py::value_error(problem);
        if (dtype == "float64" || dtype == "double" || dtype == "f64") return py::cast(user_plant_handle<double>(spec, dense));
        if (dtype == "float32" || dtype == "float" || dtype == "f32") return py::cast(user_plant_handle<float>(spec, dense));
        throw py::value_error("dtype '" + dtype + "': allowed float64, float32");
      },
      py::arg("Ad"), py::arg("Bd"), py::arg("C"), py::arg("D") = py::none(), py::kw_only(), py::arg("rate_hz"),
      py::arg("dtype") = "float64", py::arg("dense") = false,
      "A firmware block plant from the plant header's arrays: Ad, Bd per-mode 2x2 blocks (N_MODES, 2, 2), C (2, NX) "
      "in the interleaved state order, D (2, 2) on the inputs held over the previous interval (default zeros); N_MODES 1..16. dense: not offered for a "
      "user's plant (ValueError).");
  auto user_loop = [](auto& ctrl, auto& plant, py::object n_steps, py::object forces) {
    using Scalar = typename std::remove_reference_t<decltype(plant)>::scalar_type;
    const long long n = step_count(n_steps, "n_steps");
    // One fixed rate for the loop, as the native loop demands (the open loop runs at any rate).
    if (ctrl.ts_s() > 0.0 && std::abs(ctrl.ts_s() - plant.ts_s()) > 1e-9 * plant.ts_s())
      throw py::value_error("the controller runs at " + std::to_string(1.0 / ctrl.ts_s()) + " Hz but the plant at " +
                            std::to_string(1.0 / plant.ts_s()) + " Hz");
    InArray<Scalar> f;
    const Scalar* fp = nullptr;
    py::ssize_t nf = 0;
    if (!forces.is_none()) {
      refuse_complex(forces, "forces");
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
        [user_loop](ControllerHandle<double>& c, PlantHandle<double>& p, py::object n, py::object f) { return user_loop(c, p, n, f); },
        py::arg("controller"), py::arg("plant"), py::arg("n_steps"), py::arg("forces") = py::none(),
        "The contract's closed loop of a controller and a plant from their current states (reset them first): "
        "(t, tip, sensor, u, fault) over n_steps; forces: F_k (0 after its end).");
  m.def("user_closed_loop",
        [user_loop](ControllerHandle<float>& c, PlantHandle<float>& p, py::object n, py::object f) { return user_loop(c, p, n, f); },
        py::arg("controller"), py::arg("plant"), py::arg("n_steps"), py::arg("forces") = py::none());
}

}  // namespace smartbeam_py
