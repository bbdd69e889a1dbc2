// pybind11 bindings of the firmware: bindings only, no control logic lives here. Everything below forwards to
// firmware/include/smartbeam/ (the controllers, the plant, the closed loop of GENERATED_HEADERS.md, the white
// noise); the loops over numpy arrays are the same calls the native executable makes, with the GIL released.
//
// The bindings are in a few files by what they bind: noise.cpp, controllers.cpp, user.cpp, builtin.cpp, their
// shared handles in common.hpp; this file makes the module and its constants.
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
#include "common.hpp"

namespace py = pybind11;

PYBIND11_MODULE(_firmware, m) {
  namespace sb = smartbeam;
  m.doc() = "smartbeam firmware (C++/Eigen) bound for tests against the Python reference";
  m.attr("abi_version") = 1;
  // Every fault code of the contract (enum Fault: contract.hpp, generated from smartbeam.codegen.contract).
  m.attr("FAULT_NONE") = static_cast<int>(sb::Fault::none);
  m.attr("FAULT_NON_FINITE_INPUT") = static_cast<int>(sb::Fault::non_finite_input);
  m.attr("FAULT_INPUT_OUT_OF_RANGE") = static_cast<int>(sb::Fault::input_out_of_range);
  m.attr("FAULT_NON_FINITE_STATE") = static_cast<int>(sb::Fault::non_finite_state);
  m.attr("FAULT_SATURATED") = static_cast<int>(sb::Fault::saturated);
  m.attr("FAULT_INVALID_SPEC") = static_cast<int>(sb::Fault::invalid_spec);
  m.def(
      "fault_name", [](int code) { return std::string(sb::fault_name(static_cast<sb::Fault>(code))); },
      py::arg("code"), "The firmware's name of a fault code.");

  smartbeam_py::bind_noise(m);
  smartbeam_py::bind_controllers(m);
  smartbeam_py::bind_user(m);
  smartbeam_py::bind_builtin(m);
}
