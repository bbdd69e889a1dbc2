// Controller tests: the contract's step against an independent Python transcription (make_fixtures.py),
// saturation with the applied voltage fed to the update, the on/off window and sign law, the fault latch and
// reset, the open controller. Double and float.
#include <algorithm>
#include <cmath>
#include <limits>

#include "check.hpp"
#include "fixtures.hpp"
#include "smartbeam_fixture_reference.h"

using namespace smartbeam;

namespace {

const double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();

template <class Scalar, Form FORM>
void reference_sequences(double tol) {
  auto lin = make_controller<fixture::Linear, Scalar, FORM>();
  auto sgn = make_controller<fixture::Sign, Scalar, FORM>();
  static_assert(decltype(lin)::nz == 3 && decltype(sgn)::nz == 1, "fixture dimensions");
  for (int k = 0; k < SB_FIXTURE_REFERENCE_N_CTRL; ++k) {
    const Scalar y = static_cast<Scalar>(sb_fixture_reference_ctrl_y[k]);
    CHECK_NEAR(lin.step(y), sb_fixture_reference_linear_u[k], tol);
    // The sign law's outputs are exactly 0 or +-U_MAX (A = 1.5 saturates to 1): equal in any precision.
    CHECK(sgn.step(y) == static_cast<Scalar>(sb_fixture_reference_sign_u[k]));
  }
  CHECK(lin.steps() == SB_FIXTURE_REFERENCE_N_CTRL);
  CHECK(lin.fault() == Fault::none && sgn.fault() == Fault::none);
  // After a reset the same inputs give the same outputs.
  lin.reset();
  for (int k = 0; k < SB_FIXTURE_REFERENCE_N_CTRL; ++k)
    CHECK_NEAR(lin.step(static_cast<Scalar>(sb_fixture_reference_ctrl_y[k])), sb_fixture_reference_linear_u[k], tol);
}

// The update uses the saturated voltage: redo one step by hand from the controller's own (rounded) matrices.
template <class Scalar>
void saturation_feeds_update() {
  auto c = make_controller<fixture::Linear, Scalar, Form::literal>();  // the literal form keeps F..S
  using V = typename decltype(c)::StateVector;
  const Scalar y = Scalar(4.9);  // in range (Y_MAX = 5), large enough that |v| > U_MAX = 2 once the law is on
  for (int k = 0; k < 6; ++k) {
    const V z = c.steps() == 0 ? V(c.Z0() * y) : c.state();  // the contract's first step: z = Z0 y
    const V zc = c.F() * z + c.G() * y;
    const Scalar v = c.H().dot(zc) + c.J() * y;
    const Scalar u_law = c.in_window(c.steps()) ? v : Scalar(0);
    const Scalar u = c.step(y);
    const Scalar u_sat = std::min(std::max(u_law, -c.u_max_v()), c.u_max_v());
    CHECK(std::abs(u) <= c.u_max_v());
    CHECK_NEAR(u, u_sat, 1e-6 * c.u_max_v());
    const V z_applied = c.P() * zc + c.Q() * u_sat + c.S() * y;
    const V z_requested = c.P() * zc + c.Q() * u_law + c.S() * y;
    CHECK((c.state() - z_applied).norm() <= Scalar(1e-5) * (Scalar(1) + z_applied.norm()));
    if (std::abs(u_law) > c.u_max_v() + Scalar(1e-3)) {
      CHECK((c.state() - z_requested).norm() > Scalar(1e-6));  // Q != 0: the difference is visible
    }
  }
  // The first two steps are outside the window (START = 2): 0 V. Then the law saturates at +-U_MAX.
  auto d = make_controller<fixture::Linear, Scalar>();
  CHECK(d.step(y) == Scalar(0));
  CHECK(d.step(y) == Scalar(0));
  bool saw_clamp = false;
  for (int k = 0; k < 20; ++k) saw_clamp |= std::abs(d.step(y)) == d.u_max_v();
  CHECK(saw_clamp);
}

template <class Scalar>
void sign_law_window() {
  auto c = make_controller<fixture::Sign, Scalar>();  // A = 1.5 > U_MAX = 1, window 3 <= k < 10
  // sign(0) = 0: a zero input keeps the state and the output at exactly 0, inside the window too.
  for (int k = 0; k < 12; ++k) CHECK(c.step(Scalar(0)) == Scalar(0));
  CHECK(c.steps() == 12);
  c.reset();
  CHECK(c.steps() == 0);
  for (int k = 0; k < 14; ++k) {
    const Scalar u = c.step(Scalar(0.25));  // v = zc = z + 0 > 0 from step 1 on (z = 0.5 z + y)
    if (k >= 3 && k < 10) {
      CHECK(u == Scalar(1));  // A sign(v) = 1.5, clamped to U_MAX
    } else {
      CHECK(u == Scalar(0));  // outside [START, STOP): 0 V, the state still updates
    }
  }
  CHECK_NEAR(c.state()(0), 0.5, 1e-3);  // z -> y / (1 - 0.5), updated outside the window as well
  c.reset();
  for (int k = 0; k < 5; ++k) c.step(Scalar(-0.25));
  CHECK(c.step(Scalar(-0.25)) == Scalar(-1));
  // The helper itself.
  CHECK(detail::sign(Scalar(0)) == Scalar(0));
  CHECK(detail::sign(-Scalar(0)) == Scalar(0));
  CHECK(detail::sign(Scalar(3)) == Scalar(1));
  CHECK(detail::sign(Scalar(-1e-30)) == Scalar(-1));
  CHECK(std::isnan(detail::sign(std::numeric_limits<Scalar>::quiet_NaN())));
}

template <class Scalar>
void fault_latch_and_reset() {
  const Scalar nan = std::numeric_limits<Scalar>::quiet_NaN();
  const Scalar inf = std::numeric_limits<Scalar>::infinity();
  auto c = make_controller<fixture::Linear, Scalar>();
  for (int k = 0; k < 5; ++k) c.step(Scalar(0.3));
  const auto z_before = c.state();
  CHECK(c.step(nan) == Scalar(0));
  CHECK(c.fault() == Fault::non_finite_input);
  CHECK(c.fault_code() == 1);
  CHECK(c.steps() == 5);  // a faulted step is not a step
  // Latched: valid samples give 0 V and change nothing.
  for (int k = 0; k < 3; ++k) CHECK(c.step(Scalar(0.3)) == Scalar(0));
  CHECK(c.fault() == Fault::non_finite_input);
  CHECK(c.state() == z_before);
  CHECK(c.steps() == 5);
  // A later, different fault does not overwrite the first.
  c.step(Scalar(100));
  CHECK(c.fault() == Fault::non_finite_input);
  c.reset();
  CHECK(c.fault() == Fault::none && c.steps() == 0 && c.state().isZero(0));

  c.step(inf);
  CHECK(c.fault_code() == 1);
  c.reset();
  c.step(-inf);
  CHECK(c.fault_code() == 1);
  c.reset();
  // Range: abs(y) > Y_MAX (= 5) faults, abs(y) == Y_MAX does not.
  c.step(Scalar(5));
  c.step(Scalar(-5));
  CHECK(c.fault() == Fault::none);
  CHECK(c.step(Scalar(-5.001)) == Scalar(0));
  CHECK(c.fault() == Fault::input_out_of_range);
  CHECK(c.fault_code() == 2);
  c.reset();
  CHECK(c.fault() == Fault::none);
  // After a reset the controller is as new.
  auto fresh = make_controller<fixture::Linear, Scalar>();
  for (int k = 0; k < 10; ++k) CHECK(c.step(Scalar(0.1) * Scalar(k)) == fresh.step(Scalar(0.1) * Scalar(k)));
}

// Fault 3: a law output that is not finite (here a huge feedthrough overflowing, or NaN in the law's input).
void fault_non_finite_state() {
  const double F[1] = {1.0}, G[1] = {0.0}, H[1] = {1.0}, P[1] = {1.0}, Q[1] = {0.0}, S[1] = {0.0}, Z0[1] = {0.0};
  const double J_huge[1] = {1e308};
  ControllerSpec s{"t", "v", "h", 1, 1000.0, 1e-3, 0, 0.0, 0, -1, 300.0, 10.0, F, G, H, J_huge, P, Q, S, Z0, 0, 0};
  Controller<double, 1> c(s);
  CHECK(c.step(1.0) == 300.0);  // 1e308: finite, clamped
  CHECK(c.step(5.0) == 0.0);    // 5e308 = inf
  CHECK(c.fault() == Fault::non_finite_state);
  CHECK(c.fault_code() == 3);
  CHECK(c.steps() == 1);
  c.reset();
  CHECK(c.fault() == Fault::none);
  // Outside the window the law is silent, so the contract raises no fault even for a non-finite v.
  s.on_start_step = 100;
  Controller<double, 1> late(s);
  CHECK(late.step(5.0) == 0.0);
  CHECK(late.fault() == Fault::none);
  // A NaN in the law's input under the sign law: sign(NaN) is NaN, so fault 3 (not a silent 0 V). The state
  // overflows to inf (G = 1e300, P = 2: doubling each step), and v = 0 * inf is NaN (a NaN in the spec itself is refused
  // at construction, fault 5).
  const double G_big[1] = {1e300}, H0[1] = {0.0}, J0[1] = {0.0}, P2[1] = {2.0};
  ControllerSpec t{"t", "v", "h", 1, 1000.0, 1e-3, 1, 250.0, 0, -1, 300.0, 10.0, F, G_big, H0, J0, P2, Q, S, Z0, 0, 0};
  Controller<double, 1> sg(t);
  for (int k = 0; k < 100 && sg.fault() == Fault::none; ++k) CHECK(sg.step(1.0) == 0.0);
  CHECK(sg.fault() == Fault::non_finite_state);
  (void)kInf;
}

template <class Scalar>
void open_controller() {
  OpenController<Scalar> o;
  for (int k = 0; k < 5; ++k) CHECK(o.step(Scalar(1e6) * Scalar(k)) == Scalar(0));  // no range by default
  CHECK(o.fault() == Fault::none && o.steps() == 5);
  CHECK(o.step(std::numeric_limits<Scalar>::quiet_NaN()) == Scalar(0));
  CHECK(o.fault() == Fault::non_finite_input);
  CHECK(o.step(Scalar(0)) == Scalar(0) && o.fault() == Fault::non_finite_input && o.steps() == 5);
  o.reset();
  CHECK(o.fault() == Fault::none && o.steps() == 0);
  OpenController<Scalar> r(Scalar(2));
  r.step(Scalar(2));
  CHECK(r.fault() == Fault::none);
  r.step(Scalar(-2.5));
  CHECK(r.fault() == Fault::input_out_of_range);
}

// The folded and the literal forms are the same map: over a long random run (faults included) they agree to
// rounding, fault for fault.
void forms_agree() {
  auto a = make_controller<fixture::Lqg, double, Form::folded>();
  auto b = make_controller<fixture::Lqg, double, Form::literal>();
  auto c = make_controller<fixture::Linear, double, Form::folded>();
  auto d = make_controller<fixture::Linear, double, Form::literal>();
  double worst = 0;
  int fault_mismatch = 0;
  for (int k = 0; k < 20000; ++k) {
    double y = 3.0 * std::sin(0.013 * k) + std::cos(0.7 * k);
    if (k % 5000 == 4999) y = kNaN;
    if (k % 5000 == 0) {
      a.reset();
      b.reset();
      c.reset();
      d.reset();
    }
    worst = std::max(worst, std::abs(a.step(y) - b.step(y)));
    worst = std::max(worst, std::abs(c.step(y) - d.step(y)));
    fault_mismatch += a.fault() != b.fault() || c.fault() != d.fault();
  }
  CHECK(worst < 1e-12);
  CHECK(fault_mismatch == 0);
  CHECK((a.state() - b.state()).norm() < 1e-12);
}

void spec_copy() {
  const ControllerSpec s = fixture::Linear::spec();
  CHECK(s.nz == 3 && s.law == 0 && s.on_start_step == 2 && s.on_stop_step == -1);
  CHECK(s.u_max_v == 2.0 && s.y_max_v == 5.0 && s.rate_hz == 5000.0);
  auto c = make_controller<fixture::Linear, float, Form::literal>();
  CHECK(c.F()(1, 0) == -0.1f && c.F()(0, 1) == 0.05f);  // row-major header -> (row, col)
  CHECK(c.P()(2, 0) == -0.02f && c.H()(2) == 2.0f && c.J() == 0.25f);
  CHECK(fixture::Sign::spec().on_stop_step == 10 && fixture::Sign::LAW == 1);
  // The float folded controller reads the header's float arrays (make_fixtures.py folds them independently):
  // the same coefficients as the firmware's folding of the double arrays, to the bit.
  const Controller<float, 3> from_double(s);
  const auto from_float = make_controller<fixture::Linear, float>();
  CHECK(from_double.PF() == from_float.PF() && from_double.PGS() == from_float.PGS());
  CHECK(from_double.HF() == from_float.HF() && from_double.HGJ() == from_float.HGJ());
  CHECK(from_double.Q() == from_float.Q() && from_double.Z0() == from_float.Z0());
  CHECK(from_float.PF()(0, 1) == 0.0555000007f);  // P F (row 0, column 1): the header's row-major layout
}

// A spec the firmware cannot run is refused where the controller is constructed, in every build type (this test
// is built with asserts, but the check does not use them): fault 5 from the start, 0 V, kept through reset(), and
// none of the spec's arrays read past what was checked (the wrong-nz spec points at 1-element arrays; ASan in
// test_fuzz_asan would flag a read of a 3-state controller's 9 entries).
void refused_specs() {
  const double F[1] = {1.0}, G[1] = {0.0}, H[1] = {1.0}, J[1] = {0.5}, P[1] = {1.0}, Q[1] = {0.0}, S[1] = {0.0},
               Z0[1] = {0.0};
  const ControllerSpec ok{"t", "v", "h", 1, 1000.0, 1e-3, 0, 0.0, 0, -1, 300.0, 10.0, F, G, H, J, P, Q, S, Z0, 0, 0};
  CHECK(spec_problem(ok, 1) == nullptr);
  Controller<double, 1> good(ok);
  CHECK(good.spec_error() == nullptr && good.step(1.0) == 0.5 && good.fault() == Fault::none);

  ControllerSpec wrong_nz = ok;  // says 1 state, compiled for 3
  Controller<double, 3> c3(wrong_nz);
  CHECK(c3.spec_error() != nullptr && c3.fault() == Fault::invalid_spec && c3.fault_code() == 5);
  CHECK(c3.step(1.0) == 0.0 && c3.steps() == 0);
  c3.reset();
  CHECK(c3.fault() == Fault::invalid_spec);  // a refused spec stays refused

  struct Bad {
    const char* what;
    ControllerSpec spec;
  };
  ControllerSpec law2 = ok, nan_ymax = ok, zero_umax = ok, bad_start = ok, bad_stop = ok, bad_dog = ok, bad_ts = ok,
                 null_f = ok, nan_j = ok, bad_leak = ok, bad_window = ok, sign_no_amp = ok;
  bad_leak.sat_watchdog_leak = -1;
  bad_window.on_start_step = 10;
  bad_window.on_stop_step = 5;
  sign_no_amp.law = 1;
  law2.law = 2;
  nan_ymax.y_max_v = kNaN;
  zero_umax.u_max_v = 0.0;
  bad_start.on_start_step = -1;
  bad_stop.on_stop_step = -2;
  bad_dog.sat_watchdog_steps = -1;
  bad_ts.ts_s = 2e-3;
  null_f.F = nullptr;
  const double J_nan[1] = {kNaN};
  nan_j.J = J_nan;
  for (const Bad& b : {Bad{"law 2", law2}, Bad{"NaN y_max", nan_ymax}, Bad{"u_max 0", zero_umax},
                       Bad{"start -1", bad_start}, Bad{"stop -2", bad_stop}, Bad{"watchdog -1", bad_dog},
                       Bad{"ts not 1/rate", bad_ts}, Bad{"null F", null_f}, Bad{"NaN J", nan_j},
                       Bad{"leak -1", bad_leak}, Bad{"stop < start", bad_window}, Bad{"sign law, A = 0", sign_no_amp}}) {
    Controller<float, 1> c(b.spec);
    if (!CHECK(c.fault() == Fault::invalid_spec)) std::fprintf(stderr, "  not refused: %s\n", b.what);
    CHECK(c.step(1.0f) == 0.0f);
  }
  // The open loop: a NaN or non-positive sensor range would disable its check: refused too.
  OpenController<double> open_nan(kNaN), open_neg(-1.0), open_inf(kInf);
  CHECK(open_nan.fault() == Fault::invalid_spec && open_neg.fault() == Fault::invalid_spec);
  CHECK(open_inf.fault() == Fault::none);
  open_nan.reset();
  CHECK(open_nan.fault() == Fault::invalid_spec && open_nan.spec_error() != nullptr);
  // A noise hold of 0 or fewer steps is refused: NaN samples (the loop's controller faults on them), never a
  // silent hold of 1.
  WhiteNoiseForce<double> hold0(1, 1.0, 0), hold_neg(1, 1.0, -3), hold1(1, 1.0, 1);
  CHECK(!hold0.valid() && std::isnan(hold0(0)) && !hold_neg.valid() && std::isnan(hold_neg(5)));
  CHECK(hold1.valid() && std::isfinite(hold1(0)));
}

// The saturation watchdog, a leaky count: +1 per clipped step, -LEAK per step inside the limits (not below 0),
// fault 4 when it reaches N (0 V, state not updated, latched until reset); N = 0 is no watchdog. A limit cycle
// whose clipped runs are shorter than N (2 of every 3 steps clipped) faults; half the steps clipped does not.
template <class Scalar>
void saturation_watchdog() {
  const double F[1] = {1.0}, G[1] = {0.0}, H[1] = {0.0}, J[1] = {100.0}, P[1] = {1.0}, Q[1] = {0.0}, S[1] = {0.0},
               Z0[1] = {0.0};
  ControllerSpec s{"t", "v", "h", 1, 1000.0, 1e-3, 0, 0.0, 0, -1, 300.0, 10.0, F, G, H, J, P, Q, S, Z0, 4, 1};
  Controller<Scalar, 1> c(s);  // u = 100 y: clipped for abs(y) > 3
  CHECK(c.sat_watchdog_steps() == 4 && c.sat_watchdog_leak() == 1);
  CHECK(c.step(Scalar(5)) == Scalar(300) && c.step(Scalar(-5)) == Scalar(-300) && c.step(Scalar(5)) == Scalar(300));
  CHECK(c.saturated_steps() == 3 && c.fault() == Fault::none);
  CHECK(c.step(Scalar(1)) == Scalar(100) && c.saturated_steps() == 2);  // inside the limits: the count leaks 1
  CHECK(c.step(Scalar(4)) == Scalar(300) && c.fault() == Fault::none);
  CHECK(c.step(Scalar(4)) == Scalar(0));  // the count reaches 4
  CHECK(c.fault() == Fault::saturated && c.fault_code() == 4 && c.steps() == 5);
  CHECK(c.step(Scalar(0)) == Scalar(0) && c.fault() == Fault::saturated);  // latched
  c.reset();
  CHECK(c.fault() == Fault::none && c.saturated_steps() == 0 && c.step(Scalar(4)) == Scalar(300));
  // Exactly at the limit is not clipped: u = 300 for y = 3 never trips.
  c.reset();
  for (int k = 0; k < 10; ++k) CHECK(c.step(Scalar(3)) == Scalar(300));
  CHECK(c.fault() == Fault::none && c.saturated_steps() == 0);
  // A limit cycle: clipped, clipped, inside; runs of 2 < N, but +1 net per cycle: fault 4 in the 4th cycle.
  c.reset();
  int k = 0;
  for (; k < 30 && !c.faulted(); ++k) c.step(Scalar(k % 3 == 2 ? 1 : 4));
  CHECK(c.fault() == Fault::saturated && k == 8);  // counts 1 2 1 | 2 3 2 | 3 4: at the 8th step
  // Half the steps clipped (one in, one out): the count stays at 0 / 1, never a fault.
  c.reset();
  for (k = 0; k < 100; ++k) c.step(Scalar(k % 2 ? 1 : 4));
  CHECK(c.fault() == Fault::none && c.saturated_steps() <= 1);
  // LEAK = 0: every clipped step since the reset counts.
  s.sat_watchdog_leak = 0;
  Controller<Scalar, 1> no_leak(s);
  for (k = 0; k < 100 && !no_leak.faulted(); ++k) no_leak.step(Scalar(k % 2 ? 1 : 4));
  CHECK(no_leak.fault() == Fault::saturated && k == 7);
  s.sat_watchdog_steps = 0;
  Controller<Scalar, 1> off(s);
  for (k = 0; k < 100; ++k) off.step(Scalar(5));
  CHECK(off.fault() == Fault::none);
}

}  // namespace

int main() {
  refused_specs();
  saturation_watchdog<double>();
  saturation_watchdog<float>();
  reference_sequences<double, Form::folded>(1e-14);
  reference_sequences<double, Form::literal>(1e-14);
  reference_sequences<float, Form::folded>(2e-5);  // |u| < 1, 3 states, contraction ~0.95: float ulps accumulate
  reference_sequences<float, Form::literal>(2e-5);
  forms_agree();
  saturation_feeds_update<double>();
  saturation_feeds_update<float>();
  sign_law_window<double>();
  sign_law_window<float>();
  fault_latch_and_reset<double>();
  fault_latch_and_reset<float>();
  fault_non_finite_state();
  open_controller<double>();
  open_controller<float>();
  spec_copy();
  return smartbeam_test::report("test_controller");
}
