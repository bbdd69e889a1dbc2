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
};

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

  // Copies and rounds the header's arrays (outside the control path). spec.nz must equal NZ; the traits path
  // (make_controller<Traits, Scalar>()) checks that at compile time.
  explicit Controller(const ControllerSpec& spec) noexcept
      : symbol_(spec.symbol),
        law_(spec.law == 1 ? Law::sign : Law::linear),
        amplitude_(static_cast<Scalar>(spec.amplitude_v)),
        u_max_(finite_range(static_cast<Scalar>(spec.u_max_v))),
        y_max_(finite_range(static_cast<Scalar>(spec.y_max_v))),
        on_start_(spec.on_start_step),
        on_stop_(spec.on_stop_step),
        rate_hz_(spec.rate_hz),
        ts_s_(spec.ts_s) {
    assert(spec.nz == NZ && "controller header dimension does not match the template");
    assert((spec.law == 0 || spec.law == 1) && "unknown law");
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
      // smartbeam.headers.folded_float, which writes the same numbers rounded to float into the header).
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
    reset();
  }

  // The float folded controller from the header's float arrays: copies only (no double arithmetic, so nothing
  // of the soft-double library is linked on a single-precision FPU).
  template <class S = Scalar, Form F_ = FORM,
            typename std::enable_if<std::is_same<S, float>::value && F_ == Form::folded, int>::type = 0>
  explicit Controller(const FloatFoldedSpec& spec) noexcept
      : symbol_(spec.symbol),
        law_(spec.law == 1 ? Law::sign : Law::linear),
        amplitude_(spec.amplitude_v),
        u_max_(finite_range(spec.u_max_v)),
        y_max_(finite_range(spec.y_max_v)),
        on_start_(spec.on_start_step),
        on_stop_(spec.on_stop_step),
        rate_hz_(spec.rate_hz),
        ts_s_(spec.ts_s) {
    assert(spec.nz == NZ && "controller header dimension does not match the template");
    assert((spec.law == 0 || spec.law == 1) && "unknown law");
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
    Scalar u_sat = u;
    if (!(std::abs(u) <= u_max_)) {
      if (!std::isfinite(u)) {
        z_ = z;  // the state the faulting step started from (Z0 y on a first step), as the contract leaves it
        return trip(Fault::non_finite_state);
      }
      u_sat = std::copysign(u_max_, u);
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

  // Zeroes the state and the step counter and clears the fault (the only way out of a fault).
  void reset() noexcept {
    z_.setZero();
    k_ = 0;
    fault_ = Fault::none;
  }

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

  detail::Coefficients<Scalar, NZ, FORM> c_;
  StateVector z_;
  StepIndex k_ = 0;
  Fault fault_ = Fault::none;
  const char* symbol_;
  Law law_;
  Scalar amplitude_, u_max_, y_max_;
  StepIndex on_start_, on_stop_;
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

  explicit OpenController(Scalar y_max_v = std::numeric_limits<Scalar>::infinity()) noexcept : y_max_(y_max_v) {}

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
    fault_ = Fault::none;
  }
  Fault fault() const noexcept { return fault_; }
  int fault_code() const noexcept { return static_cast<int>(fault_); }
  bool faulted() const noexcept { return fault_ != Fault::none; }
  StepIndex steps() const noexcept { return k_; }
  const char* symbol() const noexcept { return "open"; }
  Law law() const noexcept { return Law::linear; }
  Scalar u_max_v() const noexcept { return Scalar(0); }
  Scalar y_max_v() const noexcept { return y_max_; }

 private:
  Scalar y_max_;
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
                                          p##_Z0_f};                                                           \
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
                                         p##_Z0};                                                              \
    }                                                                                                          \
  }
