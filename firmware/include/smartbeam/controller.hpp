// The generic discrete controller of GENERATED_HEADERS.md and the "open" (0 V) controller.
//
// One step(y) -> u interface for every controller (LQG current estimator or predictor, CGVF, CAVF, open), so
// that the loop, the executable and the bindings treat them alike. The step is the contract's algorithm, in
// its order (checks, correction, law, window, non-finite check, saturation, update with the *applied* voltage).
//
// The literal form's NZ x NZ products go through small_matvec() (types.hpp), not Eigen's operator*, which would
// send an 8 x 8 product to its run-time sized, out-of-line GEMV kernel; the folded form's one product is written
// out as multiply-adds (detail::madd), fused where the target has a float FMA (SMARTBEAM_FMA).
//
// Lean for a Cortex-M4F: a controller keeps only the coefficients its form's step reads (detail::Coefficients),
// and a float folded controller made from a header (make_controller) copies the header's float arrays of the
// folded form (FloatFoldedSpec): no double arithmetic anywhere in its constructor or step.
//
// Control path (step, reset): no heap (fixed-size Eigen members only), no exceptions (everything noexcept;
// a bad sample is a latched fault, never a throw), no I/O, bounded time (no data-dependent loops).
#pragma once

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <type_traits>

#include "smartbeam/types.hpp"

#if defined(__FAST_MATH__)
#error "smartbeam: the fault checks need IEEE NaN/inf semantics; do not build the firmware with -ffast-math"
#endif

// SMARTBEAM_FMA = 1: the float folded step's multiply-adds are fused (std::fma: one rounding, exactly specified by
// IEEE 754, so every compiler and C library gives the same bits). Default on where the hardware has a float FMA
// (Cortex-M4F: VFMA.F32, __ARM_FEATURE_FMA); elsewhere 0 (a separate multiply and add), so that the host's tests
// and benchmarks keep their plain arithmetic. The host build that is compared with the target bit for bit
// (tools/mcu-pil.sh) sets it to 1. Double is never fused (on the M4 a double fma is a library call).
#ifndef SMARTBEAM_FMA
#if defined(__ARM_FEATURE_FMA) && defined(__ARM_FP) && (__ARM_FP & 4)
#define SMARTBEAM_FMA 1
#else
#define SMARTBEAM_FMA 0
#endif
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

namespace detail {

// The contract's sign law: sign(0) = 0. A NaN stays NaN (as numpy.sign does), so that a poisoned state under
// the sign law still trips fault 3 instead of hiding behind a 0 V output.
template <class Scalar>
inline Scalar sign(Scalar v) noexcept {
  if (v > Scalar(0)) return Scalar(1);
  if (v < Scalar(0)) return Scalar(-1);
  return v;  // +-0 -> the same zero; NaN -> NaN
}

// a * b + c: fused (one rounding) for float when SMARTBEAM_FMA, else a multiply then an add.
template <class Scalar>
inline Scalar madd(Scalar a, Scalar b, Scalar c) noexcept {
#if SMARTBEAM_FMA
  if constexpr (std::is_same<Scalar, float>::value) return std::fma(a, b, c);
#endif
  return a * b + c;
}

}  // namespace detail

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
};

// The spec checks run once, at construction: kept out of line and not unrolled, so that they cost a Cortex-M's
// flash a few hundred bytes, not a copy per array.
#if defined(__GNUC__)
#define SMARTBEAM_COLD __attribute__((noinline, cold))
#else
#define SMARTBEAM_COLD
#endif

namespace detail {
template <class T>
SMARTBEAM_COLD inline bool all_finite(const T* a, int n) noexcept {
#if defined(__GNUC__)
#pragma GCC unroll 1
#endif
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(a[i])) return false;
  return true;
}
// The checks both spec kinds share (the scalars); nullptr when they pass.
template <class Spec>
SMARTBEAM_COLD inline const char* common_problem(const Spec& s, int nz) noexcept {
  if (s.nz != nz) return "nz is not the compiled NZ";
  if (s.law != 0 && s.law != 1) return "law is not 0 or 1";
  if (!(std::isfinite(s.u_max_v) && s.u_max_v > 0)) return "u_max_v is not finite > 0";
  if (!(s.y_max_v > 0)) return "y_max_v is not > 0";
  if (!(std::isfinite(s.amplitude_v) && s.amplitude_v >= 0)) return "amplitude_v is not finite >= 0";
  if (s.on_start_step < 0) return "on_start_step < 0";
  if (s.on_stop_step < -1) return "on_stop_step < -1";
  if (s.sat_watchdog_steps < 0) return "sat_watchdog_steps < 0";
  return nullptr;
}
}  // namespace detail

// Why a spec is refused (nullptr: it is accepted). Checked by every Controller constructor, in every build type:
// a refused spec gives a controller that is permanently in fault 5 (invalid_spec) and outputs 0 V, and never
// reads the spec's arrays beyond what it checked. `nz` is the controller's compiled dimension.
SMARTBEAM_COLD inline const char* spec_problem(const ControllerSpec& s, int nz) noexcept {
  if (const char* p = detail::common_problem(s, nz)) return p;
  // (Not for a FloatFoldedSpec: its rate is information only, and double arithmetic there would link the
  // soft-double library into a single-precision target.)
  if (!(std::isfinite(s.rate_hz) && s.rate_hz > 0)) return "rate_hz must be finite and > 0";
  if (!(std::isfinite(s.ts_s) && s.ts_s > 0) || std::abs(s.ts_s * s.rate_hz - 1.0) > 1e-6)
    return "ts_s must be 1 / rate_hz";
  if (!s.F || !s.G || !s.H || !s.J || !s.P || !s.Q || !s.S || !s.Z0) return "a null array";
  if (!detail::all_finite(s.F, nz * nz) || !detail::all_finite(s.P, nz * nz) || !detail::all_finite(s.G, nz) ||
      !detail::all_finite(s.H, nz) || !detail::all_finite(s.Q, nz) || !detail::all_finite(s.S, nz) ||
      !detail::all_finite(s.Z0, nz) || !detail::all_finite(s.J, 1))
    return "a non-finite number";
  return nullptr;
}
SMARTBEAM_COLD inline const char* spec_problem(const FloatFoldedSpec& s, int nz) noexcept {
  if (const char* p = detail::common_problem(s, nz)) return p;
  if (!s.PF || !s.PGS || !s.HF || !s.HGJ || !s.Q || !s.Z0) return "a null array";
  if (!detail::all_finite(s.PF, nz * nz) || !detail::all_finite(s.PGS, nz) || !detail::all_finite(s.HF, nz) ||
      !detail::all_finite(s.Q, nz) || !detail::all_finite(s.Z0, nz) || !detail::all_finite(s.HGJ, 1))
    return "a non-finite number";
  return nullptr;
}

// How step() evaluates the contract's linear algebra. Both run the same algorithm (the same checks, window,
// law, saturation, the applied voltage fed to the update, the same state z = x[k+1|k]); they differ only in
// rounding (and so, for a state diverging to overflow, in the step at which it turns non-finite):
//  * literal: zc = F z + G y; v = H zc + J y; z = P zc + Q u_sat + S y, as written (two NZ x NZ products);
//  * folded (default): the products are associated once, at construction and in double,
//        v = (H F) z + (H G + J) y;   z = (P F) z + (P G + S) y + Q u_sat,
//    which is the same map with one NZ x NZ product per step instead of two: half the work of an LQG step.
//    zc is never needed on its own (u depends on it only through v). The generator also writes these products
//    rounded to float (<p>_PF_f, ...), so that a float target gets them without computing in double.
enum class Form { folded, literal };

namespace detail {

// What each form's step reads, and nothing else (on the M4 every byte of it is RAM).
template <class Scalar, int NZ, Form FORM>
struct Coefficients;
template <class Scalar, int NZ>
struct Coefficients<Scalar, NZ, Form::folded> {
  Matrix<Scalar, NZ, NZ> PF;     // P F
  Vector<Scalar, NZ> PGS, Q, Z0;  // P G + S, Q, Z0
  RowVector<Scalar, NZ> HF;       // H F
  Scalar HGJ = Scalar(0);         // H G + J
};
template <class Scalar, int NZ>
struct Coefficients<Scalar, NZ, Form::literal> {
  Matrix<Scalar, NZ, NZ> F, P;
  Vector<Scalar, NZ> G, Q, S, Z0;
  RowVector<Scalar, NZ> H;
  Scalar J = Scalar(0);
};

}  // namespace detail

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
  using StateMatrix = Matrix<Scalar, NZ, NZ>;
  using OutputRow = RowVector<Scalar, NZ>;
  static constexpr Form form = FORM;

  // Copies and rounds the header's arrays (outside the control path). The spec is checked first, in every
  // build type (spec_problem()): a refused spec (wrong nz, unknown law, bad numbers) leaves every coefficient
  // zero and the controller permanently in fault 5, 0 V out, without reading the arrays. The traits path
  // (make_controller<Traits, Scalar>()) also checks nz and the law at compile time.
  explicit Controller(const ControllerSpec& spec) noexcept
      : spec_problem_(spec_problem(spec, NZ)),
        symbol_(spec.symbol),
        law_(spec.law == 1 ? Law::sign : Law::linear),
        amplitude_(static_cast<Scalar>(spec.amplitude_v)),
        u_max_(finite_range(static_cast<Scalar>(spec.u_max_v))),
        y_max_(finite_range(static_cast<Scalar>(spec.y_max_v))),
        on_start_(spec.on_start_step),
        on_stop_(spec.on_stop_step),
        sat_limit_(watchdog_limit(spec.sat_watchdog_steps)),
        rate_hz_(spec.rate_hz),
        ts_s_(spec.ts_s) {
    if (spec_problem_ != nullptr) {
      refuse();
      return;
    }
    if constexpr (FORM == Form::literal) {
      for (int i = 0; i < NZ; ++i) {
        for (int j = 0; j < NZ; ++j) {
          c_.F(i, j) = static_cast<Scalar>(spec.F[i * NZ + j]);
          c_.P(i, j) = static_cast<Scalar>(spec.P[i * NZ + j]);
        }
        c_.G(i) = static_cast<Scalar>(spec.G[i]);
        c_.H(i) = static_cast<Scalar>(spec.H[i]);
        c_.S(i) = static_cast<Scalar>(spec.S[i]);
      }
      c_.J = static_cast<Scalar>(spec.J[0]);
    } else {
      // The folded form's coefficients, accumulated in double from the header's numbers (the order of
      // smartbeam.codegen.headers.folded_float, which writes the same numbers rounded to float into the header).
      for (int i = 0; i < NZ; ++i) {
        double n = spec.S[i], r = 0.0;
        for (int l = 0; l < NZ; ++l) {
          n += spec.P[i * NZ + l] * spec.G[l];
          r += spec.H[l] * spec.F[l * NZ + i];
        }
        for (int j = 0; j < NZ; ++j) {
          double m = 0.0;
          for (int l = 0; l < NZ; ++l) m += spec.P[i * NZ + l] * spec.F[l * NZ + j];
          c_.PF(i, j) = static_cast<Scalar>(m);
        }
        c_.PGS(i) = static_cast<Scalar>(n);
        c_.HF(i) = static_cast<Scalar>(r);
      }
      double c = spec.J[0];
      for (int l = 0; l < NZ; ++l) c += spec.H[l] * spec.G[l];
      c_.HGJ = static_cast<Scalar>(c);
    }
    for (int i = 0; i < NZ; ++i) {
      c_.Q(i) = static_cast<Scalar>(spec.Q[i]);
      c_.Z0(i) = static_cast<Scalar>(spec.Z0[i]);
    }
    // A number finite in double may overflow Scalar (float above 3.4e38), here or in the folded products.
    if (!coefficients_finite()) {
      spec_problem_ = "a number overflows the scalar type";
      refuse();
      return;
    }
    reset();
  }

  // The float folded controller from the header's float arrays: copies only (no double arithmetic, so nothing
  // of the soft-double library is linked on a single-precision FPU).
  template <class S = Scalar, Form F_ = FORM,
            typename std::enable_if<std::is_same<S, float>::value && F_ == Form::folded, int>::type = 0>
  explicit Controller(const FloatFoldedSpec& spec) noexcept
      : spec_problem_(spec_problem(spec, NZ)),
        symbol_(spec.symbol),
        law_(spec.law == 1 ? Law::sign : Law::linear),
        amplitude_(spec.amplitude_v),
        u_max_(finite_range(spec.u_max_v)),
        y_max_(finite_range(spec.y_max_v)),
        on_start_(spec.on_start_step),
        on_stop_(spec.on_stop_step),
        sat_limit_(watchdog_limit(spec.sat_watchdog_steps)),
        rate_hz_(spec.rate_hz),
        ts_s_(spec.ts_s) {
    if (spec_problem_ != nullptr) {
      refuse();
      return;
    }
    for (int i = 0; i < NZ; ++i) {
      for (int j = 0; j < NZ; ++j) c_.PF(i, j) = spec.PF[i * NZ + j];
      c_.PGS(i) = spec.PGS[i];
      c_.HF(i) = spec.HF[i];
      c_.Q(i) = spec.Q[i];
      c_.Z0(i) = spec.Z0[i];
    }
    c_.HGJ = spec.HGJ[0];
    reset();
  }

  // One sample: sensor voltage y [V] in, applied actuator voltage [V] out. The contract's algorithm, line by
  // line; see GENERATED_HEADERS.md.
  SMARTBEAM_HOT Scalar step(Scalar y) noexcept {
    if (fault_ != Fault::none) return Scalar(0);  // latched safe state until reset()
    // One compare on the normal path: abs(y) <= Y_MAX is false for a NaN and, Y_MAX being finite (clamped at
    // construction), for an infinity; only then is it told which fault it is (the contract's order: 1 before 2).
    if (!(std::abs(y) <= y_max_))
      return trip(std::isfinite(y) ? Fault::input_out_of_range : Fault::non_finite_input);
    // The first accepted sample after a reset starts the state: a sensor filter at rest on it (no derivative
    // kick when switched on under a static deflection), an estimator at zero (Z0 = 0).
    // (Into a local: on the first step the start state goes straight into the registers the products read.)
    StateVector z = z_;
    if (k_ == 0) z = c_.Z0 * y;

    Scalar v;
    StateVector zc;  // literal form: zc = F z + G y (LQG current estimator: x[k|k]); folded: never needed
    if constexpr (FORM == Form::literal) {
      small_matvec(c_.F, z, zc);
      zc += c_.G * y;
      v = c_.H.dot(zc) + c_.J * y;
    } else {
      v = c_.HGJ * y;  // = H (F z + G y) + J y, term by term
#if defined(__GNUC__)
#pragma GCC unroll 16
#endif
      for (int j = 0; j < NZ; ++j) v = detail::madd(c_.HF(j), z(j), v);
    }
    Scalar u = Scalar(0);  // outside the on-window the law is silent (the states still update)
    if (in_window(k_)) u = (law_ == Law::linear) ? v : amplitude_ * detail::sign(v);
    // clamp(u, -U_MAX, U_MAX), and fault 3 for a non-finite u: one compare on the normal path (abs(u) <= U_MAX is
    // false for a NaN and an infinity), the rest only when it fails; the clamped value is copysign(U_MAX, u).
    // The saturation watchdog rides on the same compare: a loop that asks for more than U_MAX step after step (a
    // limit cycle at the voltage limit, a diverging loop held by the clamp) is not controlling; after
    // SAT_WATCHDOG_STEPS such steps in a row it is fault 4, 0 V, latched like every fault. A step inside the
    // limits restarts the count (the normal path's only cost: one store).
    Scalar u_sat = u;
    if (!(std::abs(u) <= u_max_)) {
      if (!std::isfinite(u)) {
        z_ = z;  // the state the faulting step started from (Z0 y on a first step), as the contract leaves it
        return trip(Fault::non_finite_state);
      }
      u_sat = std::copysign(u_max_, u);
      if (++sat_run_ >= sat_limit_) {
        z_ = z;  // as for fault 3: the state the step started from
        return trip(Fault::saturated);
      }
    } else {
      sat_run_ = 0;
    }

    // z = P zc + Q u_sat + S y: the estimator is told the voltage actually applied, not the one asked for.
    if constexpr (FORM == Form::literal) {
      small_matvec(c_.P, zc, z_);
      z_ += c_.Q * u_sat;
      z_ += c_.S * y;
    } else {
      // z = (P F) z + (P G + S) y + Q u_sat, column by column of P F: NZ independent accumulators (no chain of
      // dependent additions), every coefficient loaded once.
      StateVector zn;
#if defined(__GNUC__)
#pragma GCC unroll 16
#endif
      for (int i = 0; i < NZ; ++i) zn(i) = detail::madd(c_.PGS(i), y, c_.Q(i) * u_sat);
#if defined(__GNUC__)
#pragma GCC unroll 16
#endif
      for (int j = 0; j < NZ; ++j) {
        const Scalar zj = z(j);
#if defined(__GNUC__)
#pragma GCC unroll 16
#endif
        for (int i = 0; i < NZ; ++i) zn(i) = detail::madd(c_.PF(i, j), zj, zn(i));
      }
      z_ = zn;
    }
    ++k_;
    return u_sat;
  }

  // Zeroes the state, the step counter and the watchdog's count and clears the fault (the only way out of a
  // fault), except fault 5: a refused spec stays refused.
  void reset() noexcept {
    z_.setZero();
    k_ = 0;
    sat_run_ = 0;
    fault_ = spec_problem_ != nullptr ? Fault::invalid_spec : Fault::none;
  }

  // Why the spec was refused (nullptr: it was accepted).
  const char* spec_error() const noexcept { return spec_problem_; }
  // Consecutive clipped steps so far, and the watchdog's limit (0: none).
  StepIndex saturated_steps() const noexcept { return sat_run_; }
  StepIndex sat_watchdog_steps() const noexcept { return sat_limit_ == kNoWatchdog ? 0 : sat_limit_; }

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
  // The coefficients the step reads. Literal form: the header's F, G, H, J, P, S; folded form: P F, P G + S,
  // H F, H G + J; both: Q, Z0 (rounded to Scalar). An accessor of the other form does not compile.
  const StateMatrix& F() const noexcept { return c_.F; }
  const StateVector& G() const noexcept { return c_.G; }
  const OutputRow& H() const noexcept { return c_.H; }
  Scalar J() const noexcept { return c_.J; }
  const StateMatrix& P() const noexcept { return c_.P; }
  const StateVector& S() const noexcept { return c_.S; }
  const StateMatrix& PF() const noexcept { return c_.PF; }
  const StateVector& PGS() const noexcept { return c_.PGS; }
  const OutputRow& HF() const noexcept { return c_.HF; }
  Scalar HGJ() const noexcept { return c_.HGJ; }
  const StateVector& Q() const noexcept { return c_.Q; }
  const StateVector& Z0() const noexcept { return c_.Z0; }

 private:
  // A range of +inf (sensor or saturation) means "every finite value": the largest finite Scalar, so that the
  // step's single compares still catch an infinite sample or law output (a NaN range stays NaN).
  static Scalar finite_range(Scalar y_max) noexcept { return std::min(y_max, std::numeric_limits<Scalar>::max()); }

  Scalar trip(Fault f) noexcept {
    fault_ = f;
    return Scalar(0);
  }

  bool coefficients_finite() const noexcept {
    bool ok = c_.Q.allFinite() && c_.Z0.allFinite() && std::isfinite(amplitude_) && std::isfinite(u_max_);
    if constexpr (FORM == Form::literal) {
      ok = ok && c_.F.allFinite() && c_.P.allFinite() && c_.G.allFinite() && c_.H.allFinite() &&
           c_.S.allFinite() && std::isfinite(c_.J);
    } else {
      ok = ok && c_.PF.allFinite() && c_.PGS.allFinite() && c_.HF.allFinite() && std::isfinite(c_.HGJ);
    }
    return ok;
  }
  // The watchdog's limit as the step compares it: 0 (none) becomes the largest count, so that the step needs no
  // second compare and the count cannot overflow (a loop clipped for 2^31 - 1 steps, 2.5 days at 10 kHz, trips
  // even then); larger limits are clamped to it.
  static constexpr std::int32_t kNoWatchdog = std::numeric_limits<std::int32_t>::max();
  static std::int32_t watchdog_limit(StepIndex n) noexcept {
    return (n <= 0 || n >= kNoWatchdog) ? kNoWatchdog : static_cast<std::int32_t>(n);
  }

  // A refused spec: no output range (u_max 0), fault 5 from the start (reset() keeps it).
  // Its coefficients are zeroed (one memset: the step never reads them, but the accessors may).
  void refuse() noexcept {
    std::memset(static_cast<void*>(&c_), 0, sizeof c_);
    u_max_ = Scalar(0);
    reset();
  }

  detail::Coefficients<Scalar, NZ, FORM> c_;
  StateVector z_;
  StepIndex k_ = 0;
  Fault fault_ = Fault::none;
  const char* spec_problem_;  // set before the arrays are read (and by the rounding check)
  const char* symbol_;
  Law law_;
  Scalar amplitude_, u_max_, y_max_;
  StepIndex on_start_, on_stop_;
  std::int32_t sat_limit_;
  std::int32_t sat_run_ = 0;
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
                                          static_cast<::smartbeam::StepIndex>(P##_SAT_WATCHDOG_STEPS)};        \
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
                                         static_cast<::smartbeam::StepIndex>(P##_SAT_WATCHDOG_STEPS)};         \
    }                                                                                                          \
  }
