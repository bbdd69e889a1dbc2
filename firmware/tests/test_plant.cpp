// Plant and loop tests: block-diagonal plant against the dense one (double and float), the feedthrough on the
// held input, the closed loop against the independent Python transcription in make_fixtures.py (initial field,
// white noise, and with the rig's delay, ADC and DAC), the converter and the delay line alone, the runner's
// buffer, callback and block-wise forms giving the same samples, the interleaved state order.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "check.hpp"
#include "fixtures.hpp"
#include "smartbeam_fixture_reference.h"

using namespace smartbeam;

namespace {

template <class Scalar>
void block_vs_dense(double rel_tol) {
  const PlantSpec s = fixture::Plant::spec();
  BlockPlantFor<fixture::Plant, Scalar> block(s);
  DensePlantFor<fixture::Plant, Scalar> dense(s);
  static_assert(decltype(block)::nx == 6 && decltype(block)::padded_modes >= 3, "fixture plant sizes");
  block.reset(sb_fixture_plant_x0_initial);
  dense.reset(sb_fixture_plant_x0_initial);
  CHECK(block.state() == dense.state());
  CHECK_NEAR(block.output().tip_m, SB_FIXTURE_PLANT_INITIAL_TIP_M, 1e-7 * SB_FIXTURE_PLANT_INITIAL_TIP_M);
  WhiteNoiseForce<Scalar> noise(3, 0.5, 3);
  double max_tip = 0, max_sensor = 0, err_tip = 0, err_sensor = 0, err_x = 0, max_x = 0;
  for (StepIndex k = 0; k < 5000; ++k) {
    const Scalar u = static_cast<Scalar>(0.8 * std::sin(0.01 * static_cast<double>(k)));
    const Scalar f = noise(k);
    const auto yb = block.step(u, f);
    const auto yd = dense.step(u, f);
    max_tip = std::max(max_tip, std::abs(static_cast<double>(yd.tip_m)));
    max_sensor = std::max(max_sensor, std::abs(static_cast<double>(yd.sensor_v)));
    err_tip = std::max(err_tip, std::abs(static_cast<double>(yb.tip_m - yd.tip_m)));
    err_sensor = std::max(err_sensor, std::abs(static_cast<double>(yb.sensor_v - yd.sensor_v)));
    max_x = std::max(max_x, static_cast<double>(dense.state().cwiseAbs().maxCoeff()));
    err_x = std::max(err_x, static_cast<double>((block.state() - dense.state()).cwiseAbs().maxCoeff()));
  }
  CHECK(max_tip > 0 && max_sensor > 0);
  CHECK(err_tip <= rel_tol * max_tip);
  CHECK(err_sensor <= rel_tol * max_sensor);
  CHECK(err_x <= rel_tol * max_x);
  // Interleaved order [eta_1, eta_1', eta_2, ...] and reset().
  block.reset(sb_fixture_plant_x0_initial);
  for (int j = 0; j < 6; ++j) CHECK(block.state()(j) == static_cast<Scalar>(sb_fixture_plant_x0_initial[j]));
  block.reset();
  CHECK(block.state().isZero(0));
  // One step from eta_1 = 1 gives the first column of mode 1's block, and nothing elsewhere.
  const double e1[6] = {1, 0, 0, 0, 0, 0};
  block.reset(e1);
  block.advance(Scalar(0), Scalar(0));
  CHECK(block.state()(0) == static_cast<Scalar>(sb_fixture_plant_Ad[0]));
  CHECK(block.state()(1) == static_cast<Scalar>(sb_fixture_plant_Ad[2]));
  CHECK(block.state().tail(4).isZero(0));
  // The inputs: columns (u, F) of each block.
  block.reset();
  block.advance(Scalar(0), Scalar(1));
  CHECK(block.state()(2) == static_cast<Scalar>(sb_fixture_plant_Bd[4 + 1]));
  CHECK(block.state()(3) == static_cast<Scalar>(sb_fixture_plant_Bd[4 + 3]));
  // The feedthrough acts on the input held over the previous interval: from rest, y_0 = 0 whatever u_0; after
  // advance(u, F) the output is C x_1 + D [u, F]; reset(x0, u, F) holds [u, F] for the first output.
  block.reset();
  dense.reset();
  CHECK(block.output().sensor_v == Scalar(0) && dense.output().tip_m == Scalar(0));
  const Scalar uh = Scalar(0.75), fh = Scalar(-0.5);
  block.advance(uh, fh);
  dense.advance(uh, fh);
  CHECK(block.held_u() == uh && block.held_f() == fh && dense.held_u() == uh && dense.held_f() == fh);
  const Scalar d_s = static_cast<Scalar>(sb_fixture_plant_D[0]) * uh + static_cast<Scalar>(sb_fixture_plant_D[1]) * fh;
  const Scalar d_t = static_cast<Scalar>(sb_fixture_plant_D[2]) * uh + static_cast<Scalar>(sb_fixture_plant_D[3]) * fh;
  CHECK(d_s != Scalar(0) && d_t != Scalar(0));
  Scalar cx_s = 0, cx_t = 0;
  for (int j = 0; j < 6; ++j) {
    cx_s += static_cast<Scalar>(sb_fixture_plant_C[j]) * block.state()(j);
    cx_t += static_cast<Scalar>(sb_fixture_plant_C[6 + j]) * block.state()(j);
  }
  CHECK_NEAR(block.output().sensor_v, cx_s + d_s, rel_tol * (std::abs(cx_s) + std::abs(d_s)));
  CHECK_NEAR(block.output().tip_m, cx_t + d_t, rel_tol * (std::abs(cx_t) + std::abs(d_t)));
  CHECK_NEAR(dense.output().sensor_v, cx_s + d_s, rel_tol * (std::abs(cx_s) + std::abs(d_s)));
  block.reset(sb_fixture_plant_x0_initial, Scalar(0), static_cast<Scalar>(SB_FIXTURE_PLANT_INITIAL_FORCE_N));
  const Scalar tip_held = static_cast<Scalar>(SB_FIXTURE_PLANT_INITIAL_TIP_M) +
                          static_cast<Scalar>(sb_fixture_plant_D[3]) * static_cast<Scalar>(SB_FIXTURE_PLANT_INITIAL_FORCE_N);
  CHECK_NEAR(block.output().tip_m, tip_held, 1e-6 * std::abs(tip_held));
  CHECK(block.held_u() == Scalar(0) && block.held_f() == static_cast<Scalar>(SB_FIXTURE_PLANT_INITIAL_FORCE_N));
  block.reset();
  CHECK(block.held_u() == Scalar(0) && block.held_f() == Scalar(0) && block.output().tip_m == Scalar(0));
}

// The closed loop against make_fixtures.py's transcription of the contract's loop.
enum class Run { initial, noise, effects };

template <class Scalar>
void loop_reference(Run run, double rel_tol) {
  const PlantSpec s = fixture::Plant::spec();
  BlockPlantFor<fixture::Plant, Scalar> plant(s);
  auto ctrl = make_controller<fixture::Lqg, Scalar>();
  const bool noise = run == Run::noise;
  const double* ref_tip = run == Run::noise     ? sb_fixture_reference_noise_tip
                          : run == Run::initial ? sb_fixture_reference_initial_tip
                                                : sb_fixture_reference_effects_tip;
  const double* ref_sensor = run == Run::noise     ? sb_fixture_reference_noise_sensor
                             : run == Run::initial ? sb_fixture_reference_initial_sensor
                                                   : sb_fixture_reference_effects_sensor;
  const double* ref_u = run == Run::noise     ? sb_fixture_reference_noise_u
                        : run == Run::initial ? sb_fixture_reference_initial_u
                                              : sb_fixture_reference_effects_u;
  const int n = SB_FIXTURE_REFERENCE_N_LOOP;
  std::vector<double> t(n);
  std::vector<Scalar> tip(n), sensor(n), u(n);
  std::vector<std::uint8_t> fault(n);
  LoopBuffers<Scalar> b;
  b.t_s = t.data();
  b.tip_m = tip.data();
  b.sensor_v = sensor.data();
  b.u_v = u.data();
  b.fault = fault.data();
  if (noise) {
    plant.reset();
    WhiteNoiseForce<Scalar> f(SB_FIXTURE_REFERENCE_NOISE_SEED, s.noise_std_n, s.noise_hold_steps);
    make_loop(plant, ctrl, f, s.ts_s).run_into(n, b);
  } else if (run == Run::initial) {
    plant.reset(sb_fixture_plant_x0_initial, Scalar(0), static_cast<Scalar>(s.initial_force_n));
    NoForce<Scalar> f;
    make_loop(plant, ctrl, f, s.ts_s).run_into(n, b);
  } else {  // the initial field released into the noise, with the rig's delay and converters
    plant.reset(sb_fixture_plant_x0_initial, Scalar(0), static_cast<Scalar>(s.initial_force_n));
    WhiteNoiseForce<Scalar> f(SB_FIXTURE_REFERENCE_NOISE_SEED, s.noise_std_n, s.noise_hold_steps);
    LoopEffects fx;
    fx.delay_samples = SB_FIXTURE_REFERENCE_EFFECTS_DELAY;
    fx.adc_bits = SB_FIXTURE_REFERENCE_EFFECTS_ADC_BITS;
    fx.adc_range_v = SB_FIXTURE_REFERENCE_EFFECTS_ADC_RANGE;
    fx.dac_bits = SB_FIXTURE_REFERENCE_EFFECTS_DAC_BITS;
    fx.dac_range_v = 0.0;  // the default: the controller's U_MAX, which is the reference's DAC range
    fx = fx.with_defaults(static_cast<double>(ctrl.u_max_v()), static_cast<double>(ctrl.y_max_v()));
    CHECK(fx.error() == nullptr && fx.dac_range_v == SB_FIXTURE_REFERENCE_EFFECTS_DAC_RANGE);
    make_loop(plant, ctrl, f, s.ts_s, fx).run_into(n, b);
  }
  double st = 0, ss = 0, su = 0;
  for (int k = 0; k < n; ++k) {
    st = std::max(st, std::abs(ref_tip[k]));
    ss = std::max(ss, std::abs(ref_sensor[k]));
    su = std::max(su, std::abs(ref_u[k]));
  }
  int bad = 0, saturated = 0;
  for (int k = 0; k < n; ++k) {
    bad += !(std::abs(tip[k] - ref_tip[k]) <= rel_tol * st);
    bad += !(std::abs(sensor[k] - ref_sensor[k]) <= rel_tol * ss);
    bad += !(std::abs(u[k] - ref_u[k]) <= rel_tol * su);
    bad += fault[k] != 0;
    bad += t[k] != static_cast<double>(k) * s.ts_s;
    saturated += std::abs(u[k]) == ctrl.u_max_v();
  }
  CHECK(bad == 0);
  if (!noise) CHECK(saturated > 0);  // the reference run exercises the clamp
  CHECK(ctrl.steps() == n);
  if (run == Run::effects) {
    // The delay: 0 V for the first N steps; the DAC: every applied voltage a whole number of its steps.
    const double q = SB_FIXTURE_REFERENCE_EFFECTS_DAC_RANGE / std::ldexp(1.0, SB_FIXTURE_REFERENCE_EFFECTS_DAC_BITS - 1);
    for (int k = 0; k < SB_FIXTURE_REFERENCE_EFFECTS_DELAY; ++k) CHECK(u[k] == Scalar(0));
    int off_grid = 0;
    for (int k = 0; k < n; ++k) off_grid += static_cast<double>(u[k]) / q != std::round(static_cast<double>(u[k]) / q);
    CHECK(off_grid == 0);
  }
}

// The converter against make_fixtures.py's (ties, rails, beyond), NaN and inf, and in float; the delay line.
void rig_parts() {
  const Converter<double> adc(SB_FIXTURE_REFERENCE_EFFECTS_ADC_BITS, SB_FIXTURE_REFERENCE_EFFECTS_ADC_RANGE);
  const Converter<float> adc_f(SB_FIXTURE_REFERENCE_EFFECTS_ADC_BITS, SB_FIXTURE_REFERENCE_EFFECTS_ADC_RANGE);
  CHECK(adc.on() && adc.lsb() == SB_FIXTURE_REFERENCE_EFFECTS_ADC_RANGE / 512.0);
  int bad = 0, bad_f = 0;
  for (int i = 0; i < SB_FIXTURE_REFERENCE_N_CONV; ++i) {
    bad += adc(sb_fixture_reference_conv_x[i]) != sb_fixture_reference_conv_y[i];
    // float: the same codes (value / step), away from the ties: the float step is float(0.1 / 512), not the
    // double one, so an exact tie in double is a hair off one in float, and either code is right there
    const double r = sb_fixture_reference_conv_x[i] / adc.lsb();
    const float xf = static_cast<float>(sb_fixture_reference_conv_x[i]);
    if (std::abs(std::abs(r - std::floor(r)) - 0.5) > 1e-4)
      bad_f += std::round(static_cast<double>(adc_f(xf)) / static_cast<double>(adc_f.lsb())) !=
               std::round(sb_fixture_reference_conv_y[i] / adc.lsb());
  }
  CHECK(bad == 0 && bad_f == 0);
  const double q = adc.lsb(), top = 511 * q;
  CHECK(adc(0.5 * q) == q && adc(-0.5 * q) == -q && adc(0.4999 * q) == 0.0);  // half away from zero
  CHECK(adc(2.5 * q) == 3 * q && adc(-2.5 * q) == -3 * q);                     // not to even
  CHECK(adc(1.0) == top && adc(-1.0) == -512 * q && adc(0.1) == top);           // saturating, two's complement
  CHECK(adc(std::numeric_limits<double>::infinity()) == top);
  CHECK(adc(-std::numeric_limits<double>::infinity()) == -512 * q);
  CHECK(std::isnan(adc(std::numeric_limits<double>::quiet_NaN())));
  const Converter<double> off;
  CHECK(!off.on() && off(0.123456789) == 0.123456789);
  const Converter<double> bad_bits(1, 1.0), bad_range(12, -1.0), big(25, 1.0);
  CHECK(!bad_bits.on() && !bad_range.on() && !big.on());
  // The delay line: c_{k-N}, zeros first; N = 0 passes through; beyond the capacity it is clamped.
  for (int n : {0, 1, 3, kMaxDelaySamples}) {
    DelayLine<double> d(n);
    CHECK(d.samples() == n);
    int wrong = 0;
    for (int k = 0; k < 50; ++k) wrong += d.push(k + 1.0) != (k < n ? 0.0 : k - n + 1.0);
    CHECK(wrong == 0);
    d.reset();
    CHECK(n == 0 || d.push(7.0) == 0.0);
  }
  CHECK(DelayLine<double>(kMaxDelaySamples + 5).samples() == kMaxDelaySamples && DelayLine<double>(-2).samples() == 0);
  // The options' validation, one message per problem.
  LoopEffects e;
  CHECK(e.error() == nullptr);
  e.delay_samples = kMaxDelaySamples + 1;
  CHECK(e.error() != nullptr && std::strstr(e.error(), "the delay") != nullptr);
  e.delay_samples = kMaxDelaySamples;
  CHECK(e.error() == nullptr);
  e.adc_bits = 1;
  CHECK(e.error() != nullptr && std::strstr(e.error(), "ADC bits") != nullptr);
  e.adc_bits = 12;
  CHECK(e.error() != nullptr && std::strstr(e.error(), "ADC range") != nullptr);  // no range, no default
  e = e.with_defaults(300.0, 20.0);
  CHECK(e.error() == nullptr && e.adc_range_v == 20.0 && e.dac_range_v == 0.0);    // the DAC is off: untouched
  e.dac_bits = 30;
  CHECK(e.error() != nullptr && std::strstr(e.error(), "DAC bits") != nullptr);
  e.dac_bits = 16;
  e = e.with_defaults(300.0, 20.0);
  CHECK(e.error() == nullptr && e.dac_range_v == 300.0);
  e.dac_range_v = std::numeric_limits<double>::infinity();
  CHECK(e.error() != nullptr && std::strstr(e.error(), "DAC range") != nullptr);
}

// run (callback), run_into (buffers) and run_into in blocks give the same samples.
void runner_forms() {
  const PlantSpec s = fixture::Plant::spec();
  const int n = 1000;
  auto make = [&](BlockPlantFor<fixture::Plant, double>& p) { p.reset(sb_fixture_plant_x0_initial); };
  BlockPlantFor<fixture::Plant, double> p1(s), p2(s), p3(s);
  make(p1);
  make(p2);
  make(p3);
  auto c1 = make_controller<fixture::Lqg, double>();
  auto c2 = c1, c3 = c1;
  WhiteNoiseForce<double> f1(11, 0.5, 3), f2 = f1, f3 = f1;
  std::vector<double> u1(n), u2(n), u3(n), tip1(n), tip3(n);
  auto l1 = make_loop(p1, c1, f1, s.ts_s);
  l1.run(n, [&](const LoopSample<double>& x) {
    u1[static_cast<size_t>(x.k)] = x.u_v;
    tip1[static_cast<size_t>(x.k)] = x.tip_m;
  });
  LoopBuffers<double> b2;
  b2.u_v = u2.data();
  make_loop(p2, c2, f2, s.ts_s).run_into(n, b2);
  auto l3 = make_loop(p3, c3, f3, s.ts_s);
  for (int start = 0; start < n; start += 128) {
    LoopBuffers<double> b3;
    b3.u_v = u3.data() + start;
    b3.tip_m = tip3.data() + start;
    l3.run_into(std::min(128, n - start), b3);
  }
  CHECK(l3.k() == n && l1.k() == n);
  CHECK(u1 == u2);
  CHECK(u1 == u3);
  CHECK(tip1 == tip3);
  // ArrayForce: the noise written to an array drives the same loop.
  std::vector<double> forces(n);
  WhiteNoiseForce<double> f4(11, 0.5, 3);
  for (int k = 0; k < n; ++k) forces[static_cast<size_t>(k)] = f4(k);
  BlockPlantFor<fixture::Plant, double> p5(s);
  make(p5);
  auto c5 = make_controller<fixture::Lqg, double>();
  ArrayForce<double> f5(forces.data(), n);
  std::vector<double> u5(n);
  LoopBuffers<double> b5;
  b5.u_v = u5.data();
  make_loop(p5, c5, f5, s.ts_s).run_into(n, b5);
  CHECK(u5 == u1);
  CHECK(f5(n) == 0.0 && f5(-1) == 0.0);
}

// The plant's spec checks run in every build type (not an assert): a spec of another number of modes (here the
// 3-mode fixture on a 4-mode and a 1-mode plant, which would read past its arrays or leave modes unset), or with a
// non-finite number, gives a plant that refuses it (spec_error) and stays at rest, without reading the arrays.
void plant_spec_checks() {
  const PlantSpec s = fixture::Plant::spec();
  CHECK(plant_spec_problem(s, 3) == nullptr);
  BlockPlant<double, 4> wide(s);
  BlockPlant<float, 1> narrow(s);
  DensePlant<double, 4> dense(s);
  CHECK(wide.spec_error() != nullptr && narrow.spec_error() != nullptr && dense.spec_error() != nullptr);
  wide.reset(sb_fixture_plant_x0_initial, 1.0, 1.0);
  dense.reset(sb_fixture_plant_x0_initial, 1.0, 1.0);
  for (int k = 0; k < 10; ++k) {
    CHECK(wide.step(1.0, 1.0).sensor_v == 0.0 && dense.step(1.0, 1.0).tip_m == 0.0);
    CHECK(narrow.step(1.0f, 1.0f).tip_m == 0.0f);
  }
  CHECK(wide.state().isZero(0) && dense.state().isZero(0));
  PlantSpec bad = s;
  double ad[12];
  for (int i = 0; i < 12; ++i) ad[i] = s.Ad[i];
  ad[5] = std::numeric_limits<double>::quiet_NaN();
  bad.Ad = ad;
  using Plant3 = BlockPlant<double, 3>;
  CHECK(plant_spec_problem(bad, 3) != nullptr && Plant3(bad).spec_error() != nullptr);
  bad = s;
  bad.ts_s = 2.0 / bad.rate_hz;
  CHECK(plant_spec_problem(bad, 3) != nullptr);
}

}  // namespace

int main() {
  block_vs_dense<double>(1e-12);
  block_vs_dense<float>(2e-4);
  loop_reference<double>(Run::initial, 1e-12);
  loop_reference<double>(Run::noise, 1e-12);
  loop_reference<double>(Run::effects, 1e-12);
  loop_reference<float>(Run::initial, 1e-4);
  loop_reference<float>(Run::noise, 1e-4);
  rig_parts();
  runner_forms();
  plant_spec_checks();
  return smartbeam_test::report("test_plant");
}
