// The controller's arithmetic: the coefficients each form of the step reads, how they are made from a spec
// (rounded, or folded in double, or copied from the header's float arrays), and the two linear-algebra kernels
// of the step (the law input v, the next state z), in one of two evaluation orders chosen at compile time.
//
// SMARTBEAM_EXACT_ORDER = 1: every sum in the fixed order of the contract's transcription (index order, one
// accumulator per output, multiply-adds fused only where SMARTBEAM_FMA says): the Cortex-M build, and the host
// build that is compared with it bit for bit (the PIL's host reference, the bindings). Default on a 32-bit Arm
// target. SMARTBEAM_EXACT_ORDER = 0 (default on every other target): Eigen's vectorised products (the desktop
// loop, where bit-equality with the MCU is not the point and a 9-deep scalar chain costs twice the time).
// Both orders compute the same map; they differ only in rounding.
#pragma once

#include <cmath>
#include <cstring>
#include <type_traits>

#include "smartbeam/spec.hpp"
#include "smartbeam/types.hpp"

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

#ifndef SMARTBEAM_EXACT_ORDER
#if defined(__arm__)
#define SMARTBEAM_EXACT_ORDER 1
#else
#define SMARTBEAM_EXACT_ORDER 0
#endif
#endif

namespace smartbeam {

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

// What each form's step reads, and nothing else (on the M4 every byte of it is RAM). The folded form's members
// are in the order the step reads them (HGJ, HF, PGS, Q, then P F column by column; Z0 only on a first step),
// none of them aligned beyond float, so that they are one contiguous run the M4 loads in blocks.
template <class Scalar, int NZ, Form FORM>
struct Coefficients;
template <class Scalar, int NZ>
struct Coefficients<Scalar, NZ, Form::folded> {
  Scalar HGJ = Scalar(0);                                   // H G + J
  Eigen::Matrix<Scalar, 1, NZ, Eigen::RowMajor | Eigen::DontAlign> HF;  // H F
  Eigen::Matrix<Scalar, NZ, 1, Eigen::DontAlign> PGS, Q;    // P G + S, Q
  Eigen::Matrix<Scalar, NZ, NZ, Eigen::DontAlign> PF;       // P F, column-major: a column is NZ in a row
  Eigen::Matrix<Scalar, NZ, 1, Eigen::DontAlign> Z0;
};
template <class Scalar, int NZ>
struct Coefficients<Scalar, NZ, Form::literal> {
  Matrix<Scalar, NZ, NZ> F, P;
  Vector<Scalar, NZ> G, Q, S, Z0;
  RowVector<Scalar, NZ> H;
  Scalar J = Scalar(0);
};

// The coefficients from the header's double arrays, rounded to Scalar once. Folded form: the products are
// accumulated in double first (the order of smartbeam.codegen.headers.folded_float, which writes the same numbers rounded
// to float into the header, so that both routes give the same float coefficients).
template <class Scalar, int NZ, Form FORM>
SMARTBEAM_COLD void load(const ControllerSpec& spec, Coefficients<Scalar, NZ, FORM>& c) noexcept {
  if constexpr (FORM == Form::literal) {
    for (int i = 0; i < NZ; ++i) {
      for (int j = 0; j < NZ; ++j) {
        c.F(i, j) = static_cast<Scalar>(spec.F[i * NZ + j]);
        c.P(i, j) = static_cast<Scalar>(spec.P[i * NZ + j]);
      }
      c.G(i) = static_cast<Scalar>(spec.G[i]);
      c.H(i) = static_cast<Scalar>(spec.H[i]);
      c.S(i) = static_cast<Scalar>(spec.S[i]);
    }
    c.J = static_cast<Scalar>(spec.J[0]);
  } else {
    for (int i = 0; i < NZ; ++i) {
      double n = spec.S[i], r = 0.0;
      for (int l = 0; l < NZ; ++l) {
        n += spec.P[i * NZ + l] * spec.G[l];
        r += spec.H[l] * spec.F[l * NZ + i];
      }
      for (int j = 0; j < NZ; ++j) {
        double m = 0.0;
        for (int l = 0; l < NZ; ++l) m += spec.P[i * NZ + l] * spec.F[l * NZ + j];
        c.PF(i, j) = static_cast<Scalar>(m);
      }
      c.PGS(i) = static_cast<Scalar>(n);
      c.HF(i) = static_cast<Scalar>(r);
    }
    double h = spec.J[0];
    for (int l = 0; l < NZ; ++l) h += spec.H[l] * spec.G[l];
    c.HGJ = static_cast<Scalar>(h);
  }
  for (int i = 0; i < NZ; ++i) {
    c.Q(i) = static_cast<Scalar>(spec.Q[i]);
    c.Z0(i) = static_cast<Scalar>(spec.Z0[i]);
  }
}
// The float folded coefficients from the header's float arrays: copies only (no double arithmetic, so nothing
// of the soft-double library is linked on a single-precision FPU).
template <class Scalar, int NZ, Form FORM>
SMARTBEAM_COLD void load(const FloatFoldedSpec& spec, Coefficients<Scalar, NZ, FORM>& c) noexcept {
  static_assert(std::is_same<Scalar, float>::value && FORM == Form::folded,
                "a FloatFoldedSpec makes a float folded controller only");
  for (int i = 0; i < NZ; ++i) {
    for (int j = 0; j < NZ; ++j) c.PF(i, j) = spec.PF[i * NZ + j];
    c.PGS(i) = spec.PGS[i];
    c.HF(i) = spec.HF[i];
    c.Q(i) = spec.Q[i];
    c.Z0(i) = spec.Z0[i];
  }
  c.HGJ = spec.HGJ[0];
}

// Every coefficient finite in Scalar (a number finite in double may overflow float, here or in the products).
template <class Scalar, int NZ, Form FORM>
SMARTBEAM_COLD bool all_finite(const Coefficients<Scalar, NZ, FORM>& c) noexcept {
  bool ok = c.Q.allFinite() && c.Z0.allFinite();
  if constexpr (FORM == Form::literal) {
    ok = ok && c.F.allFinite() && c.P.allFinite() && c.G.allFinite() && c.H.allFinite() && c.S.allFinite() &&
         std::isfinite(c.J);
  } else {
    ok = ok && c.PF.allFinite() && c.PGS.allFinite() && c.HF.allFinite() && std::isfinite(c.HGJ);
  }
  return ok;
}

// The law input v of state z and sample y; the literal form also leaves zc = F z + G y (the LQG's x[k|k]).
template <class Scalar, int NZ, Form FORM>
SMARTBEAM_HOT inline Scalar law_input(const Coefficients<Scalar, NZ, FORM>& c, const Vector<Scalar, NZ>& z, Scalar y,
                                      Vector<Scalar, NZ>& zc) noexcept {
  if constexpr (FORM == Form::literal) {
#if SMARTBEAM_EXACT_ORDER
    // zc = F z + G y and v = H zc + J y, each sum in index order from 0 (the C step's double order)
    for (int i = 0; i < NZ; ++i) {
      Scalar acc = Scalar(0);
      for (int j = 0; j < NZ; ++j) acc += c.F(i, j) * z(j);
      zc(i) = acc + c.G(i) * y;
    }
    Scalar v = Scalar(0);
    for (int i = 0; i < NZ; ++i) v += c.H(i) * zc(i);
    return v + c.J * y;
#else
    small_matvec(c.F, z, zc);
    zc += c.G * y;
    return c.H.dot(zc) + c.J * y;
#endif
  } else {
    (void)zc;
#if SMARTBEAM_EXACT_ORDER
    Scalar v = c.HGJ * y;  // = H (F z + G y) + J y, term by term
#if defined(__GNUC__)
#pragma GCC unroll 16
#endif
    for (int j = 0; j < NZ; ++j) v = madd(c.HF(j), z(j), v);
    return v;
#else
    return c.HF.dot(z) + c.HGJ * y;
#endif
  }
}

// The next state from z (zc for the literal form), y and the applied voltage u_sat, into zn (not aliasing).
template <class Scalar, int NZ, Form FORM>
SMARTBEAM_HOT inline void next_state(const Coefficients<Scalar, NZ, FORM>& c, const Vector<Scalar, NZ>& z,
                                     const Vector<Scalar, NZ>& zc, Scalar y, Scalar u_sat,
                                     Vector<Scalar, NZ>& zn) noexcept {
  if constexpr (FORM == Form::literal) {
    (void)z;
    // z = P zc + Q u_sat + S y: the estimator is told the voltage actually applied
#if SMARTBEAM_EXACT_ORDER
    for (int i = 0; i < NZ; ++i) {
      Scalar acc = Scalar(0);
      for (int j = 0; j < NZ; ++j) acc += c.P(i, j) * zc(j);
      zn(i) = acc + c.Q(i) * u_sat + c.S(i) * y;
    }
#else
    small_matvec(c.P, zc, zn);
    zn += c.Q * u_sat;
    zn += c.S * y;
#endif
  } else {
    (void)zc;
#if SMARTBEAM_EXACT_ORDER
    // z = (P F) z + (P G + S) y + Q u_sat, column by column of P F: NZ independent accumulators (no chain of
    // dependent additions), every coefficient loaded once, in the order they are stored.
#if defined(__GNUC__)
#pragma GCC unroll 16
#endif
    for (int i = 0; i < NZ; ++i) zn(i) = madd(c.PGS(i), y, c.Q(i) * u_sat);
#if defined(__GNUC__)
#pragma GCC unroll 16
#endif
    for (int j = 0; j < NZ; ++j) {
      const Scalar zj = z(j);
#if defined(__GNUC__)
#pragma GCC unroll 16
#endif
      for (int i = 0; i < NZ; ++i) zn(i) = madd(c.PF(i, j), zj, zn(i));
    }
#else
    Vector<Scalar, NZ> pfz;
    small_matvec(c.PF, z, pfz);
    zn.noalias() = c.PGS * y + c.Q * u_sat + pfz;
#endif
  }
}

}  // namespace detail
}  // namespace smartbeam
