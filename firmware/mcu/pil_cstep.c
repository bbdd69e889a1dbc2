/* The generated C99 step functions (smartbeam codegen --c-step) of every controller of the built-in case, for the
   PIL beside the C++ step: one noinline wrapper per controller (distinct symbols for nm, the call graph and the
   instruction trace), over one static state each. The step headers are written at build time by
   tools/mcu_pil.py csteps from the committed controller headers (the same generation). SB_STEP_FLOAT=1 in the
   float build (the header's float arrays), SB_STEP_FMA as SMARTBEAM_FMA (both sides fused, explicitly). */
#include "pil_cstep.h"

#include "smartbeam_lqg_x_initial_step.h"
#include "smartbeam_lqg_x_white_noise_step.h"
#include "smartbeam_lqg_y_initial_step.h"
#include "smartbeam_lqg_y_white_noise_step.h"
#include "smartbeam_cgvf_initial_step.h"
#include "smartbeam_cgvf_white_noise_step.h"
#include "smartbeam_cavf_initial_step.h"
#include "smartbeam_cavf_white_noise_step.h"

#define PIL_C_STEP(id)                                                                      \
  static sb_##id##_state pil_c_state_##id;                                                  \
  __attribute__((noinline, used)) pil_real pil_c_step_##id(pil_real y) {                    \
    return sb_##id##_step(&pil_c_state_##id, y);                                            \
  }                                                                                         \
  void pil_c_reset_##id(void) { sb_##id##_reset(&pil_c_state_##id); }                       \
  int pil_c_fault_##id(void) { return pil_c_state_##id.fault; }

PIL_C_STEP(lqg_x_initial)
PIL_C_STEP(lqg_x_white_noise)
PIL_C_STEP(lqg_y_initial)
PIL_C_STEP(lqg_y_white_noise)
PIL_C_STEP(cgvf_initial)
PIL_C_STEP(cgvf_white_noise)
PIL_C_STEP(cavf_initial)
PIL_C_STEP(cavf_white_noise)
