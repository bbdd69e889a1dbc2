// What a controller is made from: the views of one generated controller header (ControllerSpec over its double
// arrays, FloatFoldedSpec over its float arrays of the folded form), the checks a controller runs on them
// (spec_problem), and the traits macro SMARTBEAM_CONTROLLER_DATA that ties a header to the code at compile time.
// Nothing here runs in the control path.
#pragma once

#include <cmath>

#include "smartbeam/types.hpp"  // (and SMARTBEAM_COLD)

namespace smartbeam {

// A view of one generated controller header: its scalar parameters by value and pointers into its double
// arrays. Made by the traits struct of SMARTBEAM_CONTROLLER_DATA (or by hand in tests); read only at
// construction, never in the control path.
struct ControllerSpec {
  const char* symbol;             // the header's lower-case prefix, e.g. "sb_lqg_x_initial"
  const char* generator_version;  // <P>_GENERATOR_VERSION
  const char* input_hash;         // <P>_INPUT_HASH
  int nz;                         // <P>_NZ
  double rate_hz;                 // <P>_RATE_HZ
  double ts_s;                    // <P>_TS_S
  int law;                        // <P>_LAW: 0 linear, 1 sign
  double amplitude_v;             // <P>_AMPLITUDE_V
  StepIndex on_start_step;        // <P>_ON_START_STEP
  StepIndex on_stop_step;         // <P>_ON_STOP_STEP (-1: forever)
  double u_max_v;                 // <P>_U_MAX_V
  double y_max_v;                 // <P>_Y_MAX_V
  const double* F;                // [NZ*NZ] row-major, correction
  const double* G;                // [NZ] correction input
  const double* H;                // [NZ] law input (1 x NZ)
  const double* J;                // [1] law feedthrough
  const double* P;                // [NZ*NZ] row-major, state update
  const double* Q;                // [NZ] state update from the applied (saturated) voltage
  const double* S;                // [NZ] state update from the sensor sample
  const double* Z0;               // [NZ] start state per volt of the first accepted sample after a reset
  StepIndex sat_watchdog_steps;   // <P>_SAT_WATCHDOG_STEPS: the watchdog's count at which it is fault 4;
                                  // 0 (a hand-made spec that leaves it out): no watchdog
  StepIndex sat_watchdog_leak;    // <P>_SAT_WATCHDOG_LEAK: what a step inside the limits takes off the count
};

// The float arrays of the folded form of one generated header (GENERATED_HEADERS.md, "Float arrays in folded
// form") and the scalars a float folded step needs, already in float: what a target without double hardware
// builds its controller from. Made by the traits struct of SMARTBEAM_CONTROLLER_DATA (folded_float()).
struct FloatFoldedSpec {
  const char* symbol;       // the header's lower-case prefix
  int nz;                   // <P>_NZ
  double rate_hz;           // <P>_RATE_HZ (information only: copied, never computed with)
  double ts_s;              // <P>_TS_S (information only)
  int law;                  // <P>_LAW
  float amplitude_v;        // <P>_AMPLITUDE_V, rounded to float at compile time
  StepIndex on_start_step;  // <P>_ON_START_STEP
  StepIndex on_stop_step;   // <P>_ON_STOP_STEP
  float u_max_v;            // <P>_U_MAX_V, rounded at compile time
  float y_max_v;            // <P>_Y_MAX_V, rounded at compile time
  const float* PF;          // <p>_PF_f  [NZ*NZ] row-major: P F
  const float* PGS;         // <p>_PGS_f [NZ]: P G + S
  const float* HF;          // <p>_HF_f  [NZ]: H F
  const float* HGJ;         // <p>_HGJ_f [1]: H G + J
  const float* Q;           // <p>_Q_f   [NZ]
  const float* Z0;          // <p>_Z0_f  [NZ]
  StepIndex sat_watchdog_steps;  // <P>_SAT_WATCHDOG_STEPS (0: no watchdog)
  StepIndex sat_watchdog_leak;   // <P>_SAT_WATCHDOG_LEAK
};


// Why a spec is refused (nullptr: it is accepted). Checked by every Controller constructor, in every build type:
// a refused spec gives a controller that is permanently in fault 5 (invalid_spec) and outputs 0 V, and never
// reads the spec's arrays beyond what it checked. `nz` is the controller's compiled dimension. The bindings
// report these same messages for a user's spec.
SMARTBEAM_COLD inline const char* spec_problem(const ControllerSpec& s, int nz) noexcept {
  // The checks are the contract's (contract.hpp, generated from smartbeam.codegen.contract): the scalars both
  // spec kinds share, then this kind's.
  if (const char* p = contract::scalar_problem(s, nz)) return p;
  return contract::literal_problem(s, nz);  // rate, ts, arrays
}
SMARTBEAM_COLD inline const char* spec_problem(const FloatFoldedSpec& s, int nz) noexcept {
  if (const char* p = contract::scalar_problem(s, nz)) return p;
  // (No rate check: a float folded spec's rate is information only, and double arithmetic there would link the
  // soft-double library into a single-precision target.)
  return contract::folded_problem(s, nz);  // arrays
}

}  // namespace smartbeam

// SMARTBEAM_CONTROLLER_DATA(Tag, P, p): a traits struct `Tag` for the generated header with upper-case prefix P
// and lower-case prefix p (e.g. SMARTBEAM_CONTROLLER_DATA(LqgXInitial, SB_LQG_X_INITIAL, sb_lqg_x_initial)),
// after that header has been included. The static_asserts tie the header to the code: the array sizes must be
// the contract's for the header's NZ, and the law must be one the firmware implements. Works whether the
// header spells its scalars as macros, enums or static consts.
#define SMARTBEAM_CONTROLLER_DATA(Tag, P, p)                                                                    \
  struct Tag {                                                                                                 \
    static constexpr int NZ = static_cast<int>(P##_NZ);                                                        \
    static constexpr int LAW = static_cast<int>(P##_LAW);                                                      \
    static_assert(NZ >= 1, #P "_NZ must be >= 1");                                                             \
    static_assert(LAW == 0 || LAW == 1, #P "_LAW must be 0 (linear) or 1 (sign)");                             \
    static_assert(static_cast<long long>(P##_ON_STOP_STEP) >= -1, #P "_ON_STOP_STEP must be -1 or a step");    \
    static_assert(static_cast<long long>(P##_SAT_WATCHDOG_STEPS) >= 1, #P "_SAT_WATCHDOG_STEPS must be >= 1");  \
    static_assert(static_cast<long long>(P##_SAT_WATCHDOG_LEAK) >= 1, #P "_SAT_WATCHDOG_LEAK must be >= 1");    \
    static_assert(sizeof(p##_F) == sizeof(double) * NZ * NZ, #p "_F must be double[NZ*NZ]");                   \
    static_assert(sizeof(p##_G) == sizeof(double) * NZ, #p "_G must be double[NZ]");                           \
    static_assert(sizeof(p##_H) == sizeof(double) * NZ, #p "_H must be double[NZ]");                           \
    static_assert(sizeof(p##_J) == sizeof(double), #p "_J must be double[1]");                                 \
    static_assert(sizeof(p##_P) == sizeof(double) * NZ * NZ, #p "_P must be double[NZ*NZ]");                   \
    static_assert(sizeof(p##_Q) == sizeof(double) * NZ, #p "_Q must be double[NZ]");                           \
    static_assert(sizeof(p##_S) == sizeof(double) * NZ, #p "_S must be double[NZ]");                           \
    static_assert(sizeof(p##_Z0) == sizeof(double) * NZ, #p "_Z0 must be double[NZ]");                         \
    static_assert(sizeof(p##_PF_f) == sizeof(float) * NZ * NZ, #p "_PF_f must be float[NZ*NZ]");               \
    static_assert(sizeof(p##_PGS_f) == sizeof(float) * NZ && sizeof(p##_HF_f) == sizeof(float) * NZ &&        \
                      sizeof(p##_Q_f) == sizeof(float) * NZ && sizeof(p##_Z0_f) == sizeof(float) * NZ,         \
                  #p "_PGS_f, _HF_f, _Q_f, _Z0_f must be float[NZ]");                                          \
    static_assert(sizeof(p##_HGJ_f) == sizeof(float), #p "_HGJ_f must be float[1]");                           \
    static ::smartbeam::FloatFoldedSpec folded_float() noexcept {                                              \
      return ::smartbeam::FloatFoldedSpec{#p,                                                                  \
                                          NZ,                                                                  \
                                          static_cast<double>(P##_RATE_HZ),                                    \
                                          static_cast<double>(P##_TS_S),                                       \
                                          LAW,                                                                 \
                                          static_cast<float>(P##_AMPLITUDE_V),                                 \
                                          static_cast<::smartbeam::StepIndex>(P##_ON_START_STEP),              \
                                          static_cast<::smartbeam::StepIndex>(P##_ON_STOP_STEP),               \
                                          static_cast<float>(P##_U_MAX_V),                                     \
                                          static_cast<float>(P##_Y_MAX_V),                                     \
                                          p##_PF_f,                                                            \
                                          p##_PGS_f,                                                           \
                                          p##_HF_f,                                                            \
                                          p##_HGJ_f,                                                           \
                                          p##_Q_f,                                                             \
                                          p##_Z0_f,                                                            \
                                          static_cast<::smartbeam::StepIndex>(P##_SAT_WATCHDOG_STEPS),         \
                                          static_cast<::smartbeam::StepIndex>(P##_SAT_WATCHDOG_LEAK)};         \
    }                                                                                                          \
    static ::smartbeam::ControllerSpec spec() noexcept {                                                       \
      return ::smartbeam::ControllerSpec{#p,                                                                   \
                                         P##_GENERATOR_VERSION,                                                \
                                         P##_INPUT_HASH,                                                       \
                                         NZ,                                                                   \
                                         static_cast<double>(P##_RATE_HZ),                                     \
                                         static_cast<double>(P##_TS_S),                                        \
                                         LAW,                                                                  \
                                         static_cast<double>(P##_AMPLITUDE_V),                                 \
                                         static_cast<::smartbeam::StepIndex>(P##_ON_START_STEP),               \
                                         static_cast<::smartbeam::StepIndex>(P##_ON_STOP_STEP),                \
                                         static_cast<double>(P##_U_MAX_V),                                     \
                                         static_cast<double>(P##_Y_MAX_V),                                     \
                                         p##_F,                                                                \
                                         p##_G,                                                                \
                                         p##_H,                                                                \
                                         p##_J,                                                                \
                                         p##_P,                                                                \
                                         p##_Q,                                                                \
                                         p##_S,                                                                \
                                         p##_Z0,                                                               \
                                         static_cast<::smartbeam::StepIndex>(P##_SAT_WATCHDOG_STEPS),          \
                                         static_cast<::smartbeam::StepIndex>(P##_SAT_WATCHDOG_LEAK)};          \
    }                                                                                                          \
  }
