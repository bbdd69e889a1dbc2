// A user's own header set (written by smartbeam codegen) with the firmware: its traits, its controller, one
// step. The first sample of LQG-x (an estimator from zero, Z0 = 0) is -H G y exactly as the contract says.
#include <cmath>
#include <cstdio>

#include "smartbeam/controller.hpp"
#include "smartbeam_generated.h"  // the set header (GENERATED_HEADERS.md): every member, checked as one set

SMARTBEAM_CONTROLLER_DATA(UserLqgX, SB_LQG_X_INITIAL, sb_lqg_x_initial);

int main() {
  auto c = smartbeam::make_controller<UserLqgX, double>();
  const double y = 0.5;
  const double u = c.step(y);
  double want = sb_lqg_x_initial_J[0] * y;
  for (int i = 0; i < SB_LQG_X_INITIAL_NZ; ++i) want += sb_lqg_x_initial_H[i] * sb_lqg_x_initial_G[i] * y;
  std::printf("consumer_user: u = %.17g V, contract %.17g V\n", u, want);
  return std::abs(u - want) <= 1e-12 * (std::abs(want) + 1.0) ? 0 : 1;
}
