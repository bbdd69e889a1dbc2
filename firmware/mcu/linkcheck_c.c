/* Link-check probe of one generated C step in float (-DSB_STEP_FLOAT=1): the step and nothing else on the board
   support. LC_STEP_HEADER: its smartbeam_<id>_step.h; LC_p: its prefix. */
#include <stdint.h>

#include "bsp.h"
#include LC_STEP_HEADER

#define LC_CAT2(a, b) a##b
#define LC_CAT(a, b) LC_CAT2(a, b)
#define LC_STATE LC_CAT(LC_p, _state)
#define LC_RESET LC_CAT(LC_p, _reset)
#define LC_STEP LC_CAT(LC_p, _step)

volatile float lc_in;
volatile float lc_out;
volatile uint32_t lc_sink;
static LC_STATE lc_state;

int main(void) {
  uint32_t i;
  LC_RESET(&lc_state);
  for (i = 0; i < 4; ++i) lc_out = LC_STEP(&lc_state, lc_in);
  lc_sink = (uint32_t)lc_state.fault;
  return 0;
}
