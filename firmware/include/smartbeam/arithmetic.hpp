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

// (SMARTBEAM_EXACT_ORDER's default is set in types.hpp: the plant reads it too.)

// SMARTBEAM_BLOCK_LOADS = 1: the float folded step's coefficients come in with multi-register loads (VLDMIA, one
// instruction for a column of P F instead of NZ single VLDRs) and the state goes out with one VSTMIA: the same
// operations on the same numbers in the same order (so the same bits, which the PIL checks against the host's
// plain loads), 40 % fewer instructions. Default on for GCC on an Arm core with a single-precision FPU; the
// coefficients are laid out for it (detail::Coefficients: contiguous, in the order the step reads them).
#ifndef SMARTBEAM_BLOCK_LOADS
#if defined(__arm__) && defined(__ARM_FP) && (__ARM_FP & 4) && defined(__GNUC__) && !defined(__clang__)
#define SMARTBEAM_BLOCK_LOADS 1
#else
#define SMARTBEAM_BLOCK_LOADS 0
#endif
#endif


namespace smartbeam {

#if SMARTBEAM_BLOCK_LOADS
namespace detail {
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wregister"  // explicit register variables: the one way to name an asm operand's register
// Block<K>::load(p, r): r[0..K-1] = p[0..K-1] with one VLDMIA into s16..s(15+K) (K <= 9), p advanced past them.
// (One pattern per K: the register list of VLDM must be literal, and only local register variables bind an asm
// operand to a named register.)
template <int K>
struct Block;
template <>
struct Block<1> {
  static SMARTBEAM_INLINE void load(const float*& p, float* r) noexcept {
    register float r0 __asm__("s16");
    __asm__("vldmia %[p]!, {s16}" : "=t"(r0), [p] "+r"(p) : "m"(*reinterpret_cast<const float(*)[1]>(p)));
    r[0] = r0;
  }
};
template <>
struct Block<2> {
  static SMARTBEAM_INLINE void load(const float*& p, float* r) noexcept {
    register float r0 __asm__("s16"), r1 __asm__("s17");
    __asm__("vldmia %[p]!, {s16-s17}" : "=t"(r0), "=t"(r1), [p] "+r"(p) : "m"(*reinterpret_cast<const float(*)[2]>(p)));
    r[0] = r0; r[1] = r1;
  }
};
template <>
struct Block<3> {
  static SMARTBEAM_INLINE void load(const float*& p, float* r) noexcept {
    register float r0 __asm__("s16"), r1 __asm__("s17"), r2 __asm__("s18");
    __asm__("vldmia %[p]!, {s16-s18}" : "=t"(r0), "=t"(r1), "=t"(r2), [p] "+r"(p) : "m"(*reinterpret_cast<const float(*)[3]>(p)));
    r[0] = r0; r[1] = r1; r[2] = r2;
  }
};
template <>
struct Block<4> {
  static SMARTBEAM_INLINE void load(const float*& p, float* r) noexcept {
    register float r0 __asm__("s16"), r1 __asm__("s17"), r2 __asm__("s18"), r3 __asm__("s19");
    __asm__("vldmia %[p]!, {s16-s19}" : "=t"(r0), "=t"(r1), "=t"(r2), "=t"(r3), [p] "+r"(p) : "m"(*reinterpret_cast<const float(*)[4]>(p)));
    r[0] = r0; r[1] = r1; r[2] = r2; r[3] = r3;
  }
};
template <>
struct Block<5> {
  static SMARTBEAM_INLINE void load(const float*& p, float* r) noexcept {
    register float r0 __asm__("s16"), r1 __asm__("s17"), r2 __asm__("s18"), r3 __asm__("s19"), r4 __asm__("s20");
    __asm__("vldmia %[p]!, {s16-s20}" : "=t"(r0), "=t"(r1), "=t"(r2), "=t"(r3), "=t"(r4), [p] "+r"(p) : "m"(*reinterpret_cast<const float(*)[5]>(p)));
    r[0] = r0; r[1] = r1; r[2] = r2; r[3] = r3; r[4] = r4;
  }
};
template <>
struct Block<6> {
  static SMARTBEAM_INLINE void load(const float*& p, float* r) noexcept {
    register float r0 __asm__("s16"), r1 __asm__("s17"), r2 __asm__("s18"), r3 __asm__("s19"), r4 __asm__("s20"), r5 __asm__("s21");
    __asm__("vldmia %[p]!, {s16-s21}" : "=t"(r0), "=t"(r1), "=t"(r2), "=t"(r3), "=t"(r4), "=t"(r5), [p] "+r"(p) : "m"(*reinterpret_cast<const float(*)[6]>(p)));
    r[0] = r0; r[1] = r1; r[2] = r2; r[3] = r3; r[4] = r4; r[5] = r5;
  }
};
template <>
struct Block<7> {
  static SMARTBEAM_INLINE void load(const float*& p, float* r) noexcept {
    register float r0 __asm__("s16"), r1 __asm__("s17"), r2 __asm__("s18"), r3 __asm__("s19"), r4 __asm__("s20"), r5 __asm__("s21"), r6 __asm__("s22");
    __asm__("vldmia %[p]!, {s16-s22}" : "=t"(r0), "=t"(r1), "=t"(r2), "=t"(r3), "=t"(r4), "=t"(r5), "=t"(r6), [p] "+r"(p) : "m"(*reinterpret_cast<const float(*)[7]>(p)));
    r[0] = r0; r[1] = r1; r[2] = r2; r[3] = r3; r[4] = r4; r[5] = r5; r[6] = r6;
  }
};
template <>
struct Block<8> {
  static SMARTBEAM_INLINE void load(const float*& p, float* r) noexcept {
    register float r0 __asm__("s16"), r1 __asm__("s17"), r2 __asm__("s18"), r3 __asm__("s19"), r4 __asm__("s20"), r5 __asm__("s21"), r6 __asm__("s22"), r7 __asm__("s23");
    __asm__("vldmia %[p]!, {s16-s23}" : "=t"(r0), "=t"(r1), "=t"(r2), "=t"(r3), "=t"(r4), "=t"(r5), "=t"(r6), "=t"(r7), [p] "+r"(p) : "m"(*reinterpret_cast<const float(*)[8]>(p)));
    r[0] = r0; r[1] = r1; r[2] = r2; r[3] = r3; r[4] = r4; r[5] = r5; r[6] = r6; r[7] = r7;
  }
};
template <>
struct Block<9> {
  static SMARTBEAM_INLINE void load(const float*& p, float* r) noexcept {
    register float r0 __asm__("s16"), r1 __asm__("s17"), r2 __asm__("s18"), r3 __asm__("s19"), r4 __asm__("s20"), r5 __asm__("s21"), r6 __asm__("s22"), r7 __asm__("s23"), r8 __asm__("s24");
    __asm__("vldmia %[p]!, {s16-s24}" : "=t"(r0), "=t"(r1), "=t"(r2), "=t"(r3), "=t"(r4), "=t"(r5), "=t"(r6), "=t"(r7), "=t"(r8), [p] "+r"(p) : "m"(*reinterpret_cast<const float(*)[9]>(p)));
    r[0] = r0; r[1] = r1; r[2] = r2; r[3] = r3; r[4] = r4; r[5] = r5; r[6] = r6; r[7] = r7; r[8] = r8;
  }
};
#pragma GCC diagnostic pop

// N consecutive floats in blocks of at most 9, from p on; p is left after them.
template <int N>
SMARTBEAM_INLINE void load_floats(const float*& p, float* r) noexcept {
  constexpr int K = N > 9 ? 9 : N;
  Block<K>::load(p, r);
  if constexpr (N > K) load_floats<N - K>(p, r + K);
}
}  // namespace detail
#endif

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
// are in the order the step reads them (HGJ, HF, Q, PGS, then P F column by column; Z0 only on a first step),
// none of them aligned beyond float, so that they are one contiguous run the M4 loads in blocks.
template <class Scalar, int NZ, Form FORM>
struct Coefficients;
template <class Scalar, int NZ>
struct Coefficients<Scalar, NZ, Form::folded> {
  // (Unaligned where the MCU's order is kept, so that nothing pads the run; aligned for the desktop's SIMD.)
  static constexpr int kAlign = SMARTBEAM_EXACT_ORDER ? Eigen::DontAlign : Eigen::AutoAlign;
  Scalar HGJ = Scalar(0);                                   // H G + J
  Eigen::Matrix<Scalar, 1, NZ, Eigen::RowMajor | kAlign> HF;  // H F
  Eigen::Matrix<Scalar, NZ, 1, kAlign> Q, PGS;              // Q, P G + S
  Eigen::Matrix<Scalar, NZ, NZ, kAlign> PF;                 // P F, column-major: a column is NZ in a row
  Eigen::Matrix<Scalar, NZ, 1, kAlign> Z0;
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
#if SMARTBEAM_BLOCK_LOADS
    if constexpr (std::is_same<Scalar, float>::value) {
      float hf[NZ];
      const float* p = c.HF.data();
      load_floats<NZ>(p, hf);
      float v = c.HGJ * y;
#pragma GCC unroll 16
      for (int j = 0; j < NZ; ++j) v = madd(hf[j], z(j), v);
      return v;
    }
#endif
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
#if SMARTBEAM_BLOCK_LOADS
    if constexpr (std::is_same<Scalar, float>::value) {  // the exact order below, with block loads
      float q[NZ], pgs[NZ], acc[NZ], col[NZ];
      const float* p = c.Q.data();  // then PGS, then P F column by column: one run (Coefficients' order)
      load_floats<NZ>(p, q);
#pragma GCC unroll 16
      for (int i = 0; i < NZ; ++i) acc[i] = q[i] * u_sat;
      load_floats<NZ>(p, pgs);
#pragma GCC unroll 16
      for (int i = 0; i < NZ; ++i) acc[i] = madd(pgs[i], y, acc[i]);
#pragma GCC unroll 16
      for (int j = 0; j < NZ; ++j) {
        load_floats<NZ>(p, col);
        const float zj = z(j);
#pragma GCC unroll 16
        for (int i = 0; i < NZ; ++i) acc[i] = madd(col[i], zj, acc[i]);
      }
#pragma GCC unroll 16
      for (int i = 0; i < NZ; ++i) zn(i) = acc[i];  // (single stores: the accumulators are not in one bank)
      return;
    }
#endif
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
