// The loop effects of a real rig (GENERATED_HEADERS.md, "The closed loop"): the sensor's ADC, a computation
// delay of N samples and the actuator's DAC, between the plant and the controller. All off by default, and then
// the loop is the ideal one bit for bit.
//
// Converter (ADC and DAC alike): b bits, range +-R, mid-tread, saturating. The step is q = R / 2^(b-1) and the
// codes are the integers c in [-2^(b-1), 2^(b-1) - 1] (two's complement, so the +R rail itself is one step
// beyond the top code); the value of x is
//     c = clamp(round(x / q), -2^(b-1), 2^(b-1) - 1),   out = c q
// with round() half away from zero (C's round(): independent of the FPU rounding mode, unlike rint/nearbyint),
// x / q and c q computed in Scalar. A NaN passes through unchanged (no converter produces one, but the
// controller's non-finite-input fault stays observable); +-inf saturates like any value beyond the range.
// With an ADC the controller can no longer see abs(y) > Y_MAX: the converter saturates first, as a real one does.
//
// DelayLine: the computation delay, u_applied_k = c_{k-N} (c the controller's output); for k < N it holds 0 V.
// A fixed-capacity ring buffer of kMaxDelaySamples, no heap.
#pragma once

#include <cmath>

#include "smartbeam/types.hpp"

namespace smartbeam {

constexpr int kMaxDelaySamples = 16;  // the ring buffer's capacity: 1.6 ms at 10 kHz
constexpr int kMinConverterBits = 2;  // one bit of a mid-tread converter would be the codes {-1, 0} only
constexpr int kMaxConverterBits = 24;  // float holds every code exactly up to 2^24

// The rig's options; a bits value of 0 turns that converter off. A range of 0 means the loop's default: the
// controller's Y_MAX for the ADC, its U_MAX for the DAC (resolved by with_defaults()).
struct LoopEffects {
  int delay_samples = 0;
  int adc_bits = 0;
  double adc_range_v = 0.0;
  int dac_bits = 0;
  double dac_range_v = 0.0;

  LoopEffects with_defaults(double u_max_v, double y_max_v) const noexcept {
    LoopEffects e = *this;
    if (e.adc_bits != 0 && e.adc_range_v == 0.0) e.adc_range_v = y_max_v;
    if (e.dac_bits != 0 && e.dac_range_v == 0.0) e.dac_range_v = u_max_v;
    return e;
  }

  // nullptr if valid, else what is wrong (one line).
  const char* error() const noexcept {
    if (delay_samples < 0 || delay_samples > kMaxDelaySamples)
      return "the delay must be an integer number of samples from 0 to 16 (the delay line's capacity)";
    if (adc_bits != 0 && (adc_bits < kMinConverterBits || adc_bits > kMaxConverterBits))
      return "the ADC bits must be an integer from 2 to 24 (0: no ADC)";
    if (dac_bits != 0 && (dac_bits < kMinConverterBits || dac_bits > kMaxConverterBits))
      return "the DAC bits must be an integer from 2 to 24 (0: no DAC)";
    if (adc_bits != 0 && !(std::isfinite(adc_range_v) && adc_range_v > 0.0))
      return "the ADC range must be a finite number of volts > 0 (the open loop has no Y_MAX to default to: give one)";
    if (dac_bits != 0 && !(std::isfinite(dac_range_v) && dac_range_v > 0.0))
      return "the DAC range must be a finite number of volts > 0 (the open loop has no U_MAX to default to: give one)";
    return nullptr;
  }
};

template <class Scalar>
class Converter {
  static_assert(is_supported_scalar<Scalar>::value, "Scalar must be float or double");

 public:
  Converter() noexcept = default;  // off: the identity
  // bits in [2, 24] and range_v > 0 (LoopEffects::error()); anything else gives the identity.
  Converter(int bits, double range_v) noexcept {
    if (bits < kMinConverterBits || bits > kMaxConverterBits || !(range_v > 0.0) || !std::isfinite(range_v)) return;
    const double half = std::ldexp(1.0, bits - 1);  // 2^(b-1), exact
    on_ = true;
    lsb_ = static_cast<Scalar>(range_v / half);  // range / 2^(b-1): a scaling by a power of two, exact
    lo_ = static_cast<Scalar>(-half);
    hi_ = static_cast<Scalar>(half - 1.0);
  }

  Scalar operator()(Scalar x) const noexcept {
    if (!on_ || x != x) return x;  // off, or NaN: unchanged
    Scalar c = std::round(x / lsb_);
    c = c < lo_ ? lo_ : (c > hi_ ? hi_ : c);
    return c * lsb_;
  }

  bool on() const noexcept { return on_; }
  Scalar lsb() const noexcept { return lsb_; }

 private:
  bool on_ = false;
  Scalar lsb_ = Scalar(0), lo_ = Scalar(0), hi_ = Scalar(0);
};

template <class Scalar, int MAX = kMaxDelaySamples>
class DelayLine {
  static_assert(MAX >= 1, "the delay line needs a capacity");

 public:
  // n in [0, MAX] (LoopEffects::error()); a value outside is clamped to it (a defined response, no exception).
  explicit DelayLine(int n = 0) noexcept : n_(n < 0 ? 0 : (n > MAX ? MAX : n)) { reset(); }

  // Takes c_k, returns c_{k-N} (0 for k < N).
  Scalar push(Scalar c) noexcept {
    if (n_ == 0) return c;
    const Scalar out = buf_[i_];
    buf_[i_] = c;
    i_ = (i_ + 1 == n_) ? 0 : i_ + 1;
    return out;
  }

  void reset() noexcept {
    for (Scalar& b : buf_) b = Scalar(0);
    i_ = 0;
  }
  int samples() const noexcept { return n_; }

 private:
  Scalar buf_[MAX];
  int n_;
  int i_ = 0;
};

}  // namespace smartbeam
