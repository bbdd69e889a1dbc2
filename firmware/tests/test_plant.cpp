// Plant and loop tests: block-diagonal plant against the dense one (double and float), the closed loop against
// the independent Python transcription in make_fixtures.py (initial field and white noise), the runner's
// buffer, callback and block-wise forms giving the same samples, the interleaved state order.
#include <algorithm>
#include <cmath>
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
}

// The closed loop against make_fixtures.py's transcription of the contract's loop.
template <class Scalar>
void loop_reference(bool noise, double rel_tol) {
  const PlantSpec s = fixture::Plant::spec();
  BlockPlantFor<fixture::Plant, Scalar> plant(s);
  auto ctrl = make_controller<fixture::Lqg, Scalar>();
  const double* ref_tip = noise ? sb_fixture_reference_noise_tip : sb_fixture_reference_initial_tip;
  const double* ref_sensor = noise ? sb_fixture_reference_noise_sensor : sb_fixture_reference_initial_sensor;
  const double* ref_u = noise ? sb_fixture_reference_noise_u : sb_fixture_reference_initial_u;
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
  } else {
    plant.reset(sb_fixture_plant_x0_initial);
    NoForce<Scalar> f;
    make_loop(plant, ctrl, f, s.ts_s).run_into(n, b);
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

}  // namespace

int main() {
  block_vs_dense<double>(1e-12);
  block_vs_dense<float>(2e-4);
  loop_reference<double>(false, 1e-12);
  loop_reference<double>(true, 1e-12);
  loop_reference<float>(false, 1e-4);
  loop_reference<float>(true, 1e-4);
  runner_forms();
  return smartbeam_test::report("test_plant");
}
