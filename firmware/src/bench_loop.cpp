// Timing of the firmware's hot paths (built by CMake, not run by ctest): ns per controller step, and ns per
// closed-loop step (LQG-x + truth plant) with the block-diagonal plant and with the dense one, float and double,
// beside a reference: the plain dense Eigen 8-state closed loop (the first 4 modes as a dense 8 x 8 plant, the
// literal-form LQG, everything with Eigen's operator*), which is what the firmware's structured loop must beat.
// Prints one JSON object. Method: `reps` rounds; in each round every case runs once (a warm-up of n/4 steps,
// then n timed steps), so the cases are interleaved and a burst of load on a shared machine hits all of them
// alike; per case the minimum over the rounds is the figure (the median too). Short repetitions (n = 20000 steps,
// a few hundred microseconds) are what a loaded machine leaves undisturbed: long ones read 4x the time under load.
// Inputs depend on the previous output so nothing can be hoisted, and every result goes to a volatile sink so
// nothing can be dropped. The host build evaluates the controller in Eigen's vectorised order
// (SMARTBEAM_EXACT_ORDER = 0, arithmetic.hpp), not the MCU's bit-exact one.
//
//   smartbeam-bench-loop [--steps N] [--reps R]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include "smartbeam/builtin.hpp"

namespace sb = smartbeam;
namespace bi = smartbeam::builtin;

namespace {

volatile double g_sink = 0;

template <class T>
inline void do_not_optimize(const T& v) {
#if defined(__GNUC__)
  asm volatile("" : : "g"(&v) : "memory");
#else
  g_sink = g_sink + static_cast<double>(v);
#endif
}

struct Timing {
  double median_ns, min_ns;
};

// One repetition of one case: a warm-up (caches, branch predictors, frequency), then n timed steps. (The rounds
// are main's: every case once per round.)
template <class Fn>
Timing time_it(Fn&& body, long n, int /*reps*/) {
  body(n / 4 + 1);
  const auto t0 = std::chrono::steady_clock::now();
  body(n);
  const auto t1 = std::chrono::steady_clock::now();
  const double ns = std::chrono::duration<double, std::nano>(t1 - t0).count() / static_cast<double>(n);
  return {ns, ns};
}

// A controller alone on a synthetic sensor signal (a triangle wave plus a feedback of its own output, so the
// input of step k depends on step k-1).
template <class Tag, class Scalar, sb::Form FORM = sb::Form::folded>
Timing bench_controller(long n, int reps) {
  auto c = sb::make_controller<Tag, Scalar, FORM>();
  return time_it(
      [&](long m) {
        c.reset();
        Scalar y = Scalar(0.1), s = Scalar(0);
        for (long k = 0; k < m; ++k) {
          const Scalar u = c.step(y);
          s += u;
          // a triangle wave, cheap next to the step itself (a std::sin would cost as much as a CGVF step)
          y = Scalar(1e-4) * static_cast<Scalar>((k & 2047) - 1024) + Scalar(1e-6) * u;
        }
        do_not_optimize(s);
        g_sink = g_sink + static_cast<double>(s);
      },
      n, reps);
}

// (Mode names: "block" is the firmware's loop; "dense" the same loop with the dense NX x NX plant.)
// The plant alone (block or dense): one output + one advance per step.
template <class Plant>
Timing bench_plant(long n, int reps) {
  using Scalar = typename Plant::scalar_type;
  Plant p(bi::PlantData::spec());
  return time_it(
      [&](long m) {
        p.reset(sb_plant_x0_initial);
        Scalar acc = Scalar(0);
        for (long k = 0; k < m; ++k) {
          const auto y = p.output();
          p.advance(Scalar(-0.5) * y.sensor_v, Scalar(0));
          acc += y.tip_m;
        }
        do_not_optimize(acc);
        g_sink = g_sink + static_cast<double>(acc);
      },
      n, reps);
}

// The closed loop of the contract (y = C x; u = controller(y0); x = Ad x + Bd [u, F]) with the white-noise
// force, through the same ClosedLoop runner the executable uses, samples to a sink that keeps a sum only.
template <class Tag, class Plant, sb::Form FORM = sb::Form::folded>
Timing bench_loop(long n, int reps) {
  using Scalar = typename Plant::scalar_type;
  Plant p(bi::PlantData::spec());
  auto c = sb::make_controller<Tag, Scalar, FORM>();
  const sb::PlantSpec ps = bi::PlantData::spec();
  return time_it(
      [&](long m) {
        p.reset();
        c.reset();
        sb::WhiteNoiseForce<Scalar> f(1, ps.noise_std_n, ps.noise_hold_steps);
        auto loop = sb::make_loop(p, c, f, ps.ts_s);
        Scalar acc = Scalar(0);
        loop.run(m, [&](const sb::LoopSample<Scalar>& s) { acc += s.tip_m + s.u_v; });
        do_not_optimize(acc);
        g_sink = g_sink + static_cast<double>(acc);
      },
      n, reps);
}

// The reference: a textbook dense Eigen loop on an 8-state plant (the truth plant's first 4 modes), written
// the obvious way: x = Ad x + Bd [u; F], y = C x, and the contract's controller step with operator*.
template <class Scalar>
struct PlainDense8 {
  static constexpr int NX = 8, NZ = bi::LqgXWhiteNoise::NZ;
  Eigen::Matrix<Scalar, NX, NX> Ad;
  Eigen::Matrix<Scalar, NX, 2> Bd;
  Eigen::Matrix<Scalar, 2, NX> C;
  Eigen::Matrix<Scalar, NX, 1> x;
  Eigen::Matrix<Scalar, NZ, NZ> F, P;
  Eigen::Matrix<Scalar, NZ, 1> G, Q, S, z;
  Eigen::Matrix<Scalar, 1, NZ> H;
  Scalar J, u_max, y_max;
  PlainDense8() {
    const sb::PlantSpec p = bi::PlantData::spec();
    static_assert(bi::PlantData::N_MODES >= 4, "the reference needs 4 modes");
    Ad.setZero();
    for (int i = 0; i < 4; ++i)
      for (int r = 0; r < 2; ++r)
        for (int c = 0; c < 2; ++c) {
          Ad(2 * i + r, 2 * i + c) = static_cast<Scalar>(p.Ad[4 * i + 2 * r + c]);
          Bd(2 * i + r, c) = static_cast<Scalar>(p.Bd[4 * i + 2 * r + c]);
        }
    for (int r = 0; r < 2; ++r)
      for (int j = 0; j < NX; ++j) C(r, j) = static_cast<Scalar>(p.C[r * p.nx + j]);
    const auto c = sb::make_controller<bi::LqgXWhiteNoise, Scalar, sb::Form::literal>();  // keeps F..S
    F = c.F();
    P = c.P();
    G = c.G();
    Q = c.Q();
    S = c.S();
    H = c.H();
    J = c.J();
    u_max = c.u_max_v();
    y_max = c.y_max_v();
    x.setZero();
    z.setZero();
  }
  Scalar step(Scalar f) {
    const Eigen::Matrix<Scalar, 2, 1> y = C * x;
    Scalar u = 0;
    if (std::isfinite(y(0)) && std::abs(y(0)) <= y_max) {
      const Eigen::Matrix<Scalar, NZ, 1> zc = F * z + G * y(0);
      u = std::min(std::max(H.dot(zc) + J * y(0), -u_max), u_max);
      z = P * zc + Q * u + S * y(0);
    }
    x = Ad * x + Bd * Eigen::Matrix<Scalar, 2, 1>(u, f);
    return y(1) + u;
  }
};

template <class Scalar>
Timing bench_plain_dense8(long n, int reps) {
  PlainDense8<Scalar> d;
  const sb::PlantSpec ps = bi::PlantData::spec();
  return time_it(
      [&](long m) {
        d.x.setZero();
        d.z.setZero();
        sb::WhiteNoiseForce<Scalar> f(1, ps.noise_std_n, ps.noise_hold_steps);
        Scalar acc = Scalar(0);
        for (long k = 0; k < m; ++k) acc += d.step(f(k));
        do_not_optimize(acc);
        g_sink = g_sink + static_cast<double>(acc);
      },
      n, reps);
}

using Round = std::vector<std::pair<std::string, double>>;

// One round of every case of one scalar type: (case, ns per step).
template <class Scalar>
Round bench_scalar(long n, int reps) {
  using Block = sb::BlockPlantFor<bi::PlantData, Scalar>;
  using Dense = sb::DensePlantFor<bi::PlantData, Scalar>;
  Round r;
  auto add = [&r](const char* key, Timing t) { r.emplace_back(key, t.min_ns); };
  add("controller_lqg_x", bench_controller<bi::LqgXWhiteNoise, Scalar>(n, reps));
  add("controller_lqg_x_literal", bench_controller<bi::LqgXWhiteNoise, Scalar, sb::Form::literal>(n, reps));
  add("controller_lqg_y", bench_controller<bi::LqgYWhiteNoise, Scalar>(n, reps));
  add("controller_cgvf", bench_controller<bi::CgvfWhiteNoise, Scalar>(n, reps));
  add("controller_cavf", bench_controller<bi::CavfWhiteNoise, Scalar>(n, reps));
  add("plant_block", bench_plant<Block>(n, reps));
  add("plant_dense", bench_plant<Dense>(n, reps));
  add("loop_plain_dense8_reference", bench_plain_dense8<Scalar>(n, reps));
  add("loop_lqg_x_block", bench_loop<bi::LqgXWhiteNoise, Block>(n, reps));
  add("loop_lqg_x_block_literal", bench_loop<bi::LqgXWhiteNoise, Block, sb::Form::literal>(n, reps));
  add("loop_lqg_x_dense", bench_loop<bi::LqgXWhiteNoise, Dense>(n, reps));
  return r;
}

// The rounds' figures of one scalar type as JSON: per case min and median over the rounds, and the loop's ratio
// to the plain dense 8-state loop (min over min).
std::string summarise(const std::vector<Round>& rounds) {
  std::string s = "{";
  double loop_min = 0, dense8_min = 0;
  for (size_t c = 0; c < rounds.front().size(); ++c) {
    std::vector<double> v;
    for (const Round& r : rounds) v.push_back(r[c].second);
    std::sort(v.begin(), v.end());
    const std::string& key = rounds.front()[c].first;
    if (key == "loop_lqg_x_block") loop_min = v.front();
    if (key == "loop_plain_dense8_reference") dense8_min = v.front();
    char buf[200];
    std::snprintf(buf, sizeof buf, "\"%s\":{\"median\":%.3f,\"min\":%.3f},", key.c_str(), v[v.size() / 2],
                  v.front());
    s += buf;
  }
  char buf[96];
  std::snprintf(buf, sizeof buf, "\"loop_over_plain_dense8\":%.3f}", dense8_min > 0 ? loop_min / dense8_min : 0.0);
  return s + buf;
}

}  // namespace

int main(int argc, char** argv) {
  long n = 20000;
  int reps = 15;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (std::strcmp(argv[i], "--steps") == 0) n = std::max(1000L, std::atol(argv[i + 1]));
    if (std::strcmp(argv[i], "--reps") == 0) reps = std::max(1, std::atoi(argv[i + 1]));
  }
  std::string s = "{\"unit\":\"ns per step\",\"steps\":" + std::to_string(n) + ",\"reps\":" + std::to_string(reps);
  s += ",\"n_modes\":" + std::to_string(bi::PlantData::N_MODES);
  s += ",\"nz_lqg_x\":" + std::to_string(bi::LqgXWhiteNoise::NZ);
  s += ",\"note\":\"min and median over reps interleaved rounds of the mean ns per step; loop_* = LQG-x + plant + "
       "white noise\"";
  s += ",\"exact_order\":" + std::to_string(SMARTBEAM_EXACT_ORDER);
  std::vector<Round> d, f;
  for (int r = 0; r < reps; ++r) {
    d.push_back(bench_scalar<double>(n, reps));
    f.push_back(bench_scalar<float>(n, reps));
  }
  s += ",\"float64\":" + summarise(d);
  s += ",\"float32\":" + summarise(f);
  s += "}\n";
  std::fputs(s.c_str(), stdout);
  return g_sink == 12345.678 ? 1 : 0;  // uses the sink; never true in practice
}
