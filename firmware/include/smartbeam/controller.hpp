// The generic discrete controller of GENERATED_HEADERS.md and the "open" (0 V) controller.
//
// One step(y) -> u interface for every controller (LQG current estimator or predictor, CGVF, CAVF, open), so
// that the loop, the executable and the bindings treat them alike. The step is the contract's algorithm, in
// its order (checks, correction, law, window, non-finite check, saturation and watchdog, update with the
// *applied* voltage). What a controller is made from and its checks: spec.hpp; the coefficients and the
// linear-algebra kernels of each form, and their evaluation order: arithmetic.hpp.
//
// Lean for a Cortex-M4F: a controller keeps only the coefficients its form's step reads (detail::Coefficients),
// and a float folded controller made from a header (make_controller) copies the header's float arrays of the
// folded form (FloatFoldedSpec): no double arithmetic anywhere in its constructor or step.
//
// Control path (step, reset): no heap (fixed-size Eigen members only), no exceptions (everything noexcept;
// a bad sample is a latched fault, never a throw), no I/O, bounded time (no data-dependent loops).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <type_traits>

#include "smartbeam/arithmetic.hpp"
#include "smartbeam/spec.hpp"
#include "smartbeam/types.hpp"

namespace smartbeam {

// The generic controller, NZ states, arithmetic in Scalar. From a ControllerSpec the header's double arrays are
// rounded to Scalar once, at construction (the folded products are formed in double first, then rounded); a
// float folded controller from a FloatFoldedSpec copies the header's float arrays, which the generator formed
// the same way (the same sums in the same order, one rounding to float), so both give the same coefficients.
template <class Scalar, int NZ, Form FORM = Form::folded>
class Controller {
  static_assert(is_supported_scalar<Scalar>::value, "Scalar must be float or double");
  static_assert(NZ >= 1, "the contract requires NZ >= 1");

 public:
  using scalar_type = Scalar;
  static constexpr int nz = NZ;
  using StateVector = Vector<Scalar, NZ>;
  static constexpr Form form = FORM;

  // From the header's double arrays (any Scalar, any form): copies and rounds them (outside the control path).
  explicit Controller(const ControllerSpec& spec) noexcept { init(spec); }
  // The float folded controller from the header's float arrays (no double arithmetic).
  template <class S = Scalar, Form F_ = FORM,
            typename std::enable_if<std::is_same<S, float>::value && F_ == Form::folded, int>::type = 0>
  explicit Controller(const FloatFoldedSpec& spec) noexcept {
    init(spec);
  }

  // One sample: sensor voltage y [V] in, applied actuator voltage [V] out. The contract's algorithm, line by
  // line; see GENERATED_HEADERS.md.
  SMARTBEAM_HOT Scalar step(Scalar y) noexcept { return contract::step(*this, y); }
  // The step's stages, their order, checks, faults, law, clamp and watchdog are contract::step() (contract.hpp,
  // generated from smartbeam.codegen.contract, which the C step is written from too); this class gives it the
  // state and the kernels (below). On the watchdog: a loop that asks for more than U_MAX in most of its steps (a
  // limit cycle at the voltage limit, a diverging loop held by the clamp) is not controlling. Its count is a
  // leaky bucket: a clipped step adds 1, a step inside the limits takes SAT_WATCHDOG_LEAK off (not below 0); at
  // SAT_WATCHDOG_STEPS it is fault 4, 0 V, latched like every fault. So a loop clipped at every step faults after
  // SAT_WATCHDOG_STEPS steps, and one clipped in more than LEAK / (LEAK + 1) of its steps (a half for LEAK = 1),
  // however its clipped runs are broken up, faults too; a transient does not.

  // Zeroes the state, the step counter and the watchdog's count and clears the fault (the only way out of a
  // fault), except fault 5: a refused spec stays refused.
  void reset() noexcept {
    z_.setZero();
    k_ = 0;
    sat_count_ = 0;
    fault_ = spec_problem_ != nullptr ? Fault::invalid_spec : Fault::none;
  }

  // Why the spec was refused (nullptr: it was accepted).
  const char* spec_error() const noexcept { return spec_problem_; }
  // The watchdog's count now, its limit (0: none) and its leak per step inside the limits.
  StepIndex saturated_steps() const noexcept { return sat_count_; }
  StepIndex sat_watchdog_steps() const noexcept { return sat_limit_ == kNoWatchdog ? 0 : sat_limit_; }
  StepIndex sat_watchdog_leak() const noexcept { return sat_leak_; }

  Fault fault() const noexcept { return fault_; }
  int fault_code() const noexcept { return static_cast<int>(fault_); }
  bool faulted() const noexcept { return fault_ != Fault::none; }
  // Completed (non-faulted) steps since the last reset: the k of the on/off window.
  StepIndex steps() const noexcept { return k_; }
  // The state z after the last step (for the LQG: x[k+1|k]).
  const StateVector& state() const noexcept { return z_; }
  // The law acts at step k when START <= k < STOP (STOP = -1: forever).
  bool in_window(StepIndex k) const noexcept { return contract::in_window(k, on_start_, on_stop_); }

  const char* symbol() const noexcept { return symbol_; }
  Law law() const noexcept { return law_; }
  Scalar amplitude_v() const noexcept { return amplitude_; }
  Scalar u_max_v() const noexcept { return u_max_; }
  Scalar y_max_v() const noexcept { return y_max_; }
  StepIndex on_start_step() const noexcept { return on_start_; }
  StepIndex on_stop_step() const noexcept { return on_stop_; }
  double rate_hz() const noexcept { return rate_hz_; }
  double ts_s() const noexcept { return ts_s_; }
  // The coefficients the step reads. Literal form: the header's F, G, H, J, P, S; folded form: P F, P G + S,
  // H F, H G + J; both: Q, Z0 (rounded to Scalar). An accessor of the other form does not compile.
  const auto& F() const noexcept { return c_.F; }
  const auto& G() const noexcept { return c_.G; }
  const auto& H() const noexcept { return c_.H; }
  Scalar J() const noexcept { return c_.J; }
  const auto& P() const noexcept { return c_.P; }
  const auto& S() const noexcept { return c_.S; }
  const auto& PF() const noexcept { return c_.PF; }
  const auto& PGS() const noexcept { return c_.PGS; }
  const auto& HF() const noexcept { return c_.HF; }
  Scalar HGJ() const noexcept { return c_.HGJ; }
  const auto& Q() const noexcept { return c_.Q; }
  const auto& Z0() const noexcept { return c_.Z0; }

 private:
  // The one construction path of both spec kinds: the scalars (rounded to Scalar; a spec's own float scalars
  // are copied), the spec checks (every build type), then the coefficients. A refused spec (spec_problem())
  // leaves every coefficient zero and the controller permanently in fault 5, 0 V out, without reading the
  // arrays; so does a coefficient that overflows Scalar. The traits path (make_controller<Traits, Scalar>())
  // also checks nz and the law at compile time.
  template <class Spec>
  void init(const Spec& spec) noexcept {
    spec_problem_ = spec_problem(spec, NZ);
    symbol_ = spec.symbol;
    law_ = spec.law == 1 ? Law::sign : Law::linear;
    amplitude_ = static_cast<Scalar>(spec.amplitude_v);
    u_max_ = finite_range(static_cast<Scalar>(spec.u_max_v));
    y_max_ = finite_range(static_cast<Scalar>(spec.y_max_v));
    on_start_ = spec.on_start_step;
    on_stop_ = spec.on_stop_step;
    sat_limit_ = contract::watchdog_limit(spec.sat_watchdog_steps);  // 0 (none): kNoWatchdog
    sat_leak_ = contract::watchdog_leak_count(spec.sat_watchdog_leak);
    rate_hz_ = spec.rate_hz;
    ts_s_ = spec.ts_s;
    std::memset(static_cast<void*>(&c_), 0, sizeof c_);
    if (spec_problem_ == nullptr) {
      detail::load(spec, c_);
      // A number finite in double may overflow Scalar (float above 3.4e38), here or in the folded products; the
      // float arrays are copied as they were checked.
      if constexpr (std::is_same<Spec, ControllerSpec>::value) {
        if (!(detail::all_finite(c_) && std::isfinite(amplitude_) && std::isfinite(u_max_)))
          spec_problem_ = "a number overflows the scalar type";
      }
    }
    if (spec_problem_ != nullptr) {  // refused: no output range (u_max 0), zero coefficients, fault 5
      std::memset(static_cast<void*>(&c_), 0, sizeof c_);
      u_max_ = Scalar(0);
    }
    reset();
  }

  template <class C>
  friend typename C::scalar_type contract::step(C& c, typename C::scalar_type y) noexcept;

  // The kernels of contract::step().
  // The first accepted sample after a reset starts the state: a sensor filter at rest on it (no derivative kick
  // when switched on under a static deflection), an estimator at zero (Z0 = 0). (Into a local: on the first step
  // the start state goes straight into the registers the products read.)
  SMARTBEAM_INLINE StateVector start_state(Scalar y) const noexcept {
    StateVector z = z_;
    if (k_ == 0) z = c_.Z0 * y;
    return z;
  }
  // v; the literal form also leaves zc = F z + G y (the LQG current estimator's x[k|k]).
  SMARTBEAM_INLINE Scalar law_input(const StateVector& z, Scalar y, StateVector& zc) const noexcept {
    return detail::law_input(c_, z, y, zc);
  }
  // A faulting step (3, 4) leaves the state it started from (Z0 y on a first step), as the contract says.
  SMARTBEAM_INLINE void keep_state(const StateVector& z) noexcept { z_ = z; }
  // The update with the applied voltage u_sat.
  SMARTBEAM_INLINE void next_state(const StateVector& z, const StateVector& zc, Scalar y, Scalar u_sat) noexcept {
    detail::next_state(c_, z, zc, y, u_sat, z_);
  }
  static SMARTBEAM_INLINE Scalar sign(Scalar v) noexcept { return detail::sign(v); }

  // A range of +inf (sensor or saturation) means "every finite value": the largest finite Scalar, so that the
  // step's single compares still catch an infinite sample or law output (a NaN range stays NaN).
  static Scalar finite_range(Scalar y_max) noexcept { return std::min(y_max, std::numeric_limits<Scalar>::max()); }

  Scalar trip(Fault f) noexcept {
    fault_ = f;
    return Scalar(0);
  }

  // The watchdog's limit when there is none: what the contract makes of SAT_WATCHDOG_STEPS = 0 (the largest count).
  static constexpr std::int32_t kNoWatchdog = contract::watchdog_limit(0);

  detail::Coefficients<Scalar, NZ, FORM> c_;
  StateVector z_;
  StepIndex k_ = 0;
  Fault fault_ = Fault::none;
  const char* spec_problem_ = nullptr;  // set before the arrays are read (and by the rounding check)
  const char* symbol_ = nullptr;
  Law law_ = Law::linear;
  Scalar amplitude_ = Scalar(0), u_max_ = Scalar(0), y_max_ = Scalar(0);
  StepIndex on_start_ = 0, on_stop_ = -1;
  std::int32_t sat_limit_ = kNoWatchdog;
  std::int32_t sat_leak_ = 0;
  std::int32_t sat_count_ = 0;
  double rate_hz_ = 0.0, ts_s_ = 0.0;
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
  const char* spec_error() const noexcept {
    return refused_ ? "y_max_v is not > 0" : nullptr;
  }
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

// A float folded controller is made from the header's float arrays (Traits::folded_float()), every other one
// from its double arrays (Traits::spec()).
template <class Traits, class Scalar, Form FORM = Form::folded>
ControllerFor<Traits, Scalar, FORM> make_controller() noexcept {
  static_assert(Traits::NZ >= 1, "the contract requires NZ >= 1");
  if constexpr (std::is_same<Scalar, float>::value && FORM == Form::folded) {
    return ControllerFor<Traits, Scalar, FORM>(Traits::folded_float());
  } else {
    return ControllerFor<Traits, Scalar, FORM>(Traits::spec());
  }
}

}  // namespace smartbeam
