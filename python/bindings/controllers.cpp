// The controller classes (Controller_f64, Controller_f32: one per dtype over every controller) and the open loop.
#include "common.hpp"

namespace smartbeam_py {

namespace {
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

}  // namespace

void bind_controllers(py::module_& m) {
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
        const sb::OpenController<double> c(y_max_v);  // its refusal (NaN would disable the range check) as a ValueError
        if (const char* e = c.spec_error()) throw py::value_error(e);
        return std::make_unique<Handle<sb::OpenController<double>>>(c, open_meta());
      },
      py::arg("y_max_v") = std::numeric_limits<double>::infinity(),
      "The open loop: always 0 V, with the input checks of every controller (non-finite sample: fault 1; "
      "abs(y) > y_max_v: fault 2; latched until reset). Default y_max_v: +inf (no range check).");
  m.def(
      "Open_f32",
      [open_meta](float y_max_v) -> std::unique_ptr<ControllerHandle<float>> {
        const sb::OpenController<float> c(y_max_v);  // its refusal (NaN would disable the range check) as a ValueError
        if (const char* e = c.spec_error()) throw py::value_error(e);
        return std::make_unique<Handle<sb::OpenController<float>>>(c, open_meta());
      },
      py::arg("y_max_v") = std::numeric_limits<float>::infinity(), "As Open_f64, in float.");

}

}  // namespace smartbeam_py
