/* A C99 program on a header set alone: the numbers of the generated headers, no C++ and no Eigen. */
#include <stdio.h>

#include "smartbeam_generated.h"

int main(void) {
  const int ok = SB_PLANT_N_MODES >= 1 && SB_LQG_X_INITIAL_NZ >= 1 && SB_LQG_X_INITIAL_U_MAX_V > 0.0;
  printf("consumer_c: %d plant modes, LQG-x with %d states, U_MAX %g V (%s)\n", (int)SB_PLANT_N_MODES,
         (int)SB_LQG_X_INITIAL_NZ, (double)SB_LQG_X_INITIAL_U_MAX_V, SB_PLANT_INPUT_HASH);
  return ok ? 0 : 1;
}
