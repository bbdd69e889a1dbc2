// The built-in case through the package's targets: LQG-x of the initial-field scenario on the truth plant for
// 2 s must bring the tip from its initial deflection to below 5 % of it without a fault (the study's settling
// time is 0.46 s on the truth plant, README), so a wrong include path or a broken header set fails here.
#include <cmath>
#include <cstdio>

#include "smartbeam/builtin.hpp"

int main() {
  namespace bi = smartbeam::builtin;
  auto ctrl = smartbeam::make_controller<bi::LqgXInitial, double>();
  smartbeam::BlockPlantFor<bi::PlantData, double> plant(bi::PlantData::spec());
  plant.reset(bi::PlantData::spec().x0_initial);
  smartbeam::NoForce<double> none;
  auto loop = smartbeam::make_loop(plant, ctrl, none, ctrl.ts_s());
  const double tip0 = plant.output().tip_m;
  double last = 0.0;
  int fault = 0;
  const long long n = std::llround(2.0 * ctrl.rate_hz());
  loop.run(n, [&](const smartbeam::LoopSample<double>& s) {
    last = s.tip_m;
    fault |= s.fault;
  });
  std::printf("consumer_builtin: tip %.6g m -> %.6g m after %lld steps, fault %d\n", tip0, last, n, fault);
  return (fault == 0 && tip0 != 0.0 && std::abs(last) < 0.05 * std::abs(tip0)) ? 0 : 1;
}
