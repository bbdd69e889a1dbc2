// Checks of the built-in generated headers (built only when firmware/generated/ has them): the headers agree
// with each other and with the contract (rates, the initial field's tip and its held force through D), every controller builds in
// float and double, the nominal scenarios run without a fault, and the block plant matches the dense one on the
// real truth plant inside each closed loop.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include "check.hpp"
#include "smartbeam/builtin.hpp"

using namespace smartbeam;
using namespace smartbeam::builtin;

namespace {

void plant_header() {
  const PlantSpec p = PlantData::spec();
  CHECK(p.nx == 2 * p.n_modes);
  CHECK(p.rate_hz > 0 && std::abs(p.ts_s * p.rate_hz - 1.0) < 1e-12);
  CHECK(std::isfinite(p.initial_force_n) && p.initial_force_n * p.initial_tip_m > 0);  // it pushed the tip there
  CHECK(p.noise_std_n >= 0 && p.noise_hold_steps >= 1);
  // The initial field's tip is that of its first sample: C x0 on the retained modes plus the truncated modes'
  // static part D_{tip,F} F0 of the holding force, which the first sample still sees.
  double cx0 = 0;
  for (int j = 0; j < p.nx; ++j) cx0 += p.C[p.nx + j] * p.x0_initial[j];
  CHECK_NEAR(cx0 + p.D[3] * p.initial_force_n, p.initial_tip_m, 1e-12 * std::abs(p.initial_tip_m));
  // the static correction is there (tip per force; the rig's anti-alias filter makes the sensor strictly proper,
  // so its actuator feedthrough D[0] may be 0)
  CHECK(p.D[3] != 0.0);
  BlockPlantFor<PlantData, double> block(p);
  block.reset(sb_plant_x0_initial);  // no held force: the retained modes only
  CHECK_NEAR(block.output().tip_m, cx0, 1e-12 * std::abs(cx0));
  block.reset(sb_plant_x0_initial, 0.0, p.initial_force_n);
  CHECK_NEAR(block.output().tip_m, p.initial_tip_m, 1e-12 * std::abs(p.initial_tip_m));
  DensePlantFor<PlantData, double> dense(p);
  dense.reset(sb_plant_x0_initial, 0.0, p.initial_force_n);
  CHECK_NEAR(dense.output().tip_m, p.initial_tip_m, 1e-12 * std::abs(p.initial_tip_m));
  // absolute 1e-12 V floor: with the rig's DC block the held field's first sensor sample is 0 V (a rounding residue)
  CHECK_NEAR(dense.output().sensor_v, block.output().sensor_v, 1e-12 * std::max(1.0, std::abs(block.output().sensor_v)));
  for (int i = 0; i < p.n_modes; ++i) CHECK(p.freq_hz[i] > 0 && p.zeta[i] >= 0);
  std::printf("plant: %d modes at %g Hz, initial tip %g m, noise std %g N held %d steps\n", p.n_modes, p.rate_hz,
              p.initial_tip_m, p.noise_std_n, p.noise_hold_steps);
}

template <class Tag>
void controller_header(const char* label) {
  const ControllerSpec s = Tag::spec();
  const PlantSpec p = PlantData::spec();
  CHECK(std::abs(s.rate_hz - p.rate_hz) <= 1e-12 * p.rate_hz);  // one rate for the loop
  CHECK(std::abs(s.ts_s - p.ts_s) <= 1e-12 * p.ts_s);
  CHECK(s.u_max_v > 0 && s.y_max_v > 0);
  CHECK(s.law == 0 ? s.amplitude_v == 0 : s.amplitude_v > 0);
  CHECK(s.on_start_step >= 0 && (s.on_stop_step == -1 || s.on_stop_step > s.on_start_step));
  CHECK(std::strlen(s.input_hash) > 7 && std::strncmp(s.input_hash, "sha256:", 7) == 0);
  // The header's float arrays of the folded form are the firmware's own double folding rounded to float, bit
  // for bit: the float controller a target builds from them equals the one built from the double arrays.
  const Controller<float, Tag::NZ> from_double(s);
  const auto from_float = make_controller<Tag, float>();
  CHECK(from_double.PF() == from_float.PF() && from_double.PGS() == from_float.PGS());
  CHECK(from_double.HF() == from_float.HF() && from_double.HGJ() == from_float.HGJ());
  CHECK(from_double.Q() == from_float.Q() && from_double.Z0() == from_float.Z0());
  CHECK(from_float.u_max_v() == static_cast<float>(s.u_max_v) && from_float.y_max_v() == static_cast<float>(s.y_max_v));
  CHECK(from_float.amplitude_v() == static_cast<float>(s.amplitude_v) && from_float.law() == from_double.law());
  std::printf("%s: NZ %d, law %d, U_MAX %g V, Y_MAX %g V, window [%lld, %lld)\n", label, s.nz, s.law, s.u_max_v,
              s.y_max_v, static_cast<long long>(s.on_start_step), static_cast<long long>(s.on_stop_step));
}

// The nominal scenario, block plant and dense plant side by side in double, and the float loop beside them.
template <class Tag>
void scenario_runs(Name n, Scenario sc) {
  const PlantSpec p = PlantData::spec();
  const long steps = static_cast<long>(std::lround(0.5 * p.rate_hz));  // 0.5 s
  auto c_block = ControllerOf<Tag, double>::make();
  auto c_dense = ControllerOf<Tag, double>::make();
  BlockPlantFor<PlantData, double> block(p);
  DensePlantFor<PlantData, double> dense(p);
  const bool initial = sc == Scenario::initial;
  if (initial) {
    block.reset(sb_plant_x0_initial, 0.0, p.initial_force_n);
    dense.reset(sb_plant_x0_initial, 0.0, p.initial_force_n);
  }
  WhiteNoiseForce<double> f1(1, initial ? 0.0 : p.noise_std_n, p.noise_hold_steps);
  WhiteNoiseForce<double> f2 = f1;
  auto l1 = make_loop(block, c_block, f1, p.ts_s);
  auto l2 = make_loop(dense, c_dense, f2, p.ts_s);
  double max_tip = 0, err = 0, max_u = 0, err_u = 0;
  int faults = 0;
  long first_fault = -1;
  std::uint8_t fault_code = 0;
  std::vector<double> tip_d(static_cast<size_t>(steps));
  for (long k = 0; k < steps; ++k) {
    const auto a = l1.step();
    const auto b = l2.step();
    max_tip = std::max(max_tip, std::abs(b.tip_m));
    err = std::max(err, std::abs(a.tip_m - b.tip_m));
    max_u = std::max(max_u, std::abs(b.u_v));
    err_u = std::max(err_u, std::abs(a.u_v - b.u_v));
    faults += a.fault != 0;
    if (a.fault != 0 && first_fault < 0) {
      first_fault = k;
      fault_code = a.fault;
    }
    tip_d[static_cast<size_t>(k)] = a.tip_m;
  }
  CHECK(std::isfinite(max_tip) && max_tip > 0);
  CHECK(faults == 0 && first_fault == -1 && fault_code == 0);
  // A sign law can flip on a last-bit difference; the linear loops must agree to rounding.
  if (Tag::LAW == 0) {
    CHECK(err <= 1e-9 * max_tip);
    CHECK(err_u <= 1e-9 * (max_u + 1e-30));
  }
  // The same scenario through with_scenario_loop (the executable's and the bindings' path) in float.
  auto cf = ControllerOf<Tag, float>::make();
  ScenarioConfig<float> cfg;
  cfg.scenario = sc;
  std::vector<float> tip_f(static_cast<size_t>(steps));
  LoopBuffers<float> buf;
  buf.tip_m = tip_f.data();
  with_scenario_loop(cf, cfg, [&](auto& loop) { loop.run_into(steps, buf); });
  double err_f = 0;
  for (long k = 0; k < steps; ++k)
    err_f = std::max(err_f, std::abs(static_cast<double>(tip_f[static_cast<size_t>(k)]) - tip_d[static_cast<size_t>(k)]));
  std::printf("%s %s: max |tip| %.3g m, max |u| %.3g V, block-dense %.2g, float-double %.2g (rel. to max tip)\n",
              name_label(n), scenario_label(sc), max_tip, max_u, err / max_tip, err_f / max_tip);
  if (Tag::LAW == 0) CHECK(err_f <= 1e-2 * max_tip);  // loose: float's conditioning is the Python tests' job
  CHECK(cf.fault() == Fault::none);
}

// The saturation watchdog on the built-in case: a constant 1 N tip force (more than the actuator can hold
// against; the LQG's static demand exceeds U_MAX) from rest keeps every loop but CAVF (A < U_MAX) clipped; fault
// 4 comes exactly at the SAT_WATCHDOG_STEPS-th clipped step in a row, 0 V from then on, in double and float.
template <class Tag, class Scalar>
void watchdog_run(Name n) {
  const PlantSpec p = PlantData::spec();
  const long steps = 3000;
  std::vector<Scalar> force(static_cast<size_t>(steps), Scalar(1));
  auto c = ControllerOf<Tag, Scalar>::make();
  ScenarioConfig<Scalar> cfg;
  cfg.scenario = Scenario::white_noise;  // from rest; the forces replace the noise
  cfg.forces = force.data();
  cfg.n_forces = steps;
  std::vector<Scalar> u(static_cast<size_t>(steps));
  std::vector<std::uint8_t> fault(static_cast<size_t>(steps));
  LoopBuffers<Scalar> buf;
  buf.u_v = u.data();
  buf.fault = fault.data();
  with_scenario_loop(c, cfg, [&](auto& loop) { loop.run_into(steps, buf); });
  long first = -1;
  for (long k = 0; k < steps && first < 0; ++k)
    if (fault[static_cast<size_t>(k)] != 0) first = k;
  const long dog = static_cast<long>(c.sat_watchdog_steps());
  if (!CHECK(first >= dog - 1 && fault[static_cast<size_t>(first)] == 4)) {
    std::fprintf(stderr, "  %s: first fault at step %ld (watchdog %ld)\n", name_label(n), first, dog);
    return;
  }
  // The watchdog is a leaky count (+1 per clipped step, -leak per other step, never below 0): replayed over the
  // record, it stands at dog - 1 before the step that trips it and never reached dog earlier.
  const long leak = static_cast<long>(c.sat_watchdog_leak());
  long count = 0, peak = 0;
  for (long k = 0; k < first; ++k) {
    if (std::abs(u[static_cast<size_t>(k)]) == c.u_max_v()) ++count;
    else count = count > leak ? count - leak : 0;
    peak = std::max(peak, count);
  }
  CHECK(count == dog - 1);
  CHECK(peak < dog);
  bool zero_after = true;
  for (long k = first; k < steps; ++k) zero_after = zero_after && u[static_cast<size_t>(k)] == Scalar(0) && fault[static_cast<size_t>(k)] == 4;
  CHECK(zero_after && c.fault() == Fault::saturated);
  (void)p;
}

}  // namespace

int main() {
  watchdog_run<LqgXWhiteNoise, double>(Name::lqg_x);
  watchdog_run<LqgXWhiteNoise, float>(Name::lqg_x);
  watchdog_run<CgvfInitial, double>(Name::cgvf);
  watchdog_run<LqgYInitial, float>(Name::lqg_y);
  plant_header();
  controller_header<LqgXInitial>("lqg_x_initial");
  controller_header<LqgXWhiteNoise>("lqg_x_white_noise");
  controller_header<LqgYInitial>("lqg_y_initial");
  controller_header<LqgYWhiteNoise>("lqg_y_white_noise");
  controller_header<CgvfInitial>("cgvf_initial");
  controller_header<CgvfWhiteNoise>("cgvf_white_noise");
  controller_header<CavfInitial>("cavf_initial");
  controller_header<CavfWhiteNoise>("cavf_white_noise");
  for (Name n : kNames) {
    if (n == Name::open) continue;
    for (Scenario s : kScenarios) visit_controller(n, s, [&](auto tag) { scenario_runs<decltype(tag)>(n, s); });
  }
  // Name parsing of the executable and the bindings.
  Name nm;
  Scenario sc;
  CHECK(parse_name("LQG-x", &nm) && nm == Name::lqg_x);
  CHECK(parse_name("lqg_y", &nm) && nm == Name::lqg_y);
  CHECK(parse_name("cgvf", &nm) && nm == Name::cgvf);
  CHECK(parse_name("CAVF", &nm) && nm == Name::cavf);
  CHECK(parse_name("Open", &nm) && nm == Name::open);
  CHECK(!parse_name("LQG", &nm) && !parse_name("", &nm) && !parse_name("lqg-x-", &nm));
  CHECK(parse_scenario("white-noise", &sc) && sc == Scenario::white_noise);
  CHECK(parse_scenario("white_noise", &sc) && sc == Scenario::white_noise);
  CHECK(parse_scenario("initial", &sc) && sc == Scenario::initial);
  CHECK(!parse_scenario("noise", &sc));
  return smartbeam_test::report("test_builtin");
}
