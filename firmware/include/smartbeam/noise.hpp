// The portable white noise of GENERATED_HEADERS.md ("The white noise"), so that the firmware, the native
// executable and the Python reference draw the same numbers for the same seed.
//
// Counter-based: value i depends only on (seed, i), so there is no generator state to carry or to get out of
// step, and any sample can be recomputed on its own. Every operation below is the contract's, in the
// contract's order; the floating-point steps are exactly rounded IEEE double operations plus libm's log, cos
// and sqrt, so a Python implementation with math.log/math.cos agrees to the last bit on the same libm.
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>

#include "smartbeam/types.hpp"

namespace smartbeam {
namespace noise {

constexpr std::uint64_t kGolden = 0x9E3779B97F4A7C15ULL;

// splitmix64 of the counter: z = s + (i + 1) * golden, then the three mixing steps (all mod 2^64; unsigned
// arithmetic wraps by definition, so there is no undefined behaviour here).
constexpr std::uint64_t splitmix64(std::uint64_t seed, std::uint64_t i) noexcept {
  std::uint64_t z = seed + (i + 1U) * kGolden;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

// u_i = ((z >> 11) + 0.5) * 2^-53, in (0, 1]. (z >> 11) < 2^53 converts exactly; the + 0.5 rounds to nearest
// even like any double addition (Python's int + float does the same), and the power of two scales exactly.
// (The largest counter value rounds up to exactly 1.0, which gives g = 0 below: harmless, and the contract's.)
inline double uniform(std::uint64_t seed, std::uint64_t i) noexcept {
  return (static_cast<double>(splitmix64(seed, i) >> 11) + 0.5) * 0x1p-53;
}

// The j-th standard normal: Box-Muller's cosine branch g_j = sqrt(-2 ln u_{2j}) cos(2 pi u_{2j+1}).
inline double standard_normal(std::uint64_t seed, std::uint64_t j) noexcept {
  constexpr double kTwoPi = 2.0 * 3.14159265358979323846;  // 2 * pi rounds exactly like Python's 2.0 * math.pi
  const double u0 = uniform(seed, 2U * j);
  const double u1 = uniform(seed, 2U * j + 1U);
  return std::sqrt(-2.0 * std::log(u0)) * std::cos(kTwoPi * u1);
}

}  // namespace noise

// The white-noise tip force of the contract: F_k = NOISE_STD_N * g_{floor(k / HOLD)}, computed in double and
// rounded once to Scalar. The last normal is cached, so a held sample costs one division and a compare.
template <class Scalar>
class WhiteNoiseForce {
 public:
  // A hold of 0 or fewer steps, or a non-finite or negative std, is refused: valid() is false and every sample
  // is NaN, so that the loop's controller faults on the first sample (fault 1) instead of running on a noise
  // that is not the contract's.
  WhiteNoiseForce(std::uint64_t seed, double std_n, StepIndex hold_steps) noexcept
      : seed_(seed), std_n_(std_n), hold_(hold_steps > 0 ? hold_steps : 1),
        valid_(hold_steps > 0 && std::isfinite(std_n) && std_n >= 0) {}

  bool valid() const noexcept { return valid_; }

  Scalar operator()(StepIndex k) noexcept {
    if (!valid_) return std::numeric_limits<Scalar>::quiet_NaN();
    // Inside the held interval of the cached sample: no division (a 64-bit divide costs more than the rest of
    // a plant step). Negative steps do not occur in a loop; they map to sample 0.
    if (k >= k_begin_ && k < k_end_) return f_;
    const StepIndex j = k > 0 ? k / hold_ : 0;
    k_begin_ = j * hold_;
    k_end_ = k_begin_ + hold_;
    f_ = static_cast<Scalar>(std_n_ * noise::standard_normal(seed_, static_cast<std::uint64_t>(j)));
    return f_;
  }

  std::uint64_t seed() const noexcept { return seed_; }
  double std_n() const noexcept { return std_n_; }
  StepIndex hold_steps() const noexcept { return hold_; }

 private:
  std::uint64_t seed_;
  double std_n_;
  StepIndex hold_;
  bool valid_;
  StepIndex k_begin_ = 0, k_end_ = 0;  // the held interval [k_begin, k_end) of f_; empty at first
  Scalar f_ = Scalar(0);
};

}  // namespace smartbeam
