// The closed loop of GENERATED_HEADERS.md ("The closed loop"), for the native executable, the bindings and the
// tests. At step k (t = k Ts), with the rig's effects of rig.hpp (all off by default):
//     y_k = C x_k + D w_{k-1}                  (the plant's output; w_{k-1} = [u_applied_{k-1}, F_{k-1}])
//     c_k = controller.step(adc(y_k[0]))
//     u_applied_k = dac(c_{k-N})               (N samples of computation delay; 0 V for k < N)
//     x_{k+1} = Ad x_k + Bd [u_applied_k, F_k],  F_k = disturbance(k)
// and recorded per step: k (t_k = k Ts, time_s()), tip y_k[1], sensor y_k[0] (before the ADC), u_applied_k,
// the controller's fault
// code after the step.
//
// The runner writes into caller-provided buffers (run_into) or hands each sample to a callback (run); it never
// allocates, throws or does I/O itself, so the control path stays clean whatever the caller does with the
// samples between two calls (the executable writes its CSV between blocks of samples, not inside the loop).
#pragma once

#include <cassert>
#include <cstdint>
#include <type_traits>

#include "smartbeam/plant.hpp"
#include "smartbeam/rig.hpp"
#include "smartbeam/types.hpp"

namespace smartbeam {

// Disturbances: a callable Scalar(StepIndex k) -> tip force F_k [N].
template <class Scalar>
struct NoForce {
  Scalar operator()(StepIndex) const noexcept { return Scalar(0); }
};

// F_k = forces[k] for k < n, 0 after (caller's array, not copied).
template <class Scalar>
class ArrayForce {
 public:
  ArrayForce(const Scalar* forces, StepIndex n) noexcept : f_(forces), n_(forces ? n : 0) {}
  Scalar operator()(StepIndex k) const noexcept { return (k >= 0 && k < n_) ? f_[k] : Scalar(0); }

 private:
  const Scalar* f_;
  StepIndex n_;
};

// One recorded step.
template <class Scalar>
struct LoopSample {
  StepIndex k;       // t_k = k Ts: the time stamp is made from k where it is stored (run_into, the host), not
                     // in step(): on a float-only FPU a double product per step would be soft-double work
  Scalar tip_m;     // y_k[1]
  Scalar sensor_v;  // y_k[0]
  Scalar u_v;       // applied voltage u_applied_k (saturated by the controller, delayed, through the DAC)
  std::uint8_t fault;
};

// Caller-provided output buffers of at least n entries each; any pointer may be null to skip that column.
template <class Scalar>
struct LoopBuffers {
  double* t_s = nullptr;
  Scalar* tip_m = nullptr;
  Scalar* sensor_v = nullptr;
  Scalar* u_v = nullptr;
  std::uint8_t* fault = nullptr;
};

// The loop over references to a plant, a controller and a disturbance owned by the caller. It keeps the loop's
// step index, so a long run can be done in blocks (run_into a fixed buffer, drain it, continue).
template <class Plant, class Ctrl, class Disturbance>
class ClosedLoop {
 public:
  using Scalar = typename Plant::scalar_type;
  static_assert(std::is_same<Scalar, typename Ctrl::scalar_type>::value,
                "the plant and the controller must use the same Scalar");

  // effects: validated by the caller (LoopEffects::error() == nullptr, after with_defaults()); an invalid value
  // fails the assert in a debug build and is clamped or turned off by DelayLine and Converter in a release
  // build, never undefined.
  ClosedLoop(Plant& plant, Ctrl& ctrl, Disturbance& disturbance, double ts_s,
             const LoopEffects& effects = LoopEffects()) noexcept
      : plant_(plant),
        ctrl_(ctrl),
        dist_(disturbance),
        ts_s_(ts_s),
        adc_(effects.adc_bits, effects.adc_range_v),
        dac_(effects.dac_bits, effects.dac_range_v),
        delay_(effects.delay_samples) {
    assert(effects.error() == nullptr && "LoopEffects not validated: with_defaults(), then error() == nullptr");
  }

  // One step in the contract's order; returns the recorded sample.
  SMARTBEAM_HOT LoopSample<Scalar> step() noexcept {
    const PlantOutput<Scalar> y = plant_.output();  // y_k = C x_k + D w_{k-1}
    const Scalar c = ctrl_.step(adc_(y.sensor_v));  // c_k from the converted sensor sample
    const Scalar u = dac_(delay_.push(c));          // u_applied_k = dac(c_{k-N})
    const Scalar f = dist_(k_);                     // F_k
    plant_.advance(u, f);                           // x_{k+1} = Ad x_k + Bd [u_applied_k, F_k]; w_k held
    const LoopSample<Scalar> s{k_, y.tip_m, y.sensor_v, u, static_cast<std::uint8_t>(ctrl_.fault_code())};
    ++k_;
    return s;
  }

  // n steps, each sample to sink(const LoopSample<Scalar>&). The sink runs inside the loop: keep it free of
  // I/O and allocation on a target (the tests and the executable use plain stores).
  // (step() is flattened, the runners are not: flattening the loop around it as well, the white-noise force's
  // rare libm calls included, made GCC 12's loop slower: 77 instead of 62 ns per LQG-x step in double,
  // 50 instead of 38 ns in float, in tools/bench_firmware.py.)
  template <class Sink>
  void run(StepIndex n, Sink&& sink) noexcept {
    for (StepIndex i = 0; i < n; ++i) sink(step());
  }

  // n steps into buffers[0 .. n-1].
  void run_into(StepIndex n, const LoopBuffers<Scalar>& b) noexcept {
    for (StepIndex i = 0; i < n; ++i) {
      const LoopSample<Scalar> s = step();
      if (b.t_s) b.t_s[i] = time_s(s.k);
      if (b.tip_m) b.tip_m[i] = s.tip_m;
      if (b.sensor_v) b.sensor_v[i] = s.sensor_v;
      if (b.u_v) b.u_v[i] = s.u_v;
      if (b.fault) b.fault[i] = s.fault;
    }
  }

  StepIndex k() const noexcept { return k_; }
  double ts_s() const noexcept { return ts_s_; }
  // t_k = k Ts [s], in double whatever Scalar is (a float time axis loses the sample period).
  double time_s(StepIndex k) const noexcept { return static_cast<double>(k) * ts_s_; }

 private:
  Plant& plant_;
  Ctrl& ctrl_;
  Disturbance& dist_;
  double ts_s_;
  Converter<Scalar> adc_, dac_;
  DelayLine<Scalar> delay_;
  StepIndex k_ = 0;
};

template <class Plant, class Ctrl, class Disturbance>
ClosedLoop<Plant, Ctrl, Disturbance> make_loop(Plant& plant, Ctrl& ctrl, Disturbance& dist, double ts_s,
                                               const LoopEffects& effects = LoopEffects()) noexcept {
  return ClosedLoop<Plant, Ctrl, Disturbance>(plant, ctrl, dist, ts_s, effects);
}

}  // namespace smartbeam
