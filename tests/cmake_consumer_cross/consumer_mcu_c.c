/* C99 beside the C++: the generated headers alone (smartbeam::generated). */
#include "smartbeam_generated.h"

int consumer_nz(void) { return (int)SB_LQG_X_WHITE_NOISE_NZ; }
