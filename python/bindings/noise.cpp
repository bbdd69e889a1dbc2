// The contract's white noise (noise.hpp), bound for the tests of the Python generator against it.
#include "common.hpp"

namespace smartbeam_py {

void bind_noise(py::module_& m) {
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
}

}  // namespace smartbeam_py
