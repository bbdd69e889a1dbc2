/* The C step wrappers of pil_cstep.c, for pil.cpp. pil_real is the PIL's Scalar (SB_STEP_FLOAT). */
#pragma once

#ifdef __cplusplus
extern "C" {
#endif

#if defined(SB_STEP_FLOAT) && SB_STEP_FLOAT
typedef float pil_real;
#else
typedef double pil_real;
#endif

#define PIL_C_STEP_DECL(id)               \
  pil_real pil_c_step_##id(pil_real y);   \
  void pil_c_reset_##id(void);            \
  int pil_c_fault_##id(void);

PIL_C_STEP_DECL(lqg_x_initial)
PIL_C_STEP_DECL(lqg_x_white_noise)
PIL_C_STEP_DECL(lqg_y_initial)
PIL_C_STEP_DECL(lqg_y_white_noise)
PIL_C_STEP_DECL(cgvf_initial)
PIL_C_STEP_DECL(cgvf_white_noise)
PIL_C_STEP_DECL(cavf_initial)
PIL_C_STEP_DECL(cavf_white_noise)

#ifdef __cplusplus
}
#endif
