// Footprint probe: one controller of one generated header, and nothing else, on the board support, so that its
// flash and RAM are this program's minus the empty one's (FP_EMPTY: the same main with the step replaced by a
// copy). tools/mcu_pil.py builds one per header and Scalar and reads the sections with arm-none-eabi-size.
//   -DFP_HEADER="smartbeam_lqg_x_initial.h" -DFP_P=SB_LQG_X_INITIAL -DFP_p=sb_lqg_x_initial -DFP_SCALAR=float
#include <stdint.h>

#include "bsp.h"

volatile uint32_t fp_sink;

#ifdef FP_EMPTY
volatile float fp_in_f;
volatile float fp_out_f;
int main() {
  for (uint32_t i = 0; i < 4; ++i) fp_out_f = fp_in_f;
  fp_sink = 0;
  return 0;
}
#else
#include "smartbeam/controller.hpp"
#include FP_HEADER

// One level of indirection so that FP_P and FP_p are expanded before the traits macro pastes them.
#define FP_CONTROLLER_DATA(Tag, P, p) SMARTBEAM_CONTROLLER_DATA(Tag, P, p)
FP_CONTROLLER_DATA(FpTag, FP_P, FP_p);
using Ctrl = smartbeam::ControllerFor<FpTag, FP_SCALAR>;

// The controller in .bss-backed static storage, constructed at start-up (as an application would keep it);
// the volatile input keeps the step from being folded away.
Ctrl fp_ctrl = smartbeam::make_controller<FpTag, FP_SCALAR>();
volatile FP_SCALAR fp_in;
volatile FP_SCALAR fp_out;

int main() {
  for (uint32_t i = 0; i < 4; ++i) fp_out = fp_ctrl.step(fp_in);
  fp_sink = static_cast<uint32_t>(fp_ctrl.fault_code());
  return 0;
}
#endif
