// Fixed-size Eigen types shared by the controllers, the plant and the loop.
//
// Everything is sized at compile time (from the generated dimensions), so that no Eigen expression in the
// control path can allocate: a fixed-size Eigen object lives on the stack or inside its owner.
#pragma once

#include <cstdint>

#include <Eigen/Core>

// The fault checks (a NaN or infinite sample, state or coefficient) need IEEE NaN/inf semantics: -ffast-math
// (__FAST_MATH__) and -ffinite-math-only (__FINITE_MATH_ONLY__, which -ffast-math implies but which also comes
// alone, e.g. from -Ofast or a vendor's "fast" preset) let the compiler delete every isfinite() and NaN compare,
// so that step(NaN) returns NaN with fault 0. Refused here, where every firmware header comes through.
#if defined(__FAST_MATH__) || (defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__)
#error "smartbeam: the fault checks need IEEE NaN/inf semantics; do not build the firmware with -ffast-math, -ffinite-math-only or -Ofast"
#endif

// The per-sample functions (controller step, plant advance, loop step) are small and called once per sample:
// everything they call is inlined into them. Eigen's fixed-size kernels are otherwise left out of line at -O2
// (GCC's inlining limits), which costs about a quarter of a plant step in calls and spills.
#if defined(__GNUC__) || defined(__clang__)
#define SMARTBEAM_HOT __attribute__((flatten))
#else
#define SMARTBEAM_HOT
#endif

// SMARTBEAM_EXACT_ORDER: which evaluation order the control path's sums use (arithmetic.hpp says what each
// order is; the plant follows it too). 1: the contract's fixed order, bit-identical between the Cortex-M build
// and the host builds compared with it (default on a 32-bit Arm target); 0: the desktop's vectorised order.
#ifndef SMARTBEAM_EXACT_ORDER
#if defined(__arm__)
#define SMARTBEAM_EXACT_ORDER 1
#else
#define SMARTBEAM_EXACT_ORDER 0
#endif
#endif

#if defined(__GNUC__)
#define SMARTBEAM_INLINE __attribute__((always_inline)) inline
#else
#define SMARTBEAM_INLINE inline
#endif

// The spec checks run once, at construction: kept out of line and not unrolled, so that they cost a Cortex-M's
// flash a few hundred bytes, not a copy per array (contract.hpp's checks and spec.hpp's, arithmetic.hpp's loads).
#if defined(__GNUC__)
#define SMARTBEAM_COLD __attribute__((noinline, cold))
#else
#define SMARTBEAM_COLD
#endif

namespace smartbeam {

// Scalar is float (microcontroller FPU) or double (validation against the Python reference).
template <class Scalar>
struct is_supported_scalar {
  static constexpr bool value = false;
};
template <>
struct is_supported_scalar<float> {
  static constexpr bool value = true;
};
template <>
struct is_supported_scalar<double> {
  static constexpr bool value = true;
};

template <class Scalar, int N>
using Vector = Eigen::Matrix<Scalar, N, 1>;
template <class Scalar, int N>
using RowVector = Eigen::Matrix<Scalar, 1, N>;
template <class Scalar, int R, int C>
using Matrix = Eigen::Matrix<Scalar, R, C>;  // column-major: a mat-vec product is then a vectorised axpy
// Per-mode coefficient arrays of the block-diagonal plant (structure of arrays, so they vectorise).
template <class Scalar, int N>
using ModalArray = Eigen::Array<Scalar, N, 1>;

// y = A x for the small fixed-size matrices of the control path, column by column: one broadcast of x_j per
// column and whole-packet multiply-adds down the column, in two interleaved accumulators so that the chain of
// dependent additions is half as long. Eigen's own product sends an 8 x 8 matrix-vector product to its run-time
// sized GEMV kernel, and its lazyProduct re-broadcasts x_j for every row packet; this is faster than either at
// these sizes. y must not alias x.
template <class Scalar, int R, int C, int OPT>
SMARTBEAM_HOT inline void small_matvec(const Eigen::Matrix<Scalar, R, C, OPT>& A,
                                       const Eigen::Matrix<Scalar, C, 1>& x,
                                       Eigen::Matrix<Scalar, R, 1>& y) noexcept {
  if (C == 1) {
    y.noalias() = A.col(0) * x(0);
    return;
  }
  Eigen::Matrix<Scalar, R, 1> odd;
  y.noalias() = A.col(0) * x(0);
  odd.noalias() = A.col(1) * x(1);
  for (int j = 2; j + 1 < C; j += 2) {
    y.noalias() += A.col(j) * x(j);
    odd.noalias() += A.col(j + 1) * x(j + 1);
  }
  if (C % 2 == 1) y.noalias() += A.col(C - 1) * x(C - 1);
  y += odd;
}

// The step counter of a controller and of the loop. 64 bits on every target: a 32-bit `long` would wrap after
// 2.5 days at 10 kHz.
using StepIndex = std::int64_t;

}  // namespace smartbeam

// Fault, fault_name() and the contract's checks: generated from smartbeam.codegen.contract (the description the
// C step is written from too).
#include "smartbeam/contract.hpp"

namespace smartbeam {

// The control laws of the contract (<P>_LAW).
enum class Law : int { linear = 0, sign = 1 };

}  // namespace smartbeam
