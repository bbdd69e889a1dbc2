// The generic discrete controller of GENERATED_HEADERS.md and the "open" (0 V) controller.
//
// One step(y) -> u interface for every controller (LQG current estimator or predictor, CGVF, CAVF, open), so
// that the loop, the executable and the bindings treat them alike. The step is the contract's algorithm, in
// its order (checks, correction, law, window, non-finite check, saturation, update with the *applied* voltage).
//
// The NZ x NZ products go through small_matvec() (types.hpp), not Eigen's operator*, which would send an 8 x 8
// product to its run-time sized, out-of-line GEMV kernel.
//
// Control path (step, reset): no heap (fixed-size Eigen members only), no exceptions (everything noexcept;
// a bad sample is a latched fault, never a throw), no I/O, bounded time (no data-dependent loops).
#pragma once

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <limits>

#include "smartbeam/types.hpp"

#if defined(__FAST_MATH__)
#error "smartbeam: the fault checks need IEEE NaN/inf semantics; do not build the firmware with -ffast-math"
#endif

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
  StepIndex sat_watchdog_steps;   // <P>_SAT_WATCHDOG_STEPS: fault 4 after this many consecutive clipped steps;
                                  // 0 (a hand-made spec that leaves it out): no watchdog
};

// Why a spec is refused (nullptr: it is accepted). Checked by every Controller constructor, in every build type:
// a refused spec gives a controller that is permanently in fault 5 (invalid_spec) and outputs 0 V, and never
// reads the spec's arrays beyond what it checked. `nz` is the controller's compiled dimension.
inline const char* spec_problem(const ControllerSpec& s, int nz) noexcept {
  if (s.nz != nz) return "nz does not match the controller's compiled dimension";
  if (s.law != 0 && s.law != 1) return "law must be 0 (linear) or 1 (sign)";
  if (!s.F || !s.G || !s.H || !s.J || !s.P || !s.Q || !s.S || !s.Z0) return "an array pointer is null";
  if (!(std::isfinite(s.rate_hz) && s.rate_hz > 0)) return "rate_hz must be finite and > 0";
  if (!(std::isfinite(s.ts_s) && s.ts_s > 0) || std::abs(s.ts_s * s.rate_hz - 1.0) > 1e-9)
    return "ts_s must be 1 / rate_hz";
  if (!(std::isfinite(s.u_max_v) && s.u_max_v > 0)) return "u_max_v must be finite and > 0";
  if (!(s.y_max_v > 0)) return "y_max_v must be > 0 (NaN would disable the range check)";
  if (!(std::isfinite(s.amplitude_v) && s.amplitude_v >= 0)) return "amplitude_v must be finite and >= 0";
  if (s.on_start_step < 0) return "on_start_step must be >= 0";
  if (s.on_stop_step < -1) return "on_stop_step must be -1 (forever) or a step";
  if (s.sat_watchdog_steps < 0) return "sat_watchdog_steps must be >= 0 (0: no watchdog)";
  for (int i = 0; i < nz; ++i) {
    if (!std::isfinite(s.G[i]) || !std::isfinite(s.H[i]) || !std::isfinite(s.Q[i]) || !std::isfinite(s.S[i]) ||
        !std::isfinite(s.Z0[i]))
      return "an array holds a non-finite number";
    for (int j = 0; j < nz; ++j)
      if (!std::isfinite(s.F[i * nz + j]) || !std::isfinite(s.P[i * nz + j])) return "an array holds a non-finite number";
  }
  if (!std::isfinite(s.J[0])) return "an array holds a non-finite number";
  return nullptr;
}

namespace detail {

// The contract's sign law: sign(0) = 0. A NaN stays NaN (as numpy.sign does), so that a poisoned state under
// the sign law still trips fault 3 instead of hiding behind a 0 V output.
template <class Scalar>
inline Scalar sign(Scalar v) noexcept {
  if (v > Scalar(0)) return Scalar(1);
  if (v < Scalar(0)) return Scalar(-1);
  return v;  // +-0 -> the same zero; NaN -> NaN
}

}  // namespace detail

// How step() evaluates the contract's linear algebra. Both run the same algorithm (the same checks, window,
// law, saturation, the applied voltage fed to the update, the same state z = x[k+1|k]); they differ only in
// rounding (and so, for a state diverging to overflow, in the step at which it turns non-finite):
//  * literal: zc = F z + G y; v = H zc + J y; z = P zc + Q u_sat + S y, as written (two NZ x NZ products);
//  * folded (default): the products are associated once, at construction and in double,
//        v = (H F) z + (H G + J) y;   z = (P F) z + (P G + S) y + Q u_sat,
//    which is the same map with one NZ x NZ product per step instead of two: half the work of an LQG step.
//    zc is never needed on its own (u depends on it only through v).
enum class Form { folded, literal };

// The generic controller, NZ states, arithmetic in Scalar. The double arrays of the header are rounded to
// Scalar once, at construction (the folded products are formed in double first, then rounded).
template <class Scalar, int NZ, Form FORM = Form::folded>
class Controller {
  static_assert(is_supported_scalar<Scalar>::value, "Scalar must be float or double");
  static_assert(NZ >= 1, "the contract requires NZ >= 1");

 public:
  using scalar_type = Scalar;
  static constexpr int nz = NZ;
  using StateVector = Vector<Scalar, NZ>;
  using StateMatrix = Matrix<Scalar, NZ, NZ>;
  using OutputRow = RowVector<Scalar, NZ>;
  static constexpr Form form = FORM;

  // Copies and rounds the header's arrays (outside the control path). The spec is checked first, in every
  // build type (spec_problem()): a refused spec (wrong nz, unknown law, bad numbers) leaves every matrix zero and
  // the controller permanently in fault 5, 0 V out, without reading the arrays. The traits path
  // (make_controller<Traits, Scalar>()) also checks nz and the law at compile time.
  explicit Controller(const ControllerSpec& spec) noexcept
      : spec_problem_(spec_problem(spec, NZ)),
        symbol_(spec.symbol),
        law_(spec.law == 1 ? Law::sign : Law::linear),
        amplitude_(static_cast<Scalar>(spec.amplitude_v)),
        u_max_(static_cast<Scalar>(spec.u_max_v)),
        y_max_(static_cast<Scalar>(spec.y_max_v)),
        on_start_(spec.on_start_step),
        on_stop_(spec.on_stop_step),
        sat_limit_(spec.sat_watchdog_steps),
        rate_hz_(spec.rate_hz),
        ts_s_(spec.ts_s) {
    F_.setZero();
    P_.setZero();
    G_.setZero();
    H_.setZero();
    Q_.setZero();
    S_.setZero();
    Z0_.setZero();
    PF_.setZero();
    PGS_.setZero();
    HF_.setZero();
    if (spec_problem_ != nullptr) {
      u_max_ = Scalar(0);
      reset();
      return;
    }
    for (int i = 0; i < NZ; ++i) {
      for (int j = 0; j < NZ; ++j) {
        F_(i, j) = static_cast<Scalar>(spec.F[i * NZ + j]);
        P_(i, j) = static_cast<Scalar>(spec.P[i * NZ + j]);
      }
      G_(i) = static_cast<Scalar>(spec.G[i]);
      H_(i) = static_cast<Scalar>(spec.H[i]);
      Q_(i) = static_cast<Scalar>(spec.Q[i]);
      S_(i) = static_cast<Scalar>(spec.S[i]);
      Z0_(i) = static_cast<Scalar>(spec.Z0[i]);
    }
    J_ = static_cast<Scalar>(spec.J[0]);
    // The folded form's coefficients, accumulated in double from the header's numbers.
    for (int i = 0; i < NZ; ++i) {
      double n = spec.S[i], r = 0.0;
      for (int l = 0; l < NZ; ++l) {
        n += spec.P[i * NZ + l] * spec.G[l];
        r += spec.H[l] * spec.F[l * NZ + i];
      }
      for (int j = 0; j < NZ; ++j) {
        double m = 0.0;
        for (int l = 0; l < NZ; ++l) m += spec.P[i * NZ + l] * spec.F[l * NZ + j];
        PF_(i, j) = static_cast<Scalar>(m);
      }
      PGS_(i) = static_cast<Scalar>(n);
      HF_(i) = static_cast<Scalar>(r);
    }
    double c = spec.J[0];
    for (int l = 0; l < NZ; ++l) c += spec.H[l] * spec.G[l];
    HGJ_ = static_cast<Scalar>(c);
    // A number finite in double may overflow Scalar (float above 3.4e38), here or in the folded products.
    const bool finite = F_.allFinite() && P_.allFinite() && G_.allFinite() && H_.allFinite() && Q_.allFinite() &&
                        S_.allFinite() && Z0_.allFinite() && PF_.allFinite() && PGS_.allFinite() && HF_.allFinite() &&
                        std::isfinite(J_) && std::isfinite(HGJ_) && std::isfinite(amplitude_) &&
                        std::isfinite(u_max_);
    if (!finite) spec_problem_ = "a number overflows the controller's scalar type";
    reset();
  }

  // One sample: sensor voltage y [V] in, applied actuator voltage [V] out. The contract's algorithm, line by
  // line; see GENERATED_HEADERS.md.
  SMARTBEAM_HOT Scalar step(Scalar y) noexcept {
    if (fault_ != Fault::none) return Scalar(0);  // latched safe state until reset()
    if (!std::isfinite(y)) return trip(Fault::non_finite_input);
    if (std::abs(y) > y_max_) return trip(Fault::input_out_of_range);
    // The first accepted sample after a reset starts the state: a sensor filter at rest on it (no derivative
    // kick when switched on under a static deflection), an estimator at zero (Z0 = 0).
    if (k_ == 0) z_ = Z0_ * y;

    Scalar v;
    if (FORM == Form::literal) {
      small_matvec(F_, z_, zc_);  // zc = F z + G y (LQG current estimator: x[k|k])
      zc_ += G_ * y;
      v = H_.dot(zc_) + J_ * y;
    } else {
      v = HF_.dot(z_) + HGJ_ * y;  // = H (F z + G y) + J y
    }
    Scalar u = Scalar(0);  // outside the on-window the law is silent (the states still update)
    if (in_window(k_)) u = (law_ == Law::linear) ? v : amplitude_ * detail::sign(v);
    if (!std::isfinite(u)) return trip(Fault::non_finite_state);
    // clamp(u, -U_MAX, U_MAX); u is finite here. min/max compile to minsd/maxsd: no branch to mispredict
    // when the loop goes in and out of saturation.
    const Scalar u_sat = std::min(std::max(u, -u_max_), u_max_);
    // The saturation watchdog: a loop that asks for more than U_MAX step after step (a limit cycle at the
    // voltage limit, a diverging loop held by the clamp) is not controlling; after SAT_WATCHDOG_STEPS such steps
    // in a row it is fault 4, 0 V, latched like every fault. A step inside the limits restarts the count.
    sat_run_ = (u_sat != u) ? sat_run_ + 1 : 0;
    if (sat_limit_ > 0 && sat_run_ >= sat_limit_) return trip(Fault::saturated);

    // z = P zc + Q u_sat + S y: the estimator is told the voltage actually applied, not the one asked for.
    if (FORM == Form::literal) {
      small_matvec(P_, zc_, z_);
      z_ += Q_ * u_sat;
      z_ += S_ * y;
    } else {
      small_matvec(PF_, z_, zc_);  // zc_ is only scratch here
      zc_ += PGS_ * y + Q_ * u_sat;
      z_ = zc_;
    }
    ++k_;
    return u_sat;
  }

  // Zeroes the state, the step counter and the watchdog's count and clears the fault (the only way out of a
  // fault), except fault 5: a refused spec stays refused.
  void reset() noexcept {
    z_.setZero();
    zc_.setZero();
    k_ = 0;
    sat_run_ = 0;
    fault_ = spec_problem_ != nullptr ? Fault::invalid_spec : Fault::none;
  }

  // Why the spec was refused (nullptr: it was accepted).
  const char* spec_error() const noexcept { return spec_problem_; }
  // Consecutive clipped steps so far, and the watchdog's limit (0: none).
  StepIndex saturated_steps() const noexcept { return sat_run_; }
  StepIndex sat_watchdog_steps() const noexcept { return sat_limit_; }

  Fault fault() const noexcept { return fault_; }
  int fault_code() const noexcept { return static_cast<int>(fault_); }
  bool faulted() const noexcept { return fault_ != Fault::none; }
  // Completed (non-faulted) steps since the last reset: the k of the on/off window.
  StepIndex steps() const noexcept { return k_; }
  // The state z after the last step (for the LQG: x[k+1|k]).
  const StateVector& state() const noexcept { return z_; }
  // The law acts at step k when START <= k < STOP (STOP = -1: forever).
  bool in_window(StepIndex k) const noexcept { return k >= on_start_ && (on_stop_ == -1 || k < on_stop_); }

  const char* symbol() const noexcept { return symbol_; }
  Law law() const noexcept { return law_; }
  Scalar amplitude_v() const noexcept { return amplitude_; }
  Scalar u_max_v() const noexcept { return u_max_; }
  Scalar y_max_v() const noexcept { return y_max_; }
  StepIndex on_start_step() const noexcept { return on_start_; }
  StepIndex on_stop_step() const noexcept { return on_stop_; }
  double rate_hz() const noexcept { return rate_hz_; }
  double ts_s() const noexcept { return ts_s_; }
  const StateMatrix& F() const noexcept { return F_; }
  const StateVector& G() const noexcept { return G_; }
  const OutputRow& H() const noexcept { return H_; }
  Scalar J() const noexcept { return J_; }
  const StateMatrix& P() const noexcept { return P_; }
  const StateVector& Q() const noexcept { return Q_; }
  const StateVector& S() const noexcept { return S_; }
  const StateVector& Z0() const noexcept { return Z0_; }

 private:
  Scalar trip(Fault f) noexcept {
    fault_ = f;
    return Scalar(0);
  }

  StateMatrix F_, P_;
  StateVector G_, Q_, S_, Z0_;
  OutputRow H_;
  Scalar J_ = Scalar(0);
  StateMatrix PF_;       // folded: P F
  StateVector PGS_;      // folded: P G + S
  OutputRow HF_;         // folded: H F
  Scalar HGJ_ = Scalar(0);  // folded: H G + J
  StateVector z_, zc_;  // zc_ is scratch, a member so that step() needs no stack temporaries of size NZ
  StepIndex k_ = 0;
  Fault fault_ = Fault::none;
  const char* spec_problem_;  // set before the arrays are read; not const: the rounding check may set it too
  const char* symbol_;
  Law law_;
  Scalar amplitude_, u_max_, y_max_;
  StepIndex on_start_, on_stop_;
  StepIndex sat_limit_;
  StepIndex sat_run_ = 0;
  double rate_hz_, ts_s_;
};

// The open loop: always 0 V, but it runs the same input checks as every other controller (non-finite sample:
// fault 1; abs(y) > y_max: fault 2, latched until reset), so that the fault column means the same thing in an
// open-loop run as in a closed-loop one. There is no header, hence no Y_MAX: by default y_max = +inf, i.e. only
// non-finite samples fault; pass a sensor range to check it too.
template <class Scalar>
class OpenController {
  static_assert(is_supported_scalar<Scalar>::value, "Scalar must be float or double");

 public:
  using scalar_type = Scalar;
  static constexpr int nz = 0;

  // A sensor range that is NaN or <= 0 is refused (NaN would silently disable the check): fault 5, permanent.
  explicit OpenController(Scalar y_max_v = std::numeric_limits<Scalar>::infinity()) noexcept
      : y_max_(y_max_v), refused_(!(y_max_v > Scalar(0))) {
    reset();
  }

  SMARTBEAM_HOT Scalar step(Scalar y) noexcept {
    if (fault_ != Fault::none) return Scalar(0);
    if (!std::isfinite(y)) {
      fault_ = Fault::non_finite_input;
      return Scalar(0);
    }
    if (std::abs(y) > y_max_) {
      fault_ = Fault::input_out_of_range;
      return Scalar(0);
    }
    ++k_;
    return Scalar(0);
  }
  void reset() noexcept {
    k_ = 0;
    fault_ = refused_ ? Fault::invalid_spec : Fault::none;
  }
  const char* spec_error() const noexcept { return refused_ ? "y_max_v must be > 0 (NaN would disable the range check)" : nullptr; }
  Fault fault() const noexcept { return fault_; }
  int fault_code() const noexcept { return static_cast<int>(fault_); }
  bool faulted() const noexcept { return fault_ != Fault::none; }
  StepIndex steps() const noexcept { return k_; }
  const char* symbol() const noexcept { return "open"; }
  StepIndex sat_watchdog_steps() const noexcept { return 0; }  // 0 V is never clipped: no watchdog
  Law law() const noexcept { return Law::linear; }
  Scalar u_max_v() const noexcept { return Scalar(0); }
  Scalar y_max_v() const noexcept { return y_max_; }

 private:
  Scalar y_max_;
  bool refused_;
  StepIndex k_ = 0;
  Fault fault_ = Fault::none;
};

// The controller type for a traits struct made by SMARTBEAM_CONTROLLER_DATA.
template <class Traits, class Scalar, Form FORM = Form::folded>
using ControllerFor = Controller<Scalar, Traits::NZ, FORM>;

template <class Traits, class Scalar, Form FORM = Form::folded>
ControllerFor<Traits, Scalar, FORM> make_controller() noexcept {
  static_assert(Traits::NZ >= 1, "the contract requires NZ >= 1");
  return ControllerFor<Traits, Scalar, FORM>(Traits::spec());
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
    static_assert(sizeof(p##_F) == sizeof(double) * NZ * NZ, #p "_F must be double[NZ*NZ]");                   \
    static_assert(sizeof(p##_G) == sizeof(double) * NZ, #p "_G must be double[NZ]");                           \
    static_assert(sizeof(p##_H) == sizeof(double) * NZ, #p "_H must be double[NZ]");                           \
    static_assert(sizeof(p##_J) == sizeof(double), #p "_J must be double[1]");                                 \
    static_assert(sizeof(p##_P) == sizeof(double) * NZ * NZ, #p "_P must be double[NZ*NZ]");                   \
    static_assert(sizeof(p##_Q) == sizeof(double) * NZ, #p "_Q must be double[NZ]");                           \
    static_assert(sizeof(p##_S) == sizeof(double) * NZ, #p "_S must be double[NZ]");                           \
    static_assert(sizeof(p##_Z0) == sizeof(double) * NZ, #p "_Z0 must be double[NZ]");                         \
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
                                         static_cast<::smartbeam::StepIndex>(P##_SAT_WATCHDOG_STEPS)};         \
    }                                                                                                          \
  }
