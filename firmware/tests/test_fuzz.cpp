// Random-input run, built with -fsanitize=address,undefined -fno-sanitize-recover=all: 1e6 samples per
// controller type drawn to break things (NaN, +-inf, out-of-range, denormals, exactly +-Y_MAX, huge values,
// random resets), with the contract's invariants checked at every step:
//   * the output is finite, |u| <= U_MAX, and 0 V whenever a fault is set;
//   * a faulted controller stays faulted with the same code (latched) until reset;
//   * from a healthy state: non-finite sample -> fault 1, abs(y) > Y_MAX -> fault 2, else fault 0 or 3, and
//     a healthy step advances the step counter by one;
//   * reset clears the fault and the counter.
// Then a closed loop with random forces through the plants, so the plant's arithmetic is exercised too.
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>

#include "check.hpp"
#include "fixtures.hpp"
#if defined(SMARTBEAM_HAVE_GENERATED)
#include "smartbeam/builtin.hpp"
#endif

using namespace smartbeam;

namespace {

// Mostly healthy samples (so the states evolve over long stretches), with rare hostile ones: about 1 in 170
// steps faults, and a faulted controller is reset after ~20 steps on average.
template <class Scalar>
Scalar draw(std::mt19937_64& rng, Scalar y_max, bool faulted, bool* reset) {
  std::uniform_int_distribution<int> kind(0, 999);
  std::normal_distribution<double> normal(0.0, 1.0);
  const double ym = std::isfinite(static_cast<double>(y_max)) ? static_cast<double>(y_max) : 10.0;
  const int c = kind(rng);
  *reset = (faulted && c % 20 == 0) || c == 999;
  if (*reset) return Scalar(0);
  if (c < 1) return std::numeric_limits<Scalar>::quiet_NaN();
  if (c < 2) return -std::numeric_limits<Scalar>::quiet_NaN();
  if (c < 3) return std::numeric_limits<Scalar>::infinity();
  if (c < 4) return -std::numeric_limits<Scalar>::infinity();
  if (c < 5) return std::numeric_limits<Scalar>::max();
  if (c < 6) return static_cast<Scalar>(-ym * (1.0 + 1e-6 + std::abs(normal(rng))));
  if (c < 16) return (c % 2 ? Scalar(1) : Scalar(-1)) * y_max;  // exactly at the range: no fault
  if (c < 26) return std::numeric_limits<Scalar>::denorm_min();
  if (c < 36) return static_cast<Scalar>(ym * 0.999 * (normal(rng) > 0 ? 1 : -1));
  return static_cast<Scalar>(0.2 * ym * normal(rng));
}

template <class Ctrl>
long fuzz(Ctrl& c, std::uint64_t seed, long n) {
  using Scalar = typename Ctrl::scalar_type;
  std::mt19937_64 rng(seed);
  long bad = 0, faults[6] = {0, 0, 0, 0, 0, 0};
  c.reset();
  for (long i = 0; i < n; ++i) {
    bool reset = false;
    const Scalar y = draw<Scalar>(rng, c.y_max_v(), c.faulted(), &reset);
    if (reset) {
      c.reset();
      bad += c.fault() != Fault::none || c.steps() != 0;
      continue;
    }
    const Fault before = c.fault();
    const StepIndex k = c.steps();
    const Scalar u = c.step(y);
    const Fault after = c.fault();
    bad += !std::isfinite(u);
    bad += !(std::abs(u) <= c.u_max_v());
    if (before != Fault::none) {
      bad += after != before || u != Scalar(0) || c.steps() != k;
    } else if (!std::isfinite(y)) {
      bad += after != Fault::non_finite_input || u != Scalar(0);
    } else if (std::abs(y) > c.y_max_v()) {
      bad += after != Fault::input_out_of_range || u != Scalar(0);
    } else if (after == Fault::none) {
      bad += c.steps() != k + 1;
    } else {
      bad += (after != Fault::non_finite_state && after != Fault::saturated) || u != Scalar(0);
    }
    ++faults[static_cast<int>(after)];
  }
  CHECK(bad == 0);
  // The draws did reach the fault paths (no range fault without a finite range: the open loop's default).
  const bool range = std::isfinite(static_cast<double>(c.y_max_v()));
  if (!CHECK(faults[1] > 0 && (faults[2] > 0 || !range) && faults[0] > n / 2))
    std::fprintf(stderr, "  %s: fault histogram %ld %ld %ld %ld\n", c.symbol(), faults[0], faults[1], faults[2], faults[3]);
  return bad;
}

template <class Plant, class Ctrl>
void fuzz_loop(Plant& plant, Ctrl& c, std::uint64_t seed, long n) {
  using Scalar = typename Plant::scalar_type;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  plant.reset();
  c.reset();
  long bad = 0;
  for (long i = 0; i < n; ++i) {
    if (i % 5000 == 0) {
      plant.reset();
      c.reset();
    }
    const double r = normal(rng);
    const Scalar f = static_cast<Scalar>(i % 997 == 0 ? 1e30 * r : 0.05 * r);  // the odd huge kick
    const auto y = plant.output();
    const Scalar u = c.step(y.sensor_v);
    plant.advance(u, f);
    bad += !std::isfinite(u) || !(std::abs(u) <= c.u_max_v());
  }
  CHECK(bad == 0);
}

template <class Scalar>
void fixtures(long n) {
  auto lin = make_controller<fixture::Linear, Scalar>();
  auto sgn = make_controller<fixture::Sign, Scalar>();
  auto lqg = make_controller<fixture::Lqg, Scalar>();
  OpenController<Scalar> open(Scalar(3));
  fuzz(lin, 1, n);
  fuzz(sgn, 2, n);
  fuzz(lqg, 3, n);
  fuzz(open, 4, n);
  BlockPlantFor<fixture::Plant, Scalar> block(fixture::Plant::spec());
  DensePlantFor<fixture::Plant, Scalar> dense(fixture::Plant::spec());
  fuzz_loop(block, lqg, 5, n / 4);
  fuzz_loop(dense, lqg, 6, n / 10);
}

#if defined(SMARTBEAM_HAVE_GENERATED)
template <class Scalar>
void builtin_all(long n) {
  using namespace smartbeam::builtin;
  std::uint64_t seed = 100;
  for (Name nm : kNames) {
    for (Scenario s : kScenarios) {
      visit_controller(nm, s, [&](auto tag) {
        auto c = ControllerOf<decltype(tag), Scalar>::make();
        fuzz(c, ++seed, n);
        BlockPlantFor<PlantData, Scalar> block(PlantData::spec());
        fuzz_loop(block, c, ++seed, n / 4);
      });
    }
  }
}
#endif

}  // namespace

int main() {
  fixtures<double>(1000000);
  fixtures<float>(1000000);
#if defined(SMARTBEAM_HAVE_GENERATED)
  builtin_all<double>(200000);
  builtin_all<float>(200000);
#endif
  return smartbeam_test::report("test_fuzz");
}
