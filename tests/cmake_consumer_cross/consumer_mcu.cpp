// The built-in case's float controller as a cross-compiled firmware would use it: its step in an ISR-like
// function, constructed from the header's float arrays.
#include "smartbeam/builtin.hpp"

#if !defined(NDEBUG)
#error "smartbeam::firmware_mcu must define NDEBUG"
#endif

namespace {
auto ctrl = smartbeam::make_controller<smartbeam::builtin::LqgXWhiteNoise, float>();
}

extern "C" float consumer_control_step(float y) { return ctrl.step(y); }
extern "C" int consumer_fault(void) { return ctrl.fault_code(); }
