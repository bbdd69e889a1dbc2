// pybind11 bindings of the firmware: bindings only, no control logic lives here.
#include <pybind11/pybind11.h>

namespace py = pybind11;

PYBIND11_MODULE(_firmware, m) {
  m.doc() = "smartbeam firmware (C++/Eigen) bound for tests against the Python reference";
  m.attr("abi_version") = 1;
}
