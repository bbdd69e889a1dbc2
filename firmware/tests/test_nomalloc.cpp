// Proof that the control path does not allocate. Two independent witnesses around the control path:
//  * Eigen's EIGEN_RUNTIME_NO_MALLOC: with set_is_malloc_allowed(false), any Eigen heap allocation asserts;
//  * a replaced global operator new that counts every C++ heap allocation (Eigen's or anybody's).
// The control path here: controller steps and resets, the plant, the white noise, the closed-loop runner in
// both its forms, for the fixtures and (when the generated headers exist) every built-in controller.
// `test_nomalloc --negative-control` allocates a dynamic Eigen matrix while forbidden and must abort with Eigen's
// message: a ctest matching it shows the mechanism is live in this build (asserts on, macro seen by Eigen).
#ifdef NDEBUG
#undef NDEBUG  // Eigen's malloc check is an eigen_assert
#endif
#define EIGEN_RUNTIME_NO_MALLOC
#include <Eigen/Core>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>
#include <vector>

#include "check.hpp"
#include "fixtures.hpp"
#if defined(SMARTBEAM_HAVE_GENERATED)
#include "smartbeam/builtin.hpp"
#endif

namespace {
std::atomic<long> g_news{0};
}

// The replacement pair is malloc/free on purpose; GCC cannot see that new and delete here match.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif
void* operator new(std::size_t n) {
  ++g_news;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) {
  ++g_news;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

using namespace smartbeam;

namespace {

// Everything that runs at the sample rate, for one controller type and a plant type.
template <class Plant, class Ctrl>
double control_path(Plant& plant, Ctrl& ctrl, const double* x0, double ts, std::uint64_t seed, int n) {
  const long before = g_news.load();
  Eigen::internal::set_is_malloc_allowed(false);
  double acc = 0;
  using Scalar = typename Plant::scalar_type;
  plant.reset(x0);
  ctrl.reset();
  WhiteNoiseForce<Scalar> noise(seed, 0.02, 10);
  auto loop = make_loop(plant, ctrl, noise, ts);
  Scalar tip[64], sensor[64], u[64];
  double t[64];
  std::uint8_t fault[64];
  LoopBuffers<Scalar> b;
  b.t_s = t;
  b.tip_m = tip;
  b.sensor_v = sensor;
  b.u_v = u;
  b.fault = fault;
  for (int blk = 0; blk < n / 64; ++blk) {
    loop.run_into(64, b);
    acc += static_cast<double>(u[63]) + static_cast<double>(tip[0]);
  }
  loop.run(n % 64 + 64, [&](const LoopSample<Scalar>& s) { acc += static_cast<double>(s.u_v); });
  ctrl.step(std::numeric_limits<Scalar>::quiet_NaN());  // the fault path as well
  acc += static_cast<double>(ctrl.fault_code());
  ctrl.reset();
  NoForce<Scalar> none;
  auto loop2 = make_loop(plant, ctrl, none, ts);
  for (int k = 0; k < 100; ++k) acc += static_cast<double>(loop2.step().sensor_v);
  const bool eigen_forbidden = !Eigen::internal::is_malloc_allowed();
  Eigen::internal::set_is_malloc_allowed(true);
  CHECK(eigen_forbidden);
  CHECK(g_news.load() == before);
  return acc;
}

template <class Scalar>
void fixtures() {
  // Construction is outside the control path (allowed to do anything; it does not allocate either).
  BlockPlantFor<fixture::Plant, Scalar> block(fixture::Plant::spec());
  DensePlantFor<fixture::Plant, Scalar> dense(fixture::Plant::spec());
  auto lqg = make_controller<fixture::Lqg, Scalar>();
  auto lin = make_controller<fixture::Linear, Scalar>();
  auto sgn = make_controller<fixture::Sign, Scalar>();
  OpenController<Scalar> open;
  const double ts = fixture::Plant::spec().ts_s;
  volatile double sink = 0;
  sink = sink + control_path(block, lqg, sb_fixture_plant_x0_initial, ts, 1, 5000);
  sink = sink + control_path(dense, lqg, sb_fixture_plant_x0_initial, ts, 2, 5000);
  sink = sink + control_path(block, lin, sb_fixture_plant_x0_initial, ts, 3, 2000);
  sink = sink + control_path(block, sgn, sb_fixture_plant_x0_initial, ts, 4, 2000);
  sink = sink + control_path(block, open, sb_fixture_plant_x0_initial, ts, 5, 2000);
}

#if defined(SMARTBEAM_HAVE_GENERATED)
template <class Scalar>
void builtin_all() {
  using namespace smartbeam::builtin;
  for (Name n : kNames) {
    for (Scenario s : kScenarios) {
      visit_controller(n, s, [&](auto tag) {
        using Tag = decltype(tag);
        auto ctrl = ControllerOf<Tag, Scalar>::make();
        BlockPlantFor<PlantData, Scalar> block(PlantData::spec());
        DensePlantFor<PlantData, Scalar> dense(PlantData::spec());
        const double ts = PlantData::spec().ts_s;
        volatile double sink = 0;
        sink = sink + control_path(block, ctrl, sb_plant_x0_initial, ts, 7, 3000);
        sink = sink + control_path(dense, ctrl, sb_plant_x0_initial, ts, 8, 1000);
        // The scenario set-up of the executable and the bindings, too.
        const long before = g_news.load();
        Eigen::internal::set_is_malloc_allowed(false);
        ScenarioConfig<Scalar> cfg;
        cfg.scenario = s;
        Scalar u[256];
        LoopBuffers<Scalar> b;
        b.u_v = u;
        with_scenario_loop(ctrl, cfg, [&](auto& loop) { loop.run_into(256, b); });
        Eigen::internal::set_is_malloc_allowed(true);
        CHECK(g_news.load() == before);
        sink = sink + static_cast<double>(u[255]);
      });
    }
  }
}
#endif

}  // namespace

int main(int argc, char** argv) {
  if (argc > 1 && std::strcmp(argv[1], "--negative-control") == 0) {
    // Eigen's assert prints "heap allocation is forbidden" and aborts; the ctest matches that message. The
    // handler turns the abort into a normal exit so that ctest judges the output, not a signal.
    std::signal(SIGABRT, [](int) { std::_Exit(0); });
    Eigen::internal::set_is_malloc_allowed(false);
    Eigen::MatrixXd m(50, 50);  // must abort in Eigen's check
    m.setZero();
    std::printf("negative control did not abort: EIGEN_RUNTIME_NO_MALLOC is not live (%g)\n", m.sum());
    return 0;  // no Eigen message in the output: the ctest fails
  }
  // Positive control of the new-counter: a vector allocates and is counted.
  const long n0 = g_news.load();
  {
    std::vector<int>* v = new std::vector<int>(10);
    delete v;
  }
  CHECK(g_news.load() > n0);
  fixtures<double>();
  fixtures<float>();
#if defined(SMARTBEAM_HAVE_GENERATED)
  builtin_all<double>();
  builtin_all<float>();
#endif
  return smartbeam_test::report("test_nomalloc");
}
