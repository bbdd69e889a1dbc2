// Fixed-size Eigen types shared by the controllers, the plant and the loop.
//
// Everything is sized at compile time (from the generated dimensions), so that no Eigen expression in the
// control path can allocate: a fixed-size Eigen object lives on the stack or inside its owner.
#pragma once

#include <cstdint>

#include <Eigen/Core>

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

// The step counter of a controller and of the loop. 64 bits on every target: a 32-bit `long` would wrap after
// 2.5 days at 10 kHz.
using StepIndex = std::int64_t;

// Fault codes of GENERATED_HEADERS.md (the values are the contract's, also written to the CSV).
enum class Fault : std::uint8_t {
  none = 0,
  non_finite_input = 1,    // the sensor sample was NaN or +-inf
  input_out_of_range = 2,  // abs(y) > Y_MAX
  non_finite_state = 3,    // the law produced a non-finite voltage (diverged or poisoned state)
};

inline const char* fault_name(Fault f) noexcept {
  switch (f) {
    case Fault::none: return "none";
    case Fault::non_finite_input: return "non-finite input";
    case Fault::input_out_of_range: return "input out of range";
    case Fault::non_finite_state: return "non-finite state";
  }
  return "unknown";
}

// The control laws of the contract (<P>_LAW).
enum class Law : int { linear = 0, sign = 1 };

}  // namespace smartbeam
